// The PushT observation as Diffusion Policy's renderer draws it (pygame through its pymunk
// DrawOptions override, then cv2.resize), redrawn with OpenCV.
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <vector>

#include "sim/pusht.h"

namespace vlaf::sim {

namespace {

using C = PushTConstants;
constexpr int kCanvas = 512;

// Colours in RGB (pygame's named colours); the canvas is drawn in RGB and turned into BGR at the end.
const cv::Scalar kWhite(255, 255, 255), kLightGreen(144, 238, 144), kLightGray(211, 211, 211),
    kSlateGray(119, 136, 153), kRoyalBlue(65, 105, 225);

// Diffusion Policy's light_color: 1.2x, clipped to 255, rounded as pygame.Color takes it.
cv::Scalar Light(const cv::Scalar& c) {
  cv::Scalar out;
  for (int i = 0; i < 3; ++i) out[i] = std::min(255.0, std::round(1.2 * c[i]));
  return out;
}

cv::Point ToPixel(const cv::Point2d& p) {
  return {static_cast<int>(std::lround(p.x)), static_cast<int>(std::lround(p.y))};
}

// draw_fat_segment: a line 2r wide with round ends.
void FatSegment(cv::Mat* img, cv::Point2d a, cv::Point2d b, double radius, const cv::Scalar& color) {
  const cv::Point p = ToPixel(a), q = ToPixel(b);
  cv::line(*img, p, q, color, static_cast<int>(std::lround(2 * radius)), cv::LINE_8);
  cv::circle(*img, p, static_cast<int>(std::lround(radius)), color, cv::FILLED);
  cv::circle(*img, q, static_cast<int>(std::lround(radius)), color, cv::FILLED);
}

void FillPolygon(cv::Mat* img, const std::array<cv::Point2d, 4>& q, const cv::Scalar& color) {
  std::vector<cv::Point> pts;
  for (const auto& v : q) pts.push_back(ToPixel(v));
  cv::fillPoly(*img, std::vector<std::vector<cv::Point>>{pts}, color, cv::LINE_8);
}

}  // namespace

cv::Mat RenderPushT(const PushTState& s, int size) {
  cv::Mat canvas(kCanvas, kCanvas, CV_8UC3, kWhite);
  for (const auto& q : PushTPolygons(C::kGoalX, C::kGoalY, C::kGoalAngle)) FillPolygon(&canvas, q, kLightGreen);
  // The block: a lighter fill, then each edge as a fat segment of radius 2 in its colour.
  for (const auto& q : PushTPolygons(s.block_x, s.block_y, s.block_angle)) {
    FillPolygon(&canvas, q, Light(kSlateGray));
    for (int i = 0; i < 4; ++i) FatSegment(&canvas, q[i], q[(i + 1) % 4], 2, kSlateGray);
  }
  const cv::Point agent = ToPixel({s.agent_x, s.agent_y});
  cv::circle(canvas, agent, static_cast<int>(C::kAgentRadius), kRoyalBlue, cv::FILLED);
  cv::circle(canvas, agent, static_cast<int>(C::kAgentRadius - 4), Light(kRoyalBlue), cv::FILLED);
  const cv::Point2d walls[4][2] = {
      {{5, 506}, {5, 5}}, {{5, 5}, {506, 5}}, {{506, 5}, {506, 506}}, {{5, 506}, {506, 506}}};
  for (const auto& w : walls) FatSegment(&canvas, w[0], w[1], C::kWallRadius, kLightGray);
  cv::Mat out;
  cv::resize(canvas, out, cv::Size(size, size), 0, 0, cv::INTER_LINEAR);
  cv::cvtColor(out, out, cv::COLOR_RGB2BGR);
  return out;
}

}  // namespace vlaf::sim
