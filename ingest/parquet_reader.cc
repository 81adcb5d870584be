// See parquet_reader.h for why this reader exists. The format is specified at
// github.com/apache/parquet-format (Encodings.md, README.md).
#include "ingest/parquet_reader.h"

#include <fmt/format.h>
#include <snappy.h>
#include <thrift/protocol/TCompactProtocol.h>
#include <thrift/transport/TBufferTransports.h>
#include <zlib.h>
#include <zstd.h>

#include <algorithm>
#include <cstring>
#include <map>

#include "ingest/parquet_delta.h"
#include "ingest/parquet_rle.h"
#include "ingest/parquet_types.h"
#include "util/error.h"
#include "util/mapped_file.h"

namespace vlaf::ingest::parquet {

namespace pf = vlaf::parquet_format;
namespace fs = std::filesystem;

namespace {

// No real page holds more level entries than this; a larger count is corruption, and refusing
// it keeps a damaged header from asking for gigabytes.
constexpr int64_t kMaxPageValues = int64_t{1} << 27;

// Deserializes one Thrift compact struct from `data`; returns the bytes it used.
template <typename T>
size_t ReadThrift(const uint8_t* data, size_t size, T* out, const std::string& what) {
  using apache::thrift::transport::TMemoryBuffer;
  auto buffer =
      std::make_shared<TMemoryBuffer>(const_cast<uint8_t*>(data), static_cast<uint32_t>(size), TMemoryBuffer::OBSERVE);
  apache::thrift::protocol::TCompactProtocolT<TMemoryBuffer> proto(buffer, static_cast<int32_t>(size),
                                                                   static_cast<int32_t>(size));
  try {
    out->read(&proto);
  } catch (const apache::thrift::TException& e) {
    Fail("{}: cannot decode Thrift metadata: {}", what, e.what());
  }
  return size - buffer->available_read();
}

PhysicalType ToPhysical(int32_t t, const std::string& what) {
  switch (t) {
    case pf::Type::BOOLEAN:
      return PhysicalType::kBoolean;
    case pf::Type::INT32:
      return PhysicalType::kInt32;
    case pf::Type::INT64:
      return PhysicalType::kInt64;
    case pf::Type::INT96:
      return PhysicalType::kInt96;
    case pf::Type::FLOAT:
      return PhysicalType::kFloat;
    case pf::Type::DOUBLE:
      return PhysicalType::kDouble;
    case pf::Type::BYTE_ARRAY:
      return PhysicalType::kByteArray;
    case pf::Type::FIXED_LEN_BYTE_ARRAY:
      return PhysicalType::kFixedLenByteArray;
  }
  Fail("{}: unknown physical type {}", what, t);
}

// The name of an enum-valued field's value, or its number when it is none of the enum's.
std::string NameOf(const std::map<int, const char*>& names, int32_t v) {
  auto it = names.find(v);
  return it == names.end() ? std::to_string(v) : it->second;
}

// Decoded values of one page or dictionary, in the Column's storage.
struct Values {
  std::vector<int64_t> ints;
  std::vector<double> reals;
  std::vector<std::string> bytes;
  size_t size() const { return ints.size() + reals.size() + bytes.size(); }
};

void DecodePlain(const uint8_t* p, size_t size, const Leaf& leaf, size_t n, Values* out, const std::string& what) {
  auto need = [&](size_t bytes) {
    if (bytes > size) Fail("{}: PLAIN values need {} bytes, page has {}", what, bytes, size);
  };
  switch (leaf.type) {
    case PhysicalType::kBoolean:
      need((n + 7) / 8);
      for (size_t i = 0; i < n; ++i) out->ints.push_back((p[i / 8] >> (i % 8)) & 1);
      return;
    case PhysicalType::kInt32:
      need(n * 4);
      for (size_t i = 0; i < n; ++i) {
        int32_t v;
        std::memcpy(&v, p + 4 * i, 4);
        out->ints.push_back(v);
      }
      return;
    case PhysicalType::kInt64:
      need(n * 8);
      for (size_t i = 0; i < n; ++i) {
        int64_t v;
        std::memcpy(&v, p + 8 * i, 8);
        out->ints.push_back(v);
      }
      return;
    case PhysicalType::kFloat:
      need(n * 4);
      for (size_t i = 0; i < n; ++i) {
        float v;
        std::memcpy(&v, p + 4 * i, 4);
        out->reals.push_back(v);
      }
      return;
    case PhysicalType::kDouble:
      need(n * 8);
      for (size_t i = 0; i < n; ++i) {
        double v;
        std::memcpy(&v, p + 8 * i, 8);
        out->reals.push_back(v);
      }
      return;
    case PhysicalType::kInt96:
    case PhysicalType::kFixedLenByteArray: {
      const size_t w = leaf.type == PhysicalType::kInt96 ? 12 : static_cast<size_t>(leaf.type_length);
      need(n * w);
      for (size_t i = 0; i < n; ++i) out->bytes.emplace_back(reinterpret_cast<const char*>(p + w * i), w);
      return;
    }
    case PhysicalType::kByteArray: {
      size_t pos = 0;
      for (size_t i = 0; i < n; ++i) {
        if (size - pos < 4) Fail("{}: BYTE_ARRAY value {} of {} is truncated", what, i, n);
        uint32_t len;
        std::memcpy(&len, p + pos, 4);
        pos += 4;
        if (len > size - pos) Fail("{}: BYTE_ARRAY value {} of {} bytes overruns the page", what, i, len);
        out->bytes.emplace_back(reinterpret_cast<const char*>(p + pos), len);
        pos += len;
      }
      return;
    }
  }
}

}  // namespace

struct ParquetFile::Impl {
  MappedFile file;
  pf::FileMetaData meta;
  std::vector<Leaf> leaves;

  explicit Impl(const fs::path& path) : file(path) {}

  std::string Where() const { return file.path().string(); }

  // Walks the flattened schema depth-first from element `i`; returns the next element index.
  size_t Walk(size_t i, std::vector<std::string> path, int def, int rep, int rep_def) {
    if (i >= meta.schema.size()) Fail("{}: schema ends early", Where());
    const pf::SchemaElement& e = meta.schema[i];
    path.push_back(e.name);
    const int32_t repetition = e.__isset.repetition_type ? e.repetition_type : pf::FieldRepetitionType::REQUIRED;
    if (repetition < pf::FieldRepetitionType::REQUIRED || repetition > pf::FieldRepetitionType::REPEATED) {
      Fail("{}: schema element {} has repetition type {}", Where(), e.name, repetition);
    }
    if (repetition != pf::FieldRepetitionType::REQUIRED) ++def;
    if (repetition == pf::FieldRepetitionType::REPEATED) {
      ++rep;
      rep_def = def;
    }
    if (def > 64 || path.size() > 64) Fail("{}: schema nests too deep", Where());
    if (e.__isset.num_children && e.num_children > 0) {
      size_t next = i + 1;
      for (int c = 0; c < e.num_children; ++c) next = Walk(next, path, def, rep, rep_def);
      return next;
    }
    if (!e.__isset.type) Fail("{}: schema leaf {} has no type", Where(), e.name);
    Leaf leaf;
    leaf.path = path;
    leaf.type = ToPhysical(e.type, Where());
    leaf.type_length = e.__isset.type_length ? e.type_length : 0;
    if (leaf.type == PhysicalType::kFixedLenByteArray && leaf.type_length <= 0) {
      Fail("{}: FIXED_LEN_BYTE_ARRAY column {} has no length", Where(), e.name);
    }
    leaf.max_def = def;
    leaf.max_rep = rep;
    leaf.rep_def = rep_def;
    leaf.utf8 = e.__isset.converted_type && e.converted_type == pf::ConvertedType::UTF8;
    leaf.column = leaves.size();
    leaves.push_back(std::move(leaf));
    return i + 1;
  }

  std::string Decompress(int32_t codec, const uint8_t* p, size_t n, size_t expected, const std::string& what) const {
    std::string out;
    switch (codec) {
      case pf::CompressionCodec::UNCOMPRESSED:
        if (n != expected) Fail("{}: page is {} bytes, header says {}", what, n, expected);
        return std::string(reinterpret_cast<const char*>(p), n);
      case pf::CompressionCodec::SNAPPY: {
        size_t len = 0;
        if (!snappy::GetUncompressedLength(reinterpret_cast<const char*>(p), n, &len) || len != expected) {
          Fail("{}: bad SNAPPY page (length {} vs header {})", what, len, expected);
        }
        out.resize(len);
        if (!snappy::RawUncompress(reinterpret_cast<const char*>(p), n, out.data())) {
          Fail("{}: corrupt SNAPPY page", what);
        }
        return out;
      }
      case pf::CompressionCodec::ZSTD: {
        out.resize(expected);
        size_t got = ZSTD_decompress(out.data(), expected, p, n);
        if (ZSTD_isError(got) || got != expected) {
          Fail("{}: corrupt ZSTD page: {}", what, ZSTD_isError(got) ? ZSTD_getErrorName(got) : "wrong length");
        }
        return out;
      }
      case pf::CompressionCodec::GZIP: {
        out.resize(expected);
        z_stream zs{};
        if (inflateInit2(&zs, 15 + 32) != Z_OK) Fail("{}: zlib init failed", what);
        zs.next_in = const_cast<Bytef*>(p);
        zs.avail_in = static_cast<uInt>(n);
        zs.next_out = reinterpret_cast<Bytef*>(out.data());
        zs.avail_out = static_cast<uInt>(expected);
        int rc = inflate(&zs, Z_FINISH);
        size_t got = expected - zs.avail_out;
        inflateEnd(&zs);
        if (rc != Z_STREAM_END || got != expected) Fail("{}: corrupt GZIP page", what);
        return out;
      }
      default:
        Fail("{}: compression codec {} is not supported (SNAPPY, GZIP, ZSTD or none)", what,
             NameOf(pf::_CompressionCodec_VALUES_TO_NAMES, codec));
    }
  }

  // Decodes `n` values in `encoding` (dictionary indices resolve through `dict`).
  void DecodeValues(const Leaf& leaf, int32_t encoding, const uint8_t* p, size_t size, size_t n, const Values* dict,
                    Values* out, const std::string& what) const {
    switch (encoding) {
      case pf::Encoding::PLAIN:
        DecodePlain(p, size, leaf, n, out, what);
        return;
      case pf::Encoding::PLAIN_DICTIONARY:
      case pf::Encoding::RLE_DICTIONARY: {
        if (dict == nullptr) Fail("{}: dictionary-encoded page without a dictionary page", what);
        if (n == 0) return;
        if (size < 1) Fail("{}: dictionary page data is empty", what);
        std::vector<uint32_t> idx;
        DecodeRleHybrid({p + 1, size - 1}, p[0], n, &idx, what + ": dictionary indices");
        for (uint32_t k : idx) {
          if (k >= dict->size()) Fail("{}: dictionary index {} >= dictionary size {}", what, k, dict->size());
          if (!dict->ints.empty())
            out->ints.push_back(dict->ints[k]);
          else if (!dict->reals.empty())
            out->reals.push_back(dict->reals[k]);
          else
            out->bytes.push_back(dict->bytes[k]);
        }
        return;
      }
      case pf::Encoding::RLE: {
        if (leaf.type != PhysicalType::kBoolean) Fail("{}: RLE values on a non-boolean column", what);
        if (size < 4) Fail("{}: RLE boolean page is truncated", what);
        uint32_t len;
        std::memcpy(&len, p, 4);
        if (len > size - 4) Fail("{}: RLE boolean run overruns the page", what);
        std::vector<uint32_t> bits;
        DecodeRleHybrid({p + 4, len}, 1, n, &bits, what);
        for (uint32_t b : bits) out->ints.push_back(b);
        return;
      }
      case pf::Encoding::DELTA_BINARY_PACKED:
        if (leaf.type != PhysicalType::kInt32 && leaf.type != PhysicalType::kInt64) {
          Fail("{}: DELTA_BINARY_PACKED on a non-integer column", what);
        }
        DecodeDeltaBinaryPacked({p, size}, n, leaf.type == PhysicalType::kInt32, &out->ints, what);
        return;
      case pf::Encoding::DELTA_LENGTH_BYTE_ARRAY:
      case pf::Encoding::DELTA_BYTE_ARRAY:
        if (leaf.type != PhysicalType::kByteArray && leaf.type != PhysicalType::kFixedLenByteArray) {
          Fail("{}: {} on a non-byte-array column", what, NameOf(pf::_Encoding_VALUES_TO_NAMES, encoding));
        }
        if (encoding == pf::Encoding::DELTA_BYTE_ARRAY) {
          DecodeDeltaByteArray({p, size}, n, &out->bytes, what);
        } else {
          DecodeDeltaLengthByteArray({p, size}, n, &out->bytes, what);
        }
        return;
      default:
        Fail("{}: value encoding {} is not supported", what, NameOf(pf::_Encoding_VALUES_TO_NAMES, encoding));
    }
  }

  // Reads `n` levels stored with a 4-byte length prefix (DATA_PAGE v1); advances *pos.
  void ReadV1Levels(const std::string& page, size_t* pos, int max_level, size_t n, int32_t enc,
                    std::vector<uint32_t>* out, const std::string& what) const {
    if (max_level == 0) {
      out->assign(n, 0);
      return;
    }
    if (enc != pf::Encoding::RLE) {
      Fail("{}: level encoding {} is not supported (RLE only)", what, NameOf(pf::_Encoding_VALUES_TO_NAMES, enc));
    }
    if (page.size() - *pos < 4) Fail("{}: levels are truncated", what);
    uint32_t len;
    std::memcpy(&len, page.data() + *pos, 4);
    *pos += 4;
    if (len > page.size() - *pos) Fail("{}: levels overrun the page", what);
    DecodeRleHybrid({reinterpret_cast<const uint8_t*>(page.data()) + *pos, len},
                    BitWidth(static_cast<uint32_t>(max_level)), n, out, what);
    *pos += len;
  }

  // Appends one page's level entries and values to `col`.
  void Assemble(const Leaf& leaf, const std::vector<uint32_t>& rep, const std::vector<uint32_t>& def, const Values& v,
                Column* col, int64_t* rows_seen, const std::string& what) const {
    size_t next = 0;
    auto take = [&](bool present) {
      col->valid.push_back(present ? 1 : 0);
      if (leaf.type == PhysicalType::kBoolean || leaf.type == PhysicalType::kInt32 ||
          leaf.type == PhysicalType::kInt64) {
        col->ints.push_back(present ? v.ints[next] : 0);
      } else if (leaf.type == PhysicalType::kFloat || leaf.type == PhysicalType::kDouble) {
        col->reals.push_back(present ? v.reals[next] : 0.0);
      } else {
        col->bytes.push_back(present ? v.bytes[next] : std::string());
      }
      if (present) ++next;
    };
    const int64_t slots_before = static_cast<int64_t>(col->valid.size());
    int64_t slots = slots_before;
    for (size_t i = 0; i < def.size(); ++i) {
      const int d = static_cast<int>(def[i]);
      if (d > leaf.max_def || static_cast<int>(rep[i]) > leaf.max_rep) {
        Fail("{}: level {} / {} above the column's maximum", what, d, rep[i]);
      }
      if (rep[i] == 0) {  // a new row begins
        if (!col->row_null.empty()) col->offsets.push_back(slots);
        col->row_null.push_back(0);
        ++*rows_seen;
      } else if (col->row_null.empty()) {
        Fail("{}: first level entry continues a row", what);
      }
      if (d == leaf.max_def) {
        if (next >= v.size()) Fail("{}: page has fewer values than its levels need", what);
        take(true);
        ++slots;
      } else if (leaf.max_rep > 0 && d >= leaf.rep_def) {
        take(false);  // a null element inside a list
        ++slots;
      } else if (leaf.max_rep == 0 || d < leaf.rep_def - 1) {
        col->row_null.back() = 1;  // the value, or the whole list, is null
      }                            // else: an empty list
    }
    if (next != v.size()) Fail("{}: page has {} values but its levels use {}", what, v.size(), next);
  }

  Column Read(const Leaf& leaf) const {
    Column col;
    col.leaf = &leaf;
    const std::string name = fmt::format("{}", fmt::join(leaf.path, "."));
    // Reserving up front saves the repeated regrowth of the value vectors (a third of the time
    // on the pusht table). The footer is untrusted, so the hint is capped by the file size.
    {
      uint64_t values = 0;
      for (const auto& rg : meta.row_groups) {
        if (leaf.column < rg.columns.size() && rg.columns[leaf.column].meta_data.num_values > 0) {
          values += static_cast<uint64_t>(rg.columns[leaf.column].meta_data.num_values);
        }
      }
      const size_t hint = static_cast<size_t>(std::min<uint64_t>(values, file.size()));
      col.valid.reserve(hint);
      if (leaf.type == PhysicalType::kFloat || leaf.type == PhysicalType::kDouble) {
        col.reals.reserve(hint);
      } else if (leaf.type == PhysicalType::kBoolean || leaf.type == PhysicalType::kInt32 ||
                 leaf.type == PhysicalType::kInt64) {
        col.ints.reserve(hint);
      }
      const size_t rows =
          static_cast<size_t>(std::min<uint64_t>(static_cast<uint64_t>(std::max<int64_t>(meta.num_rows, 0)), hint + 1));
      col.row_null.reserve(rows);
      col.offsets.reserve(rows + 1);
    }
    for (size_t g = 0; g < meta.row_groups.size(); ++g) {
      const pf::RowGroup& rg = meta.row_groups[g];
      const std::string where = fmt::format("{}: column {} row group {}", Where(), name, g);
      if (leaf.column >= rg.columns.size() || !rg.columns[leaf.column].__isset.meta_data) {
        Fail("{}: column chunk missing", where);
      }
      if (rg.columns[leaf.column].__isset.file_path) {
        Fail("{}: column chunk lives in another file, which is not supported", where);
      }
      const pf::ColumnMetaData& md = rg.columns[leaf.column].meta_data;
      if (ToPhysical(md.type, where) != leaf.type) Fail("{}: chunk type differs from schema", where);
      int64_t start = md.data_page_offset;
      if (md.__isset.dictionary_page_offset && md.dictionary_page_offset > 0 && md.dictionary_page_offset < start) {
        start = md.dictionary_page_offset;
      }
      const int64_t file_size = static_cast<int64_t>(file.size());
      if (start < 4 || md.total_compressed_size < 0 || start > file_size ||
          md.total_compressed_size > file_size - start) {
        Fail("{}: chunk byte range [{}, +{}) is outside the file", where, start, md.total_compressed_size);
      }
      const size_t end = static_cast<size_t>(start + md.total_compressed_size);
      size_t pos = static_cast<size_t>(start);
      int64_t levels_read = 0, rows_seen = 0;
      std::unique_ptr<Values> dict;
      for (int page_no = 0; levels_read < md.num_values; ++page_no) {
        const std::string what = fmt::format("{} page {}", where, page_no);
        if (pos >= end) Fail("{}: chunk ends after {} of {} values", what, levels_read, md.num_values);
        pf::PageHeader h;
        pos += ReadThrift(file.data() + pos, end - pos, &h, what);
        if (h.compressed_page_size < 0 || h.uncompressed_page_size < 0 ||
            static_cast<size_t>(h.compressed_page_size) > end - pos) {
          Fail("{}: page of {} bytes overruns the chunk", what, h.compressed_page_size);
        }
        const uint8_t* body = file.data() + pos;
        const size_t body_size = static_cast<size_t>(h.compressed_page_size);
        const size_t raw_size = static_cast<size_t>(h.uncompressed_page_size);
        pos += body_size;
        if (raw_size > (size_t{1} << 31)) Fail("{}: page claims {} bytes", what, raw_size);
        if (h.type == pf::PageType::DICTIONARY_PAGE) {
          if (!h.__isset.dictionary_page_header) Fail("{}: no dictionary page header", what);
          const auto& dh = h.dictionary_page_header;
          if (dh.num_values < 0 || dh.num_values > kMaxPageValues) Fail("{}: bad dictionary size", what);
          std::string page = Decompress(md.codec, body, body_size, raw_size, what);
          dict = std::make_unique<Values>();
          DecodePlain(reinterpret_cast<const uint8_t*>(page.data()), page.size(), leaf,
                      static_cast<size_t>(dh.num_values), dict.get(), what);
          continue;
        }
        std::vector<uint32_t> rep, def;
        Values values;
        if (h.type == pf::PageType::DATA_PAGE) {
          if (!h.__isset.data_page_header) Fail("{}: no data page header", what);
          const auto& dh = h.data_page_header;
          if (dh.num_values < 0 || dh.num_values > kMaxPageValues) Fail("{}: bad value count", what);
          const size_t n = static_cast<size_t>(dh.num_values);
          std::string page = Decompress(md.codec, body, body_size, raw_size, what);
          size_t at = 0;
          ReadV1Levels(page, &at, leaf.max_rep, n, dh.repetition_level_encoding, &rep, what + ": repetition levels");
          ReadV1Levels(page, &at, leaf.max_def, n, dh.definition_level_encoding, &def, what + ": definition levels");
          size_t present = 0;
          for (uint32_t d : def) present += static_cast<int>(d) == leaf.max_def;
          DecodeValues(leaf, dh.encoding, reinterpret_cast<const uint8_t*>(page.data()) + at, page.size() - at, present,
                       dict.get(), &values, what);
          levels_read += dh.num_values;
        } else if (h.type == pf::PageType::DATA_PAGE_V2) {
          if (!h.__isset.data_page_header_v2) Fail("{}: no v2 data page header", what);
          const auto& dh = h.data_page_header_v2;
          if (dh.num_values < 0 || dh.num_values > kMaxPageValues || dh.repetition_levels_byte_length < 0 ||
              dh.definition_levels_byte_length < 0 ||
              static_cast<size_t>(dh.repetition_levels_byte_length) +
                      static_cast<size_t>(dh.definition_levels_byte_length) >
                  body_size) {
            Fail("{}: bad v2 page header", what);
          }
          const size_t n = static_cast<size_t>(dh.num_values);
          const size_t rl = static_cast<size_t>(dh.repetition_levels_byte_length);
          const size_t dl = static_cast<size_t>(dh.definition_levels_byte_length);
          if (leaf.max_rep > 0) {
            DecodeRleHybrid({body, rl}, BitWidth(static_cast<uint32_t>(leaf.max_rep)), n, &rep,
                            what + ": repetition levels");
          } else {
            rep.assign(n, 0);
          }
          if (leaf.max_def > 0) {
            DecodeRleHybrid({body + rl, dl}, BitWidth(static_cast<uint32_t>(leaf.max_def)), n, &def,
                            what + ": definition levels");
          } else {
            def.assign(n, 0);
          }
          const bool compressed = !dh.__isset.is_compressed || dh.is_compressed;
          const uint8_t* data = body + rl + dl;
          const size_t data_size = body_size - rl - dl;
          if (raw_size < rl + dl) Fail("{}: uncompressed size smaller than its levels", what);
          std::string page = compressed ? Decompress(md.codec, data, data_size, raw_size - rl - dl, what)
                                        : std::string(reinterpret_cast<const char*>(data), data_size);
          size_t present = 0;
          for (uint32_t d : def) present += static_cast<int>(d) == leaf.max_def;
          DecodeValues(leaf, dh.encoding, reinterpret_cast<const uint8_t*>(page.data()), page.size(), present,
                       dict.get(), &values, what);
          levels_read += dh.num_values;
        } else {
          continue;  // INDEX_PAGE: nothing a reader needs
        }
        Assemble(leaf, rep, def, values, &col, &rows_seen, what);
      }
      if (rows_seen != rg.num_rows) {
        Fail("{}: {} rows decoded, row group says {}", where, rows_seen, rg.num_rows);
      }
    }
    col.offsets.push_back(static_cast<int64_t>(col.valid.size()));
    if (col.row_null.empty()) col.offsets.assign(1, 0);
    return col;
  }
};

ParquetFile::ParquetFile(const fs::path& path) : impl_(std::make_unique<Impl>(path)) {
  const MappedFile& f = impl_->file;
  const std::string where = path.string();
  if (f.size() < 12) Fail("{}: {} bytes is too small for a Parquet file", where, f.size());
  if (std::memcmp(f.data(), "PAR1", 4) != 0) Fail("{}: bad magic at start (not a Parquet file)", where);
  if (std::memcmp(f.data() + f.size() - 4, "PAR1", 4) != 0) {
    Fail("{}: bad magic at end (truncated, or an encrypted PARE file)", where);
  }
  uint32_t footer_len;
  std::memcpy(&footer_len, f.data() + f.size() - 8, 4);
  if (footer_len > f.size() - 12) Fail("{}: footer length {} exceeds the file", where, footer_len);
  const uint8_t* footer = f.data() + f.size() - 8 - footer_len;
  ReadThrift(footer, footer_len, &impl_->meta, where + ": footer");
  if (impl_->meta.schema.empty()) Fail("{}: empty schema", where);
  const pf::SchemaElement& root = impl_->meta.schema[0];
  size_t next = 1;
  for (int c = 0; c < root.num_children; ++c) next = impl_->Walk(next, {}, 0, 0, 0);
  if (next != impl_->meta.schema.size())
    Fail("{}: schema has {} stray elements", where, impl_->meta.schema.size() - next);
  int64_t rows = 0;
  for (const auto& rg : impl_->meta.row_groups) {
    if (rg.num_rows < 0 || rg.columns.size() != impl_->leaves.size()) {
      Fail("{}: row group with {} column chunks for {} leaf columns", where, rg.columns.size(), impl_->leaves.size());
    }
    rows += rg.num_rows;
  }
  if (rows != impl_->meta.num_rows)
    Fail("{}: row groups hold {} rows, footer says {}", where, rows, impl_->meta.num_rows);
}

ParquetFile::~ParquetFile() = default;

const fs::path& ParquetFile::path() const { return impl_->file.path(); }
int64_t ParquetFile::num_rows() const { return impl_->meta.num_rows; }
size_t ParquetFile::num_row_groups() const { return impl_->meta.row_groups.size(); }
int64_t ParquetFile::row_group_rows(size_t g) const { return impl_->meta.row_groups.at(g).num_rows; }
const std::vector<Leaf>& ParquetFile::leaves() const { return impl_->leaves; }

std::vector<std::string> ParquetFile::fields() const {
  std::vector<std::string> out;
  for (const Leaf& l : impl_->leaves) {
    if (out.empty() || out.back() != l.path[0]) out.push_back(l.path[0]);
  }
  return out;
}

const std::string* ParquetFile::metadata(const std::string& key) const {
  for (const auto& kv : impl_->meta.key_value_metadata) {
    if (kv.key == key) return &kv.value;
  }
  return nullptr;
}

const Leaf* ParquetFile::Find(const std::string& field, const std::string& child) const {
  const Leaf* found = nullptr;
  for (const Leaf& l : impl_->leaves) {
    if (l.path[0] != field) continue;
    if (!child.empty() && (l.path.size() < 2 || l.path.back() != child)) continue;
    if (found != nullptr) {
      Fail("{}: field {} has several leaf columns; name the member", path().string(), field);
    }
    found = &l;
  }
  return found;
}

Column ParquetFile::Read(const Leaf& leaf) const { return impl_->Read(leaf); }

}  // namespace vlaf::ingest::parquet
