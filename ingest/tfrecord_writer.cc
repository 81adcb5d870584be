#include "ingest/tfrecord_writer.h"

#include "ingest/crc32c.h"

namespace vlaf::ingest {

void TfRecordWriter::Write(std::string_view record) {
  const uint64_t len = record.size();
  out_.AppendPod(len);
  out_.AppendPod(MaskCrc(Crc32c(&len, sizeof len)));
  out_.Append(record);
  out_.AppendPod(MaskCrc(Crc32c(record.data(), record.size())));
}

}  // namespace vlaf::ingest
