#include "ingest/tfrecord_reader.h"

#include <cstring>

#include "ingest/crc32c.h"
#include "util/error.h"

namespace vlaf::ingest {

TfRecordReader::TfRecordReader(const std::filesystem::path& path, bool verify_crc)
    : file_(path), verify_crc_(verify_crc) {
  if (file_.size() >= 2 && file_.data()[0] == 0x1f && file_.data()[1] == 0x8b) {
    Fail(
        "{}: GZIP-compressed TFRecord files are not supported (TFDS shards are uncompressed); "
        "gunzip it first",
        path.string());
  }
}

bool TfRecordReader::Next(std::span<const uint8_t>* record) {
  const uint64_t size = file_.size();
  if (offset_ == size) return false;
  resumable_ = false;
  const uint8_t* p = file_.data() + offset_;
  if (size - offset_ < 12) {
    Fail("{}: record {} at byte {}: truncated header ({} bytes left, need 12)", path().string(), index_, offset_,
         size - offset_);
  }
  uint64_t length;
  uint32_t length_crc;
  std::memcpy(&length, p, 8);
  std::memcpy(&length_crc, p + 8, 4);
  if (verify_crc_ && MaskCrc(Crc32c(p, 8)) != length_crc) {
    Fail("{}: record {} at byte {}: length checksum mismatch (corrupt or not a TFRecord file)", path().string(), index_,
         offset_);
  }
  if (length > size - offset_ - 12 || size - offset_ - 12 - length < 4) {
    Fail("{}: record {} at byte {}: truncated: header says {} bytes, {} remain", path().string(), index_, offset_,
         length, size - offset_ - 12);
  }
  uint32_t data_crc;
  std::memcpy(&data_crc, p + 12 + length, 4);
  const uint64_t at = offset_;
  offset_ += 16 + length;
  ++index_;
  resumable_ = true;
  if (verify_crc_ && MaskCrc(Crc32c(p + 12, length)) != data_crc) {
    Fail("{}: record {} at byte {}: data checksum mismatch (corrupt record)", path().string(), index_ - 1, at);
  }
  *record = std::span<const uint8_t>(p + 12, length);
  return true;
}

}  // namespace vlaf::ingest
