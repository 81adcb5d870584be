#include "index/embedding_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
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
    Fail("{}: header says {} x {} floats but the file has {} bytes", path.string(), rows, dim, file_.size());
  }
  rows_ = rows;
  dim_ = static_cast<int>(dim);
  data_ = reinterpret_cast<const float*>(file_.data() + kHeader);
}

namespace {

std::string Header(const std::string& kind, size_t n, int d) {
  if (kind.size() >= 40) Fail("embedding kind \"{}\" is too long", kind);
  std::string bytes(kHeader, '\0');
  std::memcpy(bytes.data(), kMagic, 8);
  const uint32_t dim = static_cast<uint32_t>(d);
  const uint64_t rows = n;
  std::memcpy(bytes.data() + 8, &dim, 4);
  std::memcpy(bytes.data() + 16, &rows, 8);
  std::memcpy(bytes.data() + 24, kind.data(), kind.size());
  return bytes;
}

void WriteAt(int fd, const void* data, size_t n, uint64_t at, const std::filesystem::path& path) {
  const char* p = static_cast<const char*>(data);
  while (n > 0) {
    const ssize_t w = ::pwrite(fd, p, n, static_cast<off_t>(at));
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) Fail("{}: write failed: {}", path.string(), std::strerror(errno));
    p += w;
    n -= static_cast<size_t>(w);
    at += static_cast<uint64_t>(w);
  }
}

}  // namespace

EmbeddingFileWriter::EmbeddingFileWriter(const std::filesystem::path& path, const std::string& kind, size_t rows,
                                         int dim, bool create)
    : path_(path), tmp_(path.string() + ".tmp"), rows_(rows), dim_(dim) {
  const std::string header = Header(kind, rows, dim);
  fd_ = ::open(tmp_.c_str(), create ? O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC : O_RDWR | O_CLOEXEC, 0644);
  if (fd_ < 0) Fail("{}: cannot open: {}", tmp_.string(), std::strerror(errno));
  const uint64_t bytes = kHeader + rows * static_cast<uint64_t>(dim) * sizeof(float);
  if (create) {
    WriteAt(fd_, header.data(), header.size(), 0, tmp_);
    if (::ftruncate(fd_, static_cast<off_t>(bytes)) != 0) {
      Fail("{}: cannot size to {} bytes: {}", tmp_.string(), bytes, std::strerror(errno));
    }
  } else {
    std::string have(kHeader, '\0');
    if (::pread(fd_, have.data(), kHeader, 0) != static_cast<ssize_t>(kHeader) || have != header ||
        ::lseek(fd_, 0, SEEK_END) != static_cast<off_t>(bytes)) {
      Fail("{}: not the {} x {} {} file this job is writing", tmp_.string(), rows, dim, kind);
    }
  }
}

EmbeddingFileWriter::~EmbeddingFileWriter() {
  if (fd_ >= 0) ::close(fd_);
}

void EmbeddingFileWriter::WriteRows(size_t first, size_t n, const float* x) {
  if (fd_ < 0) Fail("{}: WriteRows after Close", tmp_.string());
  if (first + n > rows_) Fail("{}: rows [{}, {}) past its {} rows", tmp_.string(), first, first + n, rows_);
  const size_t row = static_cast<size_t>(dim_) * sizeof(float);
  WriteAt(fd_, x, n * row, kHeader + first * row, tmp_);
}

void EmbeddingFileWriter::Close() {
  if (fd_ < 0) return;
  if (::fsync(fd_) != 0) Fail("{}: fsync failed: {}", tmp_.string(), std::strerror(errno));
  ::close(fd_);
  fd_ = -1;
}

void EmbeddingFileWriter::Commit() {
  Close();
  std::error_code ec;
  std::filesystem::rename(tmp_, path_, ec);
  if (ec) Fail("{}: cannot rename {} into place: {}", path_.string(), tmp_.string(), ec.message());
}

void WriteEmbeddings(const std::filesystem::path& path, const std::string& kind, size_t n, int d, const float* x) {
  std::string bytes = Header(kind, n, d);
  bytes.append(reinterpret_cast<const char*>(x), n * static_cast<size_t>(d) * sizeof(float));
  WriteFileAtomic(path, bytes);
}

}  // namespace vlaf::index
