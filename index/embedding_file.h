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

// Writes an embedding file row by row, from one process or from several at once (the ranks of
// an mpirun job each writing their own rows). The rows go to `path` + ".tmp", which one process
// creates with every row zero; Commit() renames it into place, so a reader sees the old file or
// the complete new one. Not thread-safe: one writer per process.
class EmbeddingFileWriter {
 public:
  // Opens `path`.tmp for `rows` x `dim` floats of `kind`. With `create`, (re)creates it with
  // its header and zeroed rows; without, opens the file another process created. Throws Error
  // naming the file.
  EmbeddingFileWriter(const std::filesystem::path& path, const std::string& kind, size_t rows, int dim, bool create);
  ~EmbeddingFileWriter();
  EmbeddingFileWriter(const EmbeddingFileWriter&) = delete;
  EmbeddingFileWriter& operator=(const EmbeddingFileWriter&) = delete;

  // Writes rows [first, first + n) from n x dim floats. Requires first + n <= rows.
  void WriteRows(size_t first, size_t n, const float* x);
  // Flushes this process's rows to disk and closes the file. Required before Commit() on any
  // process.
  void Close();
  // Renames the file into place. Call once, on one process, after every process's Close().
  void Commit();

 private:
  std::filesystem::path path_, tmp_;
  size_t rows_ = 0;
  int dim_ = 0;
  int fd_ = -1;
};

// Writes n x d floats `x` (row-major) as an embedding file, atomically.
void WriteEmbeddings(const std::filesystem::path& path, const std::string& kind, size_t n, int d, const float* x);

}  // namespace vlaf::index
