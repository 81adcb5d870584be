#include "index/embedding_file.h"

#include <cstring>

#include "util/error.h"
#include "util/file_writer.h"

namespace vlaf::index {

namespace {
constexpr char kMagic[8] = {'V', 'L', 'A', 'F', 'E', 'M', 'B', '1'};
constexpr size_t kHeader = 64;
}  // namespace

EmbeddingMatrix::EmbeddingMatrix(const std::filesystem::path& path) : file_(path) {
  if (file_.size() < kHeader || std::memcmp(file_.data(), kMagic, 8) != 0) {
    Fail("{}: not an embedding file (bad magic)", path.string());
  }
  uint32_t dim;
  uint64_t rows;
  std::memcpy(&dim, file_.data() + 8, 4);
  std::memcpy(&rows, file_.data() + 16, 8);
  const char* kind = reinterpret_cast<const char*>(file_.data() + 24);
  kind_.assign(kind, strnlen(kind, 40));
  if (dim == 0 || dim > (1u << 20) || rows > (file_.size() - kHeader) / (4ull * dim) ||
      kHeader + rows * dim * 4 != file_.size()) {
    Fail("{}: header says {} x {} floats but the file has {} bytes", path.string(), rows, dim,
         file_.size());
  }
  rows_ = rows;
  dim_ = static_cast<int>(dim);
  data_ = reinterpret_cast<const float*>(file_.data() + kHeader);
}

void WriteEmbeddings(const std::filesystem::path& path, const std::string& kind, size_t n, int d,
                     const float* x) {
  if (kind.size() >= 40) Fail("embedding kind \"{}\" is too long", kind);
  std::string bytes(kHeader, '\0');
  std::memcpy(bytes.data(), kMagic, 8);
  const uint32_t dim = static_cast<uint32_t>(d);
  const uint64_t rows = n;
  std::memcpy(bytes.data() + 8, &dim, 4);
  std::memcpy(bytes.data() + 16, &rows, 8);
  std::memcpy(bytes.data() + 24, kind.data(), kind.size());
  bytes.append(reinterpret_cast<const char*>(x), n * static_cast<size_t>(d) * sizeof(float));
  WriteFileAtomic(path, bytes);
}

}  // namespace vlaf::index
