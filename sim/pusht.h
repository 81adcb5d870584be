// PushT: gym-pusht's environment (Diffusion Policy's PushT) on Chipmunk2D, the engine pymunk
// wraps, with the same world, the same quirks and the same seeded reset draws. A 512 x 512
// top-down table (y down in images, as pygame draws it without a flip), four wall segments, a
// kinematic disc agent driven towards the action by a PD law over 10 substeps of 0.01 s, and a
// T block (mass 1) that moves only while pushed (space damping 0). docs/pusht.md lists every
// constant, the quirks kept (the T's centre of gravity and moment) and the checks against the
// recorded demonstrations.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "sim/policy.h"

namespace vlaf::sim {

// gym-pusht's state: agent x, y, block x, y (the T's local origin, the bottom centre of its
// bar) and block angle (radians), world units. The layout of the dataset's data/state rows.
struct PushTState {
  double agent_x = 256, agent_y = 400, block_x = 256, block_y = 300, block_angle = 0;
  std::array<double, 5> AsArray() const { return {agent_x, agent_y, block_x, block_y, block_angle}; }
  static PushTState FromArray(const double* s) { return {s[0], s[1], s[2], s[3], s[4]}; }
};

struct PushTConstants {
  static constexpr double kWorld = 512;
  static constexpr double kDt = 0.01;           // physics step
  static constexpr int kSubsteps = 10;          // per env step: control at 10 Hz
  static constexpr double kKp = 100, kKv = 20;  // the agent's PD law
  static constexpr double kAgentRadius = 15;
  static constexpr double kWallRadius = 2;
  static constexpr double kScale = 30;  // the T: bar 120 x 30, stem 30 x 90
  static constexpr double kGoalX = 256, kGoalY = 256, kGoalAngle = 0.78539816339744830962;
  static constexpr double kSuccessCoverage = 0.95;
  static constexpr int kMaxSteps = 300;
};

// The share of the goal T's area that the block covers at pose (x, y, angle): the two shapes of
// each T intersected pairwise (Boost.Geometry) over the goal's area, 6300. In [0, 1].
double PushTCoverage(double block_x, double block_y, double block_angle);

// gym-pusht's reward for a coverage: clip(coverage / 0.95, 0, 1).
double PushTReward(double coverage);

// The four corners of each of the T's two polygons at a pose, world units: bar then stem.
std::array<std::array<cv::Point2d, 4>, 2> PushTPolygons(double x, double y, double angle);

class PushTEnv : public Environment {
 public:
  PushTEnv();
  ~PushTEnv() override;
  PushTEnv(const PushTEnv&) = delete;
  PushTEnv& operator=(const PushTEnv&) = delete;

  // gym-pusht's reset(seed): numpy RandomState(seed) draws agent x, y in randint(50, 450),
  // block x, y in randint(100, 400), angle randn() * 2pi - pi, then sets them as gym-pusht's
  // _set_state does (block position first, angle second: the angle turns the T about its
  // centre of gravity, so the origin moves) and runs one physics step. Velocities are 0.
  void Reset(uint32_t seed);

  // Puts the world exactly in `s` (block angle first, then position, so the block's origin is
  // (block_x, block_y): how a recorded state is restored), with the agent moving at
  // (agent_vx, agent_vy) and the block at rest. No physics step is run. Throws Error on a
  // non-finite value.
  void SetState(const PushTState& s, double agent_vx = 0, double agent_vy = 0);

  // One env step towards the absolute target (ax, ay): 10 substeps of the PD law. Returns the
  // coverage after it. Throws Error on a non-finite action (gym-pusht clips nothing either).
  double Step(double ax, double ay);

  PushTState state() const;  // block_angle as Chipmunk holds it (not wrapped to [0, 2pi))
  std::array<double, 2> agent_velocity() const;
  double coverage() const;
  int steps() const { return steps_; }  // Step calls since the last Reset / SetState

  // Environment: the replay buffer's state layout (agent x, y, block x, y, angle in [0, 2pi)),
  // whose first two values are lerobot/pusht's observation.state, and a 2-D target. A policy
  // reads the prefix its dataset records.
  std::vector<float> Proprio() const override;
  int action_dim() const override { return 2; }

 private:
  struct World;
  std::unique_ptr<World> world_;
  int steps_ = 0;
};

// The 96 x 96 (or `size`) observation gym-pusht renders for state `s`, 8-bit BGR: a 512 x 512
// canvas (white; goal T LightGreen; walls LightGray; T LightSlateGray with a 1.2x lighter fill;
// agent RoyalBlue with a lighter inner disc of radius 11) resized with bilinear interpolation,
// as Diffusion Policy's renderer and cv2.resize do.
cv::Mat RenderPushT(const PushTState& s, int size = 96);

}  // namespace vlaf::sim
