#include "policy/safetensors.h"

#include <cstring>
#include <nlohmann/json.hpp>

#include "util/error.h"
#include "util/file_writer.h"
#include "util/mapped_file.h"

namespace vlaf::policy {

namespace {

size_t DtypeSize(const std::string& dtype, const std::string& origin) {
  static const std::map<std::string, size_t> kSizes = {{"F64", 8}, {"F32", 4}, {"F16", 2}, {"BF16", 2}, {"I64", 8},
                                                       {"I32", 4}, {"I16", 2}, {"I8", 1},  {"U8", 1},   {"BOOL", 1}};
  auto it = kSizes.find(dtype);
  if (it == kSizes.end()) Fail("{}: unknown dtype \"{}\"", origin, dtype);
  return it->second;
}

size_t Bytes(const SafeTensor& t, const std::string& origin) {
  size_t n = DtypeSize(t.dtype, origin);
  for (int64_t d : t.shape) {
    if (d < 0) Fail("{}: negative dimension", origin);
    n *= static_cast<size_t>(d);
  }
  return n;
}

}  // namespace

void WriteSafetensors(const std::filesystem::path& path, const std::map<std::string, SafeTensor>& tensors,
                      const std::map<std::string, std::string>& metadata) {
  nlohmann::json header = nlohmann::json::object();
  if (!metadata.empty()) header["__metadata__"] = metadata;
  uint64_t offset = 0;
  for (const auto& [name, t] : tensors) {
    const size_t n = Bytes(t, path.string() + ": " + name);
    if (n != t.data.size())
      Fail("{}: tensor {} has {} bytes, its shape needs {}", path.string(), name, t.data.size(), n);
    header[name] = {{"dtype", t.dtype}, {"shape", t.shape}, {"data_offsets", {offset, offset + n}}};
    offset += n;
  }
  std::string text = header.dump();
  text.append((8 - text.size() % 8) % 8, ' ');
  std::string out(8, '\0');
  const uint64_t len = text.size();
  for (int i = 0; i < 8; ++i) out[i] = static_cast<char>((len >> (8 * i)) & 0xff);
  out += text;
  out.reserve(out.size() + offset);
  for (const auto& [name, t] : tensors) out.append(reinterpret_cast<const char*>(t.data.data()), t.data.size());
  WriteFileAtomic(path, out);
}

std::map<std::string, SafeTensor> ReadSafetensors(const std::filesystem::path& path,
                                                  std::map<std::string, std::string>* metadata) {
  MappedFile file(path);
  const std::string where = path.string();
  const uint8_t* p = file.data();
  if (file.size() < 8) Fail("{}: too short for a safetensors file", where);
  uint64_t len = 0;
  for (int i = 0; i < 8; ++i) len |= static_cast<uint64_t>(p[i]) << (8 * i);
  if (len > file.size() - 8) Fail("{}: header length {} exceeds the file", where, len);
  const nlohmann::json header = nlohmann::json::parse(p + 8, p + 8 + len, nullptr, false);
  if (!header.is_object()) Fail("{}: the header is not a JSON object", where);
  const uint64_t data_size = file.size() - 8 - len;
  const uint8_t* data = p + 8 + len;
  std::map<std::string, SafeTensor> out;
  std::vector<std::pair<uint64_t, uint64_t>> ranges;
  for (const auto& [name, v] : header.items()) {
    if (name == "__metadata__") {
      if (metadata) {
        try {
          *metadata = v.get<std::map<std::string, std::string>>();
        } catch (const nlohmann::json::exception&) {
          Fail("{}: __metadata__ must map strings to strings", where);
        }
      }
      continue;
    }
    const std::string origin = where + ": tensor " + name;
    SafeTensor t;
    uint64_t begin, end;
    try {
      t.dtype = v.at("dtype").get<std::string>();
      t.shape = v.at("shape").get<std::vector<int64_t>>();
      begin = v.at("data_offsets").at(0).get<uint64_t>();
      end = v.at("data_offsets").at(1).get<uint64_t>();
    } catch (const nlohmann::json::exception& e) {
      Fail("{}: bad entry: {}", origin, e.what());
    }
    if (begin > end || end > data_size)
      Fail("{}: offsets [{}, {}) outside the {} data bytes", origin, begin, end, data_size);
    if (end - begin != Bytes(t, origin))
      Fail("{}: {} bytes for shape and dtype needing {}", origin, end - begin, Bytes(t, origin));
    t.data.assign(data + begin, data + end);
    ranges.push_back({begin, end});
    out[name] = std::move(t);
  }
  std::sort(ranges.begin(), ranges.end());
  uint64_t at = 0;
  for (const auto& [b, e] : ranges) {
    if (b != at) Fail("{}: tensor data overlaps or leaves a hole at byte {}", where, at);
    at = e;
  }
  if (at != data_size) Fail("{}: {} trailing bytes after the last tensor", where, data_size - at);
  return out;
}

}  // namespace vlaf::policy
