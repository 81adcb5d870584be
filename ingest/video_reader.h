// Frames of an mp4 (AV1, H.264, ... whatever the FFmpeg behind OpenCV decodes) fetched by
// timestamp, re-encoded for the store as PNG (lossless) or JPEG at a stated quality.
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace vlaf::ingest {

struct FrameEncoding {
  std::string codec = "png";  // "png" or "jpeg"
  int jpeg_quality = 95;
};

class VideoReader {
 public:
  // Opens `path`. Throws Error naming the file when it is missing or cannot be decoded.
  VideoReader(const std::filesystem::path& path, double fps, FrameEncoding encoding);
  ~VideoReader();
  VideoReader(const VideoReader&) = delete;
  VideoReader& operator=(const VideoReader&) = delete;

  // The frames at `timestamps` (seconds, ascending), each the decoded frame whose presentation
  // time is within half a frame period of the request, encoded per FrameEncoding. Requests
  // should come in increasing time across calls (one episode after another); an earlier time
  // reopens the file. Throws Error naming the file and the timestamp when the video has no
  // frame there (e.g. it is shorter than the episode), or a frame has the wrong size.
  std::vector<std::string> Frames(const std::vector<double>& timestamps, int height, int width);

  const std::filesystem::path& path() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vlaf::ingest
