// The Parquet reader against files written by an independent implementation (arrow-rs through
// parquet-wasm; see tests/parquet_fixtures/README.md): every value of every column of every
// codec x page version x encoding variant must come back as the writer was given it.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "ingest/parquet_reader.h"
#include "util/error.h"

namespace vlaf {
namespace {

namespace fs = std::filesystem;
using ingest::parquet::Column;
using ingest::parquet::ParquetFile;
using ingest::parquet::PhysicalType;
using nlohmann::json;

const fs::path kFixtures = fs::path(VLAF_SOURCE_DIR) / "tests/parquet_fixtures/files";

std::string Unhex(const std::string& s) {
  std::string out;
  for (size_t i = 4; i + 1 < s.size(); i += 2) {
    out.push_back(static_cast<char>(std::stoi(s.substr(i, 2), nullptr, 16)));
  }
  return out;
}

// Checks slot `i` of `col` against the expected JSON scalar `want`.
void ExpectSlot(const Column& col, size_t i, const json& want, const std::string& where) {
  if (want.is_null()) {
    EXPECT_EQ(col.valid[i], 0) << where;
    return;
  }
  EXPECT_EQ(col.valid[i], 1) << where;
  switch (col.leaf->type) {
    case PhysicalType::kBoolean:
      EXPECT_EQ(col.ints[i], want.get<bool>() ? 1 : 0) << where;
      break;
    case PhysicalType::kInt32:
    case PhysicalType::kInt64:
      EXPECT_EQ(col.ints[i], want.get<int64_t>()) << where;
      break;
    case PhysicalType::kFloat:
    case PhysicalType::kDouble:
      EXPECT_EQ(col.reals[i], want.get<double>()) << where;
      break;
    default: {
      std::string s = want.get<std::string>();
      EXPECT_EQ(col.bytes[i], s.rfind("hex:", 0) == 0 ? Unhex(s) : s) << where;
    }
  }
}

void ExpectColumn(const ParquetFile& f, const std::string& name, const json& rows, const std::string& member = "") {
  const auto* leaf = f.Find(name, member);
  ASSERT_NE(leaf, nullptr) << name;
  Column col = f.Read(*leaf);
  ASSERT_EQ(col.rows(), rows.size()) << name;
  for (size_t r = 0; r < rows.size(); ++r) {
    std::string where = f.path().filename().string() + " " + name + member + " row " + std::to_string(r);
    json want = rows[r];
    if (!member.empty() && !want.is_null()) want = want[member];
    if (want.is_null()) {
      EXPECT_EQ(col.row_null[r], 1) << where;
      EXPECT_EQ(col.row_size(r), 0u) << where;
    } else if (want.is_array()) {
      EXPECT_EQ(col.row_null[r], 0) << where;
      ASSERT_EQ(col.row_size(r), want.size()) << where;
      for (size_t k = 0; k < want.size(); ++k) {
        ExpectSlot(col, col.offsets[r] + k, want[k], where + " element " + std::to_string(k));
      }
    } else {
      EXPECT_EQ(col.row_null[r], 0) << where;
      ASSERT_EQ(col.row_size(r), 1u) << where;
      ExpectSlot(col, col.offsets[r], want, where);
    }
  }
}

TEST(ParquetFixtures, EveryValueOfEveryVariant) {
  std::ifstream in(kFixtures / "expected.json");
  json expected = json::parse(in);
  int files = 0;
  for (auto it = expected.begin(); it != expected.end(); ++it) {
    const std::string& file = it.key();
    SCOPED_TRACE(file);
    ParquetFile f(kFixtures / file);
    EXPECT_EQ(f.num_rows(), it.value()["rows"].get<int64_t>());
    EXPECT_EQ(f.num_row_groups(), 3u);
    for (auto c = it.value()["columns"].begin(); c != it.value()["columns"].end(); ++c) {
      if (c.key() == "image") {
        ExpectColumn(f, "image", c.value(), "bytes");
        ExpectColumn(f, "image", c.value(), "path");
      } else {
        ExpectColumn(f, c.key(), c.value());
      }
    }
    ++files;
  }
  EXPECT_EQ(files, 19);
}

TEST(ParquetFixtures, ColumnProjectionReadsOneColumnAlone) {
  ParquetFile f(kFixtures / "types_zstd_v2_dict.parquet");
  EXPECT_EQ(f.fields().size(), 20u);
  Column c = f.Read(*f.Find("list_str"));
  EXPECT_EQ(c.rows(), 150u);
  EXPECT_TRUE(c.leaf->utf8);
  EXPECT_EQ(c.leaf->max_rep, 1);
  EXPECT_THROW(f.Find("image"), Error);  // two leaves: name the member
  EXPECT_EQ(f.Find("no_such_column"), nullptr);
}

}  // namespace
}  // namespace vlaf
