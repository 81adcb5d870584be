// libFuzzer target: the Zarr reader. The first byte picks what the input is: a fuzzed .zarray
// over a valid blosc chunk, or a fuzzed chunk file under a valid .zarray.
#include <unistd.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include "ingest/zarr_array.h"
#include "util/error.h"

namespace {

void Write(const std::filesystem::path& p, const uint8_t* data, size_t size) {
  std::ofstream(p, std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::filesystem::path dir = "/tmp/vlaf-fuzz-zarr-" + std::to_string(::getpid());
  static const std::string header =
      R"({"zarr_format": 2, "shape": [5, 3], "chunks": [4, 3], "dtype": "<f4", "fill_value": 0,)"
      R"( "order": "C", "filters": null, "compressor": {"id": "blosc", "cname": "zstd", "clevel": 5, "shuffle": 1}})";
  if (size == 0) return 0;
  std::filesystem::create_directories(dir);
  if (data[0] % 2 == 0) {
    Write(dir / ".zarray", data + 1, size - 1);
  } else {
    Write(dir / ".zarray", reinterpret_cast<const uint8_t*>(header.data()), header.size());
    Write(dir / "0.0", data + 1, size - 1);
    Write(dir / "1.0", data + 1, size - 1);
  }
  try {
    const vlaf::ingest::ZarrArray a = vlaf::ingest::ZarrArray::Open(dir);
    if (a.rows() <= 64) a.ReadFloats(0, a.rows());
  } catch (const vlaf::Error&) {
  }
  return 0;
}
