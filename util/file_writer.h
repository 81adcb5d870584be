// Buffered append-only writer for the binary tables and blobs the stages produce.
#pragma once

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <span>
#include <string_view>

namespace vlaf {

class FileWriter {
 public:
  // Creates (truncates) `path`. Throws Error naming the file on failure.
  explicit FileWriter(const std::filesystem::path& path);
  ~FileWriter();
  FileWriter(const FileWriter&) = delete;
  FileWriter& operator=(const FileWriter&) = delete;

  // Appends bytes; throws Error naming the file on a short write.
  void Append(const void* data, size_t n);
  void Append(std::span<const uint8_t> bytes) { Append(bytes.data(), bytes.size()); }
  void Append(std::string_view s) { Append(s.data(), s.size()); }
  template <typename T>
  void AppendPod(const T& value) {
    Append(&value, sizeof(T));
  }

  // Bytes appended so far.
  uint64_t size() const { return size_; }

  // Flushes, fsyncs and closes. Required before the file is used; throws on failure.
  void Close();

 private:
  std::filesystem::path path_;
  std::FILE* file_ = nullptr;
  uint64_t size_ = 0;
};

// Writes `contents` to `path` through a temporary sibling and a rename, so readers see either the
// old file or the complete new one.
void WriteFileAtomic(const std::filesystem::path& path, std::string_view contents);

}  // namespace vlaf
