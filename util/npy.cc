#include "util/npy.h"

#include <cstring>
#include <fstream>
#include <regex>
#include <sstream>

#include "util/error.h"

namespace vlaf {

namespace {
constexpr char kMagic[] = "\x93NUMPY";
}  // namespace

std::string NpyInt64(const std::vector<int64_t>& values, const std::vector<size_t>& shape) {
  size_t n = 1;
  std::string dims;
  for (size_t d : shape) {
    n *= d;
    dims += std::to_string(d) + ",";
  }
  if (n != values.size()) Fail("npy: shape holds {} values, given {}", n, values.size());
  if (shape.size() > 1) dims.pop_back();  // numpy writes (n,) but (r, c)
  std::string header = "{'descr': '<i8', 'fortran_order': False, 'shape': (" + dims + "), }";
  // The spec pads the header with spaces and a newline so the data starts 64-byte aligned.
  const size_t unpadded = 10 + header.size() + 1;
  header.append((64 - unpadded % 64) % 64, ' ');
  header += '\n';
  std::string out(kMagic, 6);
  out += '\x01';
  out += '\x00';
  const uint16_t len = static_cast<uint16_t>(header.size());
  out += static_cast<char>(len & 0xff);
  out += static_cast<char>(len >> 8);
  out += header;
  out.append(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(int64_t));
  return out;
}

std::vector<int64_t> ReadNpyInt64(const std::filesystem::path& path, std::vector<size_t>* shape) {
  std::ifstream in(path, std::ios::binary);
  if (!in) Fail("{}: cannot open", path.string());
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string bytes = ss.str();
  if (bytes.size() < 10 || bytes.compare(0, 6, kMagic, 6) != 0) Fail("{}: not a .npy file", path.string());
  const int major = static_cast<uint8_t>(bytes[6]);
  size_t header_len, start;
  if (major == 1) {
    header_len = static_cast<uint8_t>(bytes[8]) | (static_cast<size_t>(static_cast<uint8_t>(bytes[9])) << 8);
    start = 10;
  } else if (major == 2 || major == 3) {
    if (bytes.size() < 12) Fail("{}: truncated .npy header", path.string());
    uint32_t l;
    std::memcpy(&l, bytes.data() + 8, 4);
    header_len = l;
    start = 12;
  } else {
    Fail("{}: .npy format version {} is not supported", path.string(), major);
  }
  if (start + header_len > bytes.size()) Fail("{}: truncated .npy header", path.string());
  const std::string header = bytes.substr(start, header_len);
  std::smatch m;
  if (!std::regex_search(header, std::regex(R"('descr':\s*'<i8')"))) {
    Fail("{}: expected int64 ('<i8') values, header is {}", path.string(), header);
  }
  if (std::regex_search(header, std::regex(R"('fortran_order':\s*True)"))) {
    Fail("{}: Fortran-order arrays are not supported", path.string());
  }
  if (!std::regex_search(header, m, std::regex(R"('shape':\s*\(([0-9,\s]*)\))"))) {
    Fail("{}: no shape in .npy header {}", path.string(), header);
  }
  std::vector<size_t> dims;
  size_t n = 1;
  std::stringstream shape_text(m[1].str());
  for (std::string part; std::getline(shape_text, part, ',');) {
    if (part.find_first_not_of(" ") == std::string::npos) continue;
    dims.push_back(std::stoull(part));
    n *= dims.back();
  }
  const size_t data = start + header_len;
  if (bytes.size() - data != n * sizeof(int64_t)) {
    Fail("{}: shape holds {} values but the file has {} data bytes", path.string(), n, bytes.size() - data);
  }
  std::vector<int64_t> values(n);
  std::memcpy(values.data(), bytes.data() + data, n * sizeof(int64_t));
  if (shape) *shape = dims;
  return values;
}

}  // namespace vlaf
