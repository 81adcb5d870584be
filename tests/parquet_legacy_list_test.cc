// The legacy 2-level LIST form (a REPEATED leaf directly under the list group), which no
// independent writer available here produces: the file is assembled by hand from the Parquet
// specification with the project's Thrift definitions, and its levels are worked out below.
#include <gtest/gtest.h>
#include <thrift/protocol/TCompactProtocol.h>
#include <thrift/transport/TBufferTransports.h>

#include <fstream>

#include "ingest/parquet_reader.h"
#include "ingest/parquet_types.h"
#include "tests/synthetic_store.h"

namespace vlaf {
namespace {

namespace pf = vlaf::parquet_format;

template <typename T>
std::string Compact(const T& value) {
  auto buffer = std::make_shared<apache::thrift::transport::TMemoryBuffer>();
  apache::thrift::protocol::TCompactProtocolT<apache::thrift::transport::TMemoryBuffer> proto(buffer);
  value.write(&proto);
  return buffer->getBufferAsString();
}

void Le32(std::string* s, uint32_t v) { s->append(reinterpret_cast<const char*>(&v), 4); }

// Rows: [1, 2], [], null, [3].
std::string LegacyListFile() {
  // Repetition levels 0 1 0 0 0 (bit width 1) and definition levels 2 2 1 0 2 (bit width 2),
  // each one bit-packed run of 8 values (header (1 << 1) | 1 = 3), LSB first.
  std::string body;
  Le32(&body, 2);
  body += std::string("\x03\x02", 2);
  Le32(&body, 3);
  body += std::string("\x03\x1a\x02", 3);
  for (int32_t v : {1, 2, 3}) body.append(reinterpret_cast<const char*>(&v), 4);

  pf::PageHeader page;
  page.type = pf::PageType::DATA_PAGE;
  page.uncompressed_page_size = page.compressed_page_size = static_cast<int32_t>(body.size());
  page.__set_data_page_header(pf::DataPageHeader());
  page.data_page_header.num_values = 5;
  page.data_page_header.encoding = pf::Encoding::PLAIN;
  page.data_page_header.definition_level_encoding = pf::Encoding::RLE;
  page.data_page_header.repetition_level_encoding = pf::Encoding::RLE;
  const std::string chunk = Compact(page) + body;

  pf::ColumnMetaData md;
  md.type = pf::Type::INT32;
  md.encodings = {pf::Encoding::PLAIN, pf::Encoding::RLE};
  md.path_in_schema = {"numbers", "element"};
  md.codec = pf::CompressionCodec::UNCOMPRESSED;
  md.num_values = 5;
  md.total_uncompressed_size = md.total_compressed_size = static_cast<int64_t>(chunk.size());
  md.data_page_offset = 4;
  pf::ColumnChunk cc;
  cc.file_offset = 4;
  cc.__set_meta_data(md);
  pf::RowGroup rg;
  rg.columns = {cc};
  rg.total_byte_size = static_cast<int64_t>(chunk.size());
  rg.num_rows = 4;

  pf::SchemaElement root, group, leaf;
  root.name = "schema";
  root.__set_num_children(1);
  group.name = "numbers";
  group.__set_repetition_type(pf::FieldRepetitionType::OPTIONAL);
  group.__set_num_children(1);
  group.__set_converted_type(pf::ConvertedType::LIST);
  leaf.name = "element";
  leaf.__set_type(pf::Type::INT32);
  leaf.__set_repetition_type(pf::FieldRepetitionType::REPEATED);
  pf::FileMetaData meta;
  meta.version = 1;
  meta.schema = {root, group, leaf};
  meta.num_rows = 4;
  meta.row_groups = {rg};
  const std::string footer = Compact(meta);

  std::string file = "PAR1" + chunk + footer;
  Le32(&file, static_cast<uint32_t>(footer.size()));
  return file + "PAR1";
}

TEST(ParquetLegacyList, RepeatedLeafUnderTheListGroup) {
  testing::TempDir tmp;
  const auto path = tmp.path() / "legacy.parquet";
  std::ofstream(path, std::ios::binary) << LegacyListFile();
  ingest::parquet::ParquetFile f(path);
  ASSERT_EQ(f.num_rows(), 4);
  const auto* leaf = f.Find("numbers");
  ASSERT_NE(leaf, nullptr);
  EXPECT_EQ(leaf->max_rep, 1);
  EXPECT_EQ(leaf->max_def, 2);
  EXPECT_EQ(leaf->rep_def, 2);
  ingest::parquet::Column c = f.Read(*leaf);
  ASSERT_EQ(c.rows(), 4u);
  EXPECT_EQ(c.row_size(0), 2u);
  EXPECT_EQ(c.ints[c.offsets[0]], 1);
  EXPECT_EQ(c.ints[c.offsets[0] + 1], 2);
  EXPECT_EQ(c.row_size(1), 0u);  // empty list
  EXPECT_EQ(c.row_null[1], 0);
  EXPECT_EQ(c.row_null[2], 1);  // null list
  EXPECT_EQ(c.row_size(3), 1u);
  EXPECT_EQ(c.ints[c.offsets[3]], 3);
}

}  // namespace
}  // namespace vlaf
