// One array of a Zarr (format 2) store: a directory holding `.zarray` (JSON: shape, chunks,
// dtype, compressor, fill_value, order, filters) and one file per chunk, named by its chunk
// indices joined by ".". This is the layout Diffusion Policy's replay buffers use
// (pusht_cchi_v7_replay.zarr). Written here because Debian packages no C++ Zarr reader; chunk
// frames are decompressed by Debian's libblosc.
//
// Supported: C order, no filters, compressor blosc or none, numeric dtypes that are
// little-endian or one byte ("<f4", "<f8", "<i8", "|u1", ...), arrays chunked along their first
// dimension only (every other chunk extent equals the shape). Anything else is refused with an
// Error naming the file and the key, as is a missing or corrupt chunk: a replay buffer writes
// every chunk, so a missing one is a lost file, not an unwritten region to fill.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace vlaf::ingest {

class ZarrArray {
 public:
  // Reads and checks `dir`/.zarray. Does not read chunks. Throws Error naming the file.
  static ZarrArray Open(const std::filesystem::path& dir);

  const std::filesystem::path& dir() const { return dir_; }
  const std::vector<int64_t>& shape() const { return shape_; }
  int64_t rows() const { return shape_.empty() ? 1 : shape_[0]; }
  // Elements per row: the product of the shape's dimensions after the first.
  int64_t row_elements() const { return row_elements_; }
  int64_t chunk_rows() const { return chunk_rows_; }
  const std::string& dtype() const { return dtype_; }  // numpy's form, e.g. "<f4"

  // Rows [begin, end) as floats, row-major (end - begin) x row_elements(). Integer dtypes are
  // converted exactly where float can hold them. Requires begin <= end <= rows(). Throws Error
  // naming the chunk file when a chunk is missing, corrupt or of the wrong size. Thread-safe.
  std::vector<float> ReadFloats(int64_t begin, int64_t end) const;
  // As ReadFloats for integer dtypes; a float dtype is an Error.
  std::vector<int64_t> ReadInts(int64_t begin, int64_t end) const;

 private:
  // The raw little-endian bytes of rows [begin, end), chunk by chunk.
  std::vector<uint8_t> ReadRows(int64_t begin, int64_t end) const;
  // Chunk `i` decompressed: exactly chunk_rows() rows (the last chunk is stored full size).
  std::vector<uint8_t> Chunk(int64_t i) const;

  std::filesystem::path dir_;
  std::vector<int64_t> shape_;
  int64_t row_elements_ = 1;
  int64_t chunk_rows_ = 1;
  std::string dtype_;
  char kind_ = 'f';  // numpy kind: 'f', 'i', 'u' or 'b'
  int item_size_ = 4;
  bool blosc_ = false;  // else stored raw
  int chunk_dims_ = 1;  // chunk file names have this many indices
};

}  // namespace vlaf::ingest
