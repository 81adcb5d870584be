// libFuzzer target: the Parquet reader, footer to every column.
#include <cstdint>
#include <fstream>
#include <string>
#include <unistd.h>

#include "ingest/parquet_reader.h"
#include "util/error.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = "/tmp/vlaf-fuzz-parquet-" + std::to_string(::getpid());
  std::ofstream(path, std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  try {
    vlaf::ingest::parquet::ParquetFile f(path);
    for (const auto& leaf : f.leaves()) f.Read(leaf);
  } catch (const vlaf::Error&) {
  }
  return 0;
}
