// Writes TFRecord files (the framing TfRecordReader reads: length, masked CRC-32C of the
// length, data, masked CRC-32C of the data), for sources the project generates itself.
#pragma once

#include <filesystem>
#include <string_view>

#include "util/file_writer.h"

namespace vlaf::ingest {

class TfRecordWriter {
 public:
  // Creates `path`. Throws Error naming the file on failure.
  explicit TfRecordWriter(const std::filesystem::path& path) : out_(path) {}
  void Write(std::string_view record);
  // Flushes and closes; required before the file is read.
  void Close() { out_.Close(); }

 private:
  FileWriter out_;
};

}  // namespace vlaf::ingest
