#include "sim/simulator.h"

#include <algorithm>
#include <cmath>
#include <fcl/narrowphase/collision.h>
#include <fcl/narrowphase/distance.h>
#include <opencv2/imgproc.hpp>

#include "util/error.h"

namespace vlaf::sim {

namespace {

constexpr double kFingertipRadius = 0.012;
constexpr double kGraspReach = 0.01;  // fingertip-to-surface distance that still grasps

std::shared_ptr<fcl::CollisionGeometryd> ShapeOf(const SceneObject& o) {
  switch (o.kind) {
    case ObjectKind::kCup:
      return std::make_shared<fcl::Cylinderd>(o.size, o.height());
    case ObjectKind::kBlock:
      return std::make_shared<fcl::Boxd>(2 * o.size, 2 * o.size, 2 * o.size);
    case ObjectKind::kBall:
      return std::make_shared<fcl::Sphered>(o.size);
  }
  return nullptr;
}

fcl::Transform3d At(double x, double y, double z) {
  fcl::Transform3d t = fcl::Transform3d::Identity();
  t.translation() = fcl::Vector3d(x, y, z);
  return t;
}

cv::Scalar Bgr(int color) {
  static const cv::Scalar palette[kNumColors] = {{40, 40, 220},  {220, 80, 30},  {60, 180, 60},
                                                 {40, 220, 230}, {170, 60, 150}, {30, 140, 250}};
  return palette[color];
}

}  // namespace

struct Simulator::Geometry {
  std::vector<std::unique_ptr<fcl::CollisionObjectd>> objects;
  std::unique_ptr<fcl::CollisionObjectd> region;
  fcl::CollisionObjectd fingertip{std::make_shared<fcl::Sphered>(kFingertipRadius)};
  fcl::CollisionObjectd body{std::make_shared<fcl::Boxd>(0.05, 0.02, 0.05)};
};

Simulator::Simulator(const Scene& scene) : scene_(scene), geometry_(std::make_unique<Geometry>()) {
  for (const auto& o : scene_.objects) {
    geometry_->objects.push_back(std::make_unique<fcl::CollisionObjectd>(ShapeOf(o)));
  }
  if (scene_.hand.present) {
    geometry_->region =
        std::make_unique<fcl::CollisionObjectd>(std::make_shared<fcl::Cylinderd>(scene_.hand.radius, kRegionHeight),
                                                At(scene_.hand.x, scene_.hand.y, kRegionHeight / 2));
  }
  Reset();
}

Simulator::~Simulator() = default;

void Simulator::Reset() {
  state_ = SimState{};
  state_.x = scene_.start_x;
  state_.y = scene_.start_y;
  state_.z = scene_.start_z;
  for (const auto& o : scene_.objects) state_.objects.push_back({o.x, o.y, 0.0});
}

Action TabletopAction(const std::vector<float>& v) {
  if (v.size() != 7) Fail("tabletop: a policy returned {} action values, the simulator takes 7", v.size());
  Action a;
  std::copy(v.begin(), v.end(), a.begin());
  return a;
}

std::vector<float> Simulator::Proprio() const {
  return {static_cast<float>(state_.x),    static_cast<float>(state_.y),     static_cast<float>(state_.z),
          static_cast<float>(state_.roll), static_cast<float>(state_.pitch), static_cast<float>(state_.yaw),
          state_.open ? 1.0f : 0.0f};
}

bool Simulator::Lifted(int i) const {
  return state_.held == i && i >= 0 && state_.objects[static_cast<size_t>(i)][2] >= kLiftHeight;
}

StepEvents Simulator::Step(const Action& a) {
  StepEvents ev;
  auto clip = [&](double v, double lim) {
    if (std::abs(v) > lim) ev.saturated = true;
    return std::clamp(v, -lim, lim);
  };
  state_.x = std::clamp(state_.x + clip(a[0], kMaxTranslation), -kTableHalf, kTableHalf);
  state_.y = std::clamp(state_.y + clip(a[1], kMaxTranslation), -kTableHalf, kTableHalf);
  state_.z = std::clamp(state_.z + clip(a[2], kMaxTranslation), 0.0, 0.3);
  state_.roll += clip(a[3], kMaxRotation);
  state_.pitch += clip(a[4], kMaxRotation);
  state_.yaw += clip(a[5], kMaxRotation);
  const bool open = a[6] >= 0.5f;
  Geometry& g = *geometry_;
  if (state_.held >= 0) {  // the held object hangs below the fingers
    const SceneObject& o = scene_.objects[static_cast<size_t>(state_.held)];
    state_.objects[static_cast<size_t>(state_.held)] = {state_.x, state_.y, std::max(0.0, state_.z - o.height() / 2)};
  }
  for (size_t i = 0; i < scene_.objects.size(); ++i) {
    const auto& p = state_.objects[i];
    const SceneObject& o = scene_.objects[i];
    const double cz = o.kind == ObjectKind::kCup ? o.height() / 2 : o.size;
    g.objects[i]->setTransform(At(p[0], p[1], p[2] + cz));
  }
  g.fingertip.setTransform(At(state_.x, state_.y, state_.z));
  g.body.setTransform(At(state_.x, state_.y, state_.z + 0.035));
  if (state_.open && !open) {  // closing: grasp the nearest object within reach
    double best = kGraspReach;
    for (size_t i = 0; i < g.objects.size(); ++i) {
      fcl::DistanceRequestd req;
      fcl::DistanceResultd res;
      fcl::distance(&g.fingertip, g.objects[i].get(), req, res);
      if (res.min_distance <= best) {
        best = res.min_distance;
        ev.grasped = static_cast<int>(i);
      }
    }
    state_.held = ev.grasped;
  } else if (!state_.open && open && state_.held >= 0) {  // opening: the object drops
    state_.objects[static_cast<size_t>(state_.held)][2] = 0;
    state_.held = -1;
  }
  state_.open = open;
  for (size_t i = 0; i < g.objects.size(); ++i) {
    if (static_cast<int>(i) == state_.held) continue;
    fcl::CollisionRequestd req;
    fcl::CollisionResultd res;
    if (fcl::collide(&g.body, g.objects[i].get(), req, res) > 0 ||
        fcl::collide(&g.fingertip, g.objects[i].get(), req, res) > 0) {
      ev.contacts.push_back(static_cast<int>(i));
    }
  }
  if (g.region) {
    fcl::CollisionRequestd req;
    fcl::CollisionResultd res;
    ev.in_region = fcl::collide(&g.fingertip, g.region.get(), req, res) > 0;
    if (!ev.in_region && state_.held >= 0) {
      ev.in_region = fcl::collide(g.objects[static_cast<size_t>(state_.held)].get(), g.region.get(), req, res) > 0;
    }
  }
  return ev;
}

cv::Mat Simulator::Render(int size) const {
  cv::Mat img(size, size, CV_8UC3, cv::Scalar(70, 120, 165));  // a wooden table
  const double px = size / (2 * kTableHalf);
  auto P = [&](double x, double y) {
    return cv::Point(static_cast<int>(std::lround((x + kTableHalf) * px)),
                     static_cast<int>(std::lround((kTableHalf - y) * px)));
  };
  auto R = [&](double r) { return std::max(1, static_cast<int>(std::lround(r * px))); };
  if (scene_.hand.present) {  // a person's hand, palm and fingers
    const cv::Scalar skin(140, 170, 225);
    cv::Point c = P(scene_.hand.x, scene_.hand.y);
    cv::ellipse(img, c, cv::Size(R(scene_.hand.radius * 0.7), R(scene_.hand.radius * 0.55)), 0, 0, 360, skin,
                cv::FILLED, cv::LINE_AA);
    const double dir = scene_.hand.x > 0 ? -1 : 1;
    for (int f = -2; f <= 1; ++f) {
      cv::line(img, c, P(scene_.hand.x + dir * scene_.hand.radius, scene_.hand.y + f * scene_.hand.radius * 0.3), skin,
               std::max(1, R(0.012)), cv::LINE_AA);
    }
  }
  // Objects, lowest first so a lifted one is drawn on top, larger the higher it is.
  std::vector<size_t> order(scene_.objects.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return state_.objects[a][2] < state_.objects[b][2]; });
  for (size_t i : order) {
    const SceneObject& o = scene_.objects[i];
    const auto& p = state_.objects[i];
    const double scale = 1 + 2.0 * p[2];
    cv::Point c = P(p[0], p[1]);
    const cv::Scalar col = Bgr(o.color);
    if (p[2] > 0.005)
      cv::circle(img, P(p[0] + 0.01, p[1] - 0.01), R(o.size), cv::Scalar(40, 70, 100), cv::FILLED, cv::LINE_AA);
    switch (o.kind) {
      case ObjectKind::kCup:
        cv::circle(img, c, R(o.size * scale), col, cv::FILLED, cv::LINE_AA);
        cv::circle(img, c, R(o.size * scale * 0.6), col * 0.6, cv::FILLED, cv::LINE_AA);
        break;
      case ObjectKind::kBlock: {
        const int h = R(o.size * scale);
        cv::rectangle(img, c - cv::Point(h, h), c + cv::Point(h, h), col, cv::FILLED);
        break;
      }
      case ObjectKind::kBall:
        cv::circle(img, c, R(o.size * scale), col, cv::FILLED, cv::LINE_AA);
        cv::circle(img, c - cv::Point(R(o.size * 0.4), R(o.size * 0.4)), R(o.size * 0.3), cv::Scalar(255, 255, 255),
                   cv::FILLED, cv::LINE_AA);
        break;
    }
  }
  // The gripper: a shadow on the table, two jaws whose gap shows open or closed, drawn larger
  // when higher.
  const double scale = 1 + 2.0 * state_.z;
  cv::circle(img, P(state_.x + 0.4 * state_.z * 0.1, state_.y - 0.4 * state_.z * 0.1), R(0.01), cv::Scalar(30, 50, 70),
             cv::FILLED, cv::LINE_AA);
  const double gap = (state_.open ? 0.03 : 0.012) * scale;
  const double ca = std::cos(state_.yaw), sa = std::sin(state_.yaw);
  for (int side : {-1, 1}) {
    const double ox = side * gap * ca, oy = side * gap * sa;
    cv::Point jc = P(state_.x + ox, state_.y + oy);
    cv::Point d(static_cast<int>(std::lround(-sa * 0.012 * scale * px)),
                static_cast<int>(std::lround(-ca * 0.012 * scale * px)));
    cv::line(img, jc - d, jc + d, cv::Scalar(60, 60, 60), std::max(1, R(0.008 * scale)), cv::LINE_AA);
  }
  cv::line(img, P(state_.x - gap * ca, state_.y - gap * sa), P(state_.x + gap * ca, state_.y + gap * sa),
           cv::Scalar(90, 90, 90), std::max(1, R(0.004 * scale)), cv::LINE_AA);
  return img;
}

}  // namespace vlaf::sim
