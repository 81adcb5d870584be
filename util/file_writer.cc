#include "util/file_writer.h"

#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "util/error.h"

namespace vlaf {

FileWriter::FileWriter(const std::filesystem::path& path) : path_(path) {
  file_ = std::fopen(path.c_str(), "wb");
  if (file_ == nullptr) Fail("{}: cannot create: {}", path.string(), std::strerror(errno));
  std::setvbuf(file_, nullptr, _IOFBF, 1 << 20);
}

FileWriter::~FileWriter() {
  if (file_ != nullptr) std::fclose(file_);
}

void FileWriter::Append(const void* data, size_t n) {
  if (file_ == nullptr) Fail("{}: write after close", path_.string());
  if (n == 0) return;
  if (std::fwrite(data, 1, n, file_) != n) {
    Fail("{}: write failed after {} bytes: {}", path_.string(), size_, std::strerror(errno));
  }
  size_ += n;
}

void FileWriter::Close() {
  if (file_ == nullptr) return;
  std::FILE* f = file_;
  file_ = nullptr;
  bool ok = std::fflush(f) == 0 && ::fsync(::fileno(f)) == 0;
  int err = errno;
  ok = (std::fclose(f) == 0) && ok;
  if (!ok) Fail("{}: cannot flush to disk: {}", path_.string(), std::strerror(err));
}

void WriteFileAtomic(const std::filesystem::path& path, std::string_view contents) {
  std::filesystem::path tmp = path;
  tmp += ".tmp-" + std::to_string(::getpid());
  {
    FileWriter w(tmp);
    w.Append(contents);
    w.Close();
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::filesystem::remove(tmp);
    Fail("{}: cannot rename into place: {}", path.string(), ec.message());
  }
}

}  // namespace vlaf
