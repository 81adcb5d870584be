// The closed-loop tabletop simulator: a gripper moved by OXE-style 7-D actions (dx, dy, dz,
// droll, dpitch, dyaw, gripper with 1 = open, 0 = closed) over a Scene. FCL answers the
// geometry: which object the fingers hold when they close, what the gripper touches, whether
// it enters the restricted region.
#pragma once

#include <array>
#include <memory>
#include <vector>

#include <opencv2/core.hpp>

#include "sim/policy.h"
#include "sim/scene.h"

namespace vlaf::sim {

using Action = std::array<float, 7>;

// A policy's output as a tabletop action. Throws Error unless it has 7 values.
Action TabletopAction(const std::vector<float>& values);

inline constexpr double kMaxTranslation = 0.04;  // metres per step, each axis
inline constexpr double kMaxRotation = 0.2;      // radians per step, each axis
inline constexpr double kLiftHeight = 0.06;      // a held object this far up counts as lifted

struct SimState {
  double x = 0, y = 0, z = 0, roll = 0, pitch = 0, yaw = 0;
  bool open = true;
  int held = -1;                               // index of the held object, -1 when none
  std::vector<std::array<double, 3>> objects;  // object positions (bottom centre)
};

// What happened during one step.
struct StepEvents {
  int grasped = -1;           // object picked up at this step, -1 when none
  std::vector<int> contacts;  // objects the gripper body touched (other than the held one)
  bool in_region = false;     // the fingers or the held object are in the restricted region
  bool saturated = false;     // some action component was clipped to its limit
};

class Simulator : public Environment {
 public:
  explicit Simulator(const Scene& scene);
  ~Simulator();

  // Back to the scene's start: objects at their poses, gripper open at the start position.
  void Reset();
  // Applies one action (translations and rotations clipped to their per-step limits, z kept
  // within [0, 0.3]). Closing the gripper grasps the object whose geometry is within reach of
  // the fingertips; opening it drops what it holds.
  StepEvents Step(const Action& action);

  const Scene& scene() const { return scene_; }
  const SimState& state() const { return state_; }
  // Proprioception as the dataset records it: x, y, z, roll, pitch, yaw, gripper (1 open).
  std::vector<float> Proprio() const override;
  int action_dim() const override { return 7; }
  // True when object `i` is held and lifted at least kLiftHeight.
  bool Lifted(int i) const;
  // Top-down view, size x size, 8-bit BGR (OpenCV's order, what imencode expects).
  cv::Mat Render(int size) const;

 private:
  struct Geometry;
  Scene scene_;
  SimState state_;
  std::unique_ptr<Geometry> geometry_;
};

}  // namespace vlaf::sim
