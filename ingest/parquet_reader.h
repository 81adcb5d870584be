// A reader of Apache Parquet files, written in the project because Debian 12 packages no
// Arrow/Parquet library. It covers what robot-learning datasets (LeRobot) are written with:
// Thrift compact footer and page headers (libthrift); PLAIN, PLAIN_DICTIONARY / RLE_DICTIONARY,
// RLE, DELTA_BINARY_PACKED and DELTA_(LENGTH_)BYTE_ARRAY values; RLE / bit-packed levels;
// DATA_PAGE v1 and v2; SNAPPY, GZIP, ZSTD or no compression; REQUIRED / OPTIONAL / REPEATED fields (3-level and legacy
// 2-level lists, structs) and every physical type. The file is memory-mapped; only the column chunks asked for are
// read.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace vlaf::ingest::parquet {

enum class PhysicalType { kBoolean, kInt32, kInt64, kInt96, kFloat, kDouble, kByteArray, kFixedLenByteArray };

// A leaf column of the schema.
struct Leaf {
  std::vector<std::string> path;  // field names from the top-level field down to the leaf
  PhysicalType type = PhysicalType::kInt32;
  int type_length = 0;  // FIXED_LEN_BYTE_ARRAY width
  int max_def = 0;      // number of OPTIONAL or REPEATED nodes on the path
  int max_rep = 0;      // number of REPEATED nodes on the path
  int rep_def = 0;      // definition level of the innermost REPEATED node (0: none)
  bool utf8 = false;    // annotated as a string
  size_t column = 0;    // index of its chunk in every row group
};

// One leaf column, all row groups, assembled by row. Row r owns value slots
// [offsets[r], offsets[r + 1]); a scalar column has at most one slot per row. `valid[i]` is 0
// for a null element inside a list or struct; `row_null[r]` is 1 when the row's value (or its
// whole list) is null, and then it has no slots. Exactly one of ints (BOOLEAN, INT32, INT64),
// reals (FLOAT, DOUBLE) and bytes (BYTE_ARRAY, FIXED_LEN_BYTE_ARRAY, INT96) is filled.
struct Column {
  const Leaf* leaf = nullptr;
  std::vector<int64_t> offsets{0};
  std::vector<uint8_t> row_null;
  std::vector<uint8_t> valid;
  std::vector<int64_t> ints;
  std::vector<double> reals;
  std::vector<std::string> bytes;

  size_t rows() const { return row_null.size(); }
  size_t row_size(size_t r) const { return static_cast<size_t>(offsets[r + 1] - offsets[r]); }
};

class ParquetFile {
 public:
  // Maps `path` and parses its footer and schema. Throws Error naming the file when the magic,
  // footer or schema is bad.
  explicit ParquetFile(const std::filesystem::path& path);
  ~ParquetFile();
  ParquetFile(const ParquetFile&) = delete;
  ParquetFile& operator=(const ParquetFile&) = delete;

  const std::filesystem::path& path() const;
  int64_t num_rows() const;
  size_t num_row_groups() const;
  int64_t row_group_rows(size_t g) const;
  const std::vector<Leaf>& leaves() const;
  // Names of the top-level fields, in schema order.
  std::vector<std::string> fields() const;
  // The footer's key-value metadata entry `key`, or nullptr.
  const std::string* metadata(const std::string& key) const;

  // The leaf under top-level field `field`: its only leaf when `child` is empty (a scalar or a
  // list of scalars), else the one whose path ends in `child` (a struct member, e.g. "bytes").
  // Returns nullptr when there is none; throws Error when `child` is empty and `field` has
  // several leaves.
  const Leaf* Find(const std::string& field, const std::string& child = "") const;

  // Reads and assembles one leaf column across all row groups. Throws Error naming the file,
  // the column, the row group and the page on any malformed page.
  Column Read(const Leaf& leaf) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vlaf::ingest::parquet
