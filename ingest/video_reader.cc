#include "ingest/video_reader.h"

#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "util/error.h"

namespace vlaf::ingest {

struct VideoReader::Impl {
  std::filesystem::path path;
  double fps;
  FrameEncoding encoding;
  cv::VideoCapture cap;
  cv::Mat frame;  // the last decoded frame
  double frame_time = -1;
  bool eof = false;

  void Open() {
    cap.release();
    if (!std::filesystem::exists(path)) Fail("{}: video file is missing", path.string());
    if (!cap.open(path.string(), cv::CAP_FFMPEG)) {
      Fail("{}: cannot open video (codec not supported by this FFmpeg?)", path.string());
    }
    frame_time = -1;
    eof = false;
  }

  // Decodes the next frame; false at the end of the stream.
  bool Advance() {
    if (eof) return false;
    if (!cap.read(frame) || frame.empty()) {
      eof = true;
      return false;
    }
    // OpenCV reports 0 ms for frames flushed out of the decoder at the end of the stream; such a
    // frame follows its predecessor by one frame period (LeRobot videos are constant-rate).
    const double pts = cap.get(cv::CAP_PROP_POS_MSEC) / 1000.0;
    frame_time = (frame_time >= 0 && pts <= frame_time) ? frame_time + 1.0 / fps : pts;
    return true;
  }
};

VideoReader::VideoReader(const std::filesystem::path& path, double fps, FrameEncoding encoding)
    : impl_(std::make_unique<Impl>()) {
  impl_->path = path;
  impl_->fps = fps;
  impl_->encoding = std::move(encoding);
  if (impl_->encoding.codec != "png" && impl_->encoding.codec != "jpeg") {
    Fail("video frames can be stored as png or jpeg, not \"{}\"", impl_->encoding.codec);
  }
  impl_->Open();
}

VideoReader::~VideoReader() = default;

const std::filesystem::path& VideoReader::path() const { return impl_->path; }

std::vector<std::string> VideoReader::Frames(const std::vector<double>& timestamps, int height, int width) {
  Impl& v = *impl_;
  const double tolerance = 0.5 / v.fps;
  std::vector<std::string> out;
  std::vector<int> params;
  if (v.encoding.codec == "jpeg") params = {cv::IMWRITE_JPEG_QUALITY, v.encoding.jpeg_quality};
  const std::string ext = v.encoding.codec == "png" ? ".png" : ".jpg";
  for (double t : timestamps) {
    if (v.frame_time > t + tolerance) v.Open();  // asked for an earlier time
    while (v.frame_time < t - tolerance) {
      if (!v.Advance()) {
        Fail("{}: no frame at t = {:.4f} s: the video ends at {:.4f} s (shorter than the episode)", v.path.string(), t,
             std::max(v.frame_time, 0.0));
      }
    }
    if (std::abs(v.frame_time - t) > tolerance) {
      Fail("{}: no frame within {:.4f} s of t = {:.4f} s (nearest at {:.4f} s)", v.path.string(), tolerance, t,
           v.frame_time);
    }
    if (v.frame.rows != height || v.frame.cols != width || v.frame.channels() != 3) {
      Fail("{}: frame at t = {:.4f} s is {}x{}x{}, info.json says {}x{}x3", v.path.string(), t, v.frame.rows,
           v.frame.cols, v.frame.channels(), height, width);
    }
    std::vector<uchar> buf;
    if (!cv::imencode(ext, v.frame, buf, params)) {
      Fail("{}: cannot encode the frame at t = {:.4f} s as {}", v.path.string(), t, v.encoding.codec);
    }
    out.emplace_back(buf.begin(), buf.end());
  }
  return out;
}

}  // namespace vlaf::ingest
