// Embedding files: memory-mapped row-major float32 matrices with a 64-byte header.
//
//   offset 0   char[8]  magic "VLAFEMB1"
//   offset 8   u32      dim
//   offset 12  u32      reserved (0)
//   offset 16  u64      rows
//   offset 24  char[40] kind, NUL-padded ("visual", "visual_frames", "instruction", ...)
//   offset 64  f32      rows x dim values, row-major, little-endian
//
// Row i belongs to episode i (frame i for per-frame files) of the store it was computed from.
// From numpy: np.memmap(path, dtype="<f4", mode="r", offset=64).reshape(rows, dim).
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>

#include "util/mapped_file.h"

namespace vlaf::index {

class EmbeddingMatrix {
 public:
  // Maps `path` and checks its header against its size. Throws Error naming the file.
  explicit EmbeddingMatrix(const std::filesystem::path& path);

  size_t rows() const { return rows_; }
  int dim() const { return dim_; }
  const std::string& kind() const { return kind_; }
  // rows() x dim() floats; row i starts at data() + i * dim().
  const float* data() const { return data_; }
  const float* row(size_t i) const { return data_ + i * static_cast<size_t>(dim_); }

 private:
  MappedFile file_;
  size_t rows_ = 0;
  int dim_ = 0;
  std::string kind_;
  const float* data_ = nullptr;
};

// Writes n x d floats `x` (row-major) as an embedding file, atomically.
void WriteEmbeddings(const std::filesystem::path& path, const std::string& kind, size_t n, int d,
                     const float* x);

}  // namespace vlaf::index
