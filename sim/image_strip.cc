#include "sim/image_strip.h"

#include <algorithm>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "util/file_writer.h"

namespace vlaf::sim {

void WriteImageStrip(const std::filesystem::path& file, const std::vector<cv::Mat>& frames, size_t count) {
  std::vector<cv::Mat> strip;
  for (size_t i = 0; i < frames.size(); i += std::max<size_t>(1, frames.size() / count)) strip.push_back(frames[i]);
  if (strip.empty()) return;
  cv::Mat row;
  cv::hconcat(strip, row);
  std::vector<uchar> png;
  cv::imencode(".png", row, png);
  WriteFileAtomic(file, std::string(png.begin(), png.end()));
}

}  // namespace vlaf::sim
