#include "ingest/zarr_array.h"

#include <blosc.h>
#include <fmt/format.h>

#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>

#include "util/error.h"

namespace vlaf::ingest {

namespace fs = std::filesystem;

namespace {

std::string ReadWholeFile(const fs::path& path, const char* what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) Fail("{}: cannot open {}", path.string(), what);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) Fail("{}: read error", path.string());
  return bytes;
}

// `j[key]` must exist; returns it.
const nlohmann::json& Key(const nlohmann::json& j, const char* key, const fs::path& file) {
  auto it = j.find(key);
  if (it == j.end()) Fail("{}: missing key \"{}\"", file.string(), key);
  return *it;
}

std::vector<int64_t> Extents(const nlohmann::json& j, const char* key, const fs::path& file) {
  const nlohmann::json& v = Key(j, key, file);
  if (!v.is_array() || v.empty()) Fail("{}: \"{}\" is not a non-empty list", file.string(), key);
  std::vector<int64_t> out;
  for (const auto& d : v) {
    if (!d.is_number_integer() || d.get<int64_t>() < 0) {
      Fail("{}: \"{}\" holds {}, not a non-negative integer", file.string(), key, d.dump());
    }
    out.push_back(d.get<int64_t>());
  }
  return out;
}

template <typename T>
T LoadLE(const uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof v);  // the host is little-endian (x86-64, aarch64)
  return v;
}

}  // namespace

ZarrArray ZarrArray::Open(const fs::path& dir) {
  const fs::path file = dir / ".zarray";
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(ReadWholeFile(file, "the array's .zarray (is this a Zarr v2 array?)"));
  } catch (const nlohmann::json::exception& e) {
    Fail("{}: not JSON: {}", file.string(), e.what());
  }
  if (!j.is_object()) Fail("{}: not a JSON object", file.string());
  ZarrArray a;
  a.dir_ = dir;
  if (Key(j, "zarr_format", file) != 2)
    Fail("{}: zarr_format {} (only 2 is read)", file.string(), j["zarr_format"].dump());
  if (Key(j, "order", file) != "C") Fail("{}: order {} (only C order is read)", file.string(), j["order"].dump());
  if (j.contains("filters") && !j["filters"].is_null()) {
    Fail("{}: filters {} (only arrays without filters are read)", file.string(), j["filters"].dump());
  }
  a.shape_ = Extents(j, "shape", file);
  const std::vector<int64_t> chunks = Extents(j, "chunks", file);
  if (chunks.size() != a.shape_.size()) {
    Fail("{}: chunks has {} dimensions, shape {}", file.string(), chunks.size(), a.shape_.size());
  }
  for (size_t d = 1; d < chunks.size(); ++d) {
    if (chunks[d] != a.shape_[d]) {
      Fail(
          "{}: chunked along dimension {} ({} of {}); only arrays chunked along the first "
          "dimension are read",
          file.string(), d, chunks[d], a.shape_[d]);
    }
    a.row_elements_ *= a.shape_[d];
  }
  a.chunk_rows_ = chunks[0];
  if (a.chunk_rows_ == 0) Fail("{}: chunks[0] is 0", file.string());
  a.chunk_dims_ = static_cast<int>(chunks.size());
  if (j.contains("dimension_separator") && j["dimension_separator"] != ".") {
    Fail("{}: dimension_separator {} (only \".\" is read)", file.string(), j["dimension_separator"].dump());
  }
  const nlohmann::json& dtype = Key(j, "dtype", file);
  if (!dtype.is_string()) Fail("{}: dtype {} is not a simple numpy type", file.string(), dtype.dump());
  a.dtype_ = dtype.get<std::string>();
  const std::string& t = a.dtype_;
  const bool known = t.size() >= 3 && (t[1] == 'f' || t[1] == 'i' || t[1] == 'u' || t[1] == 'b') &&
                     (t.substr(2) == "1" || t.substr(2) == "2" || t.substr(2) == "4" || t.substr(2) == "8");
  if (!known) Fail("{}: dtype \"{}\" is not a numeric numpy type", file.string(), t);
  a.kind_ = t[1];
  a.item_size_ = t[2] - '0';
  if ((a.kind_ == 'f' && a.item_size_ < 4) || (a.kind_ == 'b' && a.item_size_ != 1)) {
    Fail("{}: dtype \"{}\" is not read", file.string(), t);
  }
  if (t[0] == '>' && a.item_size_ > 1) Fail("{}: dtype \"{}\" is big-endian (not read)", file.string(), t);
  if (t[0] != '<' && t[0] != '|' && t[0] != '>') Fail("{}: dtype \"{}\" has no byte order", file.string(), t);
  const nlohmann::json& comp = Key(j, "compressor", file);
  if (!comp.is_null()) {
    if (!comp.is_object() || comp.value("id", "") != "blosc") {
      Fail("{}: compressor {} (only blosc or none is read)", file.string(), comp.dump());
    }
    a.blosc_ = true;
  }
  // Guard the size arithmetic of ReadRows against absurd headers.
  if (a.row_elements_ > (int64_t{1} << 32) || a.chunk_rows_ > (int64_t{1} << 32) ||
      a.chunk_rows_ * a.row_elements_ * a.item_size_ > (int64_t{1} << 34)) {
    Fail("{}: chunks of {} rows x {} elements are too large", file.string(), a.chunk_rows_, a.row_elements_);
  }
  return a;
}

std::vector<uint8_t> ZarrArray::Chunk(int64_t i) const {
  std::string name = std::to_string(i);
  for (int d = 1; d < chunk_dims_; ++d) name += ".0";
  const fs::path path = dir_ / name;
  if (!fs::exists(path)) Fail("{}: chunk {} is missing", path.string(), i);
  const std::string raw = ReadWholeFile(path, "the chunk");
  const size_t want = static_cast<size_t>(chunk_rows_ * row_elements_ * item_size_);
  std::vector<uint8_t> out(want);
  if (!blosc_) {
    if (raw.size() != want) Fail("{}: {} bytes, an uncompressed chunk holds {}", path.string(), raw.size(), want);
    std::memcpy(out.data(), raw.data(), want);
    return out;
  }
  size_t nbytes = 0;
  if (blosc_cbuffer_validate(raw.data(), raw.size(), &nbytes) < 0) {
    Fail("{}: not a valid blosc frame ({} bytes)", path.string(), raw.size());
  }
  if (nbytes != want) Fail("{}: the blosc frame holds {} bytes, a chunk is {}", path.string(), nbytes, want);
  const int got = blosc_decompress_ctx(raw.data(), out.data(), want, 1);
  if (got < 0 || static_cast<size_t>(got) != want) {
    Fail("{}: blosc cannot decompress the chunk (code {})", path.string(), got);
  }
  return out;
}

std::vector<uint8_t> ZarrArray::ReadRows(int64_t begin, int64_t end) const {
  if (begin < 0 || begin > end || end > rows()) {
    Fail("{}: rows [{}, {}) are outside the array's {} rows", dir_.string(), begin, end, rows());
  }
  const size_t row_bytes = static_cast<size_t>(row_elements_ * item_size_);
  std::vector<uint8_t> out(static_cast<size_t>(end - begin) * row_bytes);
  for (int64_t c = begin / chunk_rows_; c * chunk_rows_ < end; ++c) {
    const std::vector<uint8_t> chunk = Chunk(c);
    const int64_t lo = std::max(begin, c * chunk_rows_), hi = std::min(end, (c + 1) * chunk_rows_);
    std::memcpy(out.data() + (lo - begin) * row_bytes, chunk.data() + (lo - c * chunk_rows_) * row_bytes,
                static_cast<size_t>(hi - lo) * row_bytes);
  }
  return out;
}

std::vector<float> ZarrArray::ReadFloats(int64_t begin, int64_t end) const {
  const std::vector<uint8_t> raw = ReadRows(begin, end);
  const size_t n = raw.size() / item_size_;
  std::vector<float> out(n);
  const uint8_t* p = raw.data();
  for (size_t k = 0; k < n; ++k, p += item_size_) {
    switch (kind_ * 16 + item_size_) {
      case 'f' * 16 + 4:
        out[k] = LoadLE<float>(p);
        break;
      case 'f' * 16 + 8:
        out[k] = static_cast<float>(LoadLE<double>(p));
        break;
      case 'i' * 16 + 1:
        out[k] = static_cast<float>(LoadLE<int8_t>(p));
        break;
      case 'i' * 16 + 2:
        out[k] = static_cast<float>(LoadLE<int16_t>(p));
        break;
      case 'i' * 16 + 4:
        out[k] = static_cast<float>(LoadLE<int32_t>(p));
        break;
      case 'i' * 16 + 8:
        out[k] = static_cast<float>(LoadLE<int64_t>(p));
        break;
      case 'u' * 16 + 1:
      case 'b' * 16 + 1:
        out[k] = static_cast<float>(*p);
        break;
      case 'u' * 16 + 2:
        out[k] = static_cast<float>(LoadLE<uint16_t>(p));
        break;
      case 'u' * 16 + 4:
        out[k] = static_cast<float>(LoadLE<uint32_t>(p));
        break;
      default:
        out[k] = static_cast<float>(LoadLE<uint64_t>(p));
        break;
    }
  }
  return out;
}

std::vector<int64_t> ZarrArray::ReadInts(int64_t begin, int64_t end) const {
  if (kind_ == 'f') Fail("{}: dtype {} is not an integer type", dir_.string(), dtype_);
  const std::vector<uint8_t> raw = ReadRows(begin, end);
  const size_t n = raw.size() / item_size_;
  std::vector<int64_t> out(n);
  const uint8_t* p = raw.data();
  for (size_t k = 0; k < n; ++k, p += item_size_) {
    switch (kind_ * 16 + item_size_) {
      case 'i' * 16 + 1:
        out[k] = LoadLE<int8_t>(p);
        break;
      case 'i' * 16 + 2:
        out[k] = LoadLE<int16_t>(p);
        break;
      case 'i' * 16 + 4:
        out[k] = LoadLE<int32_t>(p);
        break;
      case 'i' * 16 + 8:
        out[k] = LoadLE<int64_t>(p);
        break;
      case 'u' * 16 + 1:
      case 'b' * 16 + 1:
        out[k] = *p;
        break;
      case 'u' * 16 + 2:
        out[k] = LoadLE<uint16_t>(p);
        break;
      case 'u' * 16 + 4:
        out[k] = LoadLE<uint32_t>(p);
        break;
      default: {
        const uint64_t v = LoadLE<uint64_t>(p);
        if (v > static_cast<uint64_t>(INT64_MAX)) Fail("{}: value {} does not fit int64", dir_.string(), v);
        out[k] = static_cast<int64_t>(v);
      }
    }
  }
  return out;
}

}  // namespace vlaf::ingest
