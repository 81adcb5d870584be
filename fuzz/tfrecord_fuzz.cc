// libFuzzer target: TFRecord framing and CRC-32C, as ingest reads a shard.
#include <cstdint>
#include <fstream>
#include <span>
#include <string>
#include <unistd.h>

#include "ingest/tfrecord_reader.h"
#include "util/error.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = "/tmp/vlaf-fuzz-tfrecord-" + std::to_string(::getpid());
  std::ofstream(path, std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  for (bool verify : {true, false}) {
    try {
      vlaf::ingest::TfRecordReader reader(path, verify);
      std::span<const uint8_t> record;
      while (reader.Next(&record)) {
      }
    } catch (const vlaf::Error&) {
    }
  }
  return 0;
}
