// The PNG strip a closed-loop trace shows: a few evenly spaced frames of an episode side by side.
#pragma once

#include <filesystem>
#include <opencv2/core.hpp>
#include <vector>

namespace vlaf::sim {

// Writes about `count` evenly spaced frames of `frames` (BGR, one size), left to right, as the
// PNG `file` (atomically). Nothing is written when there are no frames.
void WriteImageStrip(const std::filesystem::path& file, const std::vector<cv::Mat>& frames, size_t count = 8);

}  // namespace vlaf::sim
