// The safetensors format, written by hand because Debian ships no library for it: an 8-byte
// little-endian header length N, N bytes of JSON {name: {"dtype", "shape", "data_offsets":
// [begin, end]}, "__metadata__": {string: string}}, then the tensors' bytes back to back
// (offsets relative to the end of the header). Python's `safetensors` package reads what this
// writes, and this reads what it writes (F32, F16, BF16, I64, I32, U8 and BOOL tensors).
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace vlaf::policy {

struct SafeTensor {
  std::string dtype;  // "F32", "I64", ...
  std::vector<int64_t> shape;
  std::vector<uint8_t> data;  // little-endian, row-major; size = product(shape) * dtype size
};

// Writes `tensors` (in name order, contiguous, the header padded with spaces to 8 bytes) to
// `path` atomically. Throws Error when a tensor's data does not match its dtype and shape.
void WriteSafetensors(const std::filesystem::path& path, const std::map<std::string, SafeTensor>& tensors,
                      const std::map<std::string, std::string>& metadata = {});

// Reads a whole file. Throws Error naming the file on a bad header, overlapping or
// out-of-range offsets, holes, unknown dtypes or sizes that do not match the shape.
std::map<std::string, SafeTensor> ReadSafetensors(const std::filesystem::path& path,
                                                  std::map<std::string, std::string>* metadata = nullptr);

}  // namespace vlaf::policy
