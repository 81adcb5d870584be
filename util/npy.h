// NumPy .npy files (format version 1.0) of little-endian int64, the form id lists take so that a
// Python script reads them with numpy.load() and no vlaforget code.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace vlaf {

// The .npy bytes of a C-order int64 array of the given shape (1-D: {n}, 2-D: {rows, cols}).
// Requires the product of `shape` to equal values.size().
std::string NpyInt64(const std::vector<int64_t>& values, const std::vector<size_t>& shape);

// Reads an int64 .npy file written by NpyInt64 or numpy.save (little-endian '<i8', C order).
// Returns the values; `shape` (optional) receives the shape. Throws Error naming the file when
// it is not such a file.
std::vector<int64_t> ReadNpyInt64(const std::filesystem::path& path, std::vector<size_t>* shape = nullptr);

}  // namespace vlaf
