// The PushT simulator checked against the recorded demonstrations (Diffusion Policy's replay
// buffer), not against itself: agent replay, block-pose prediction, coverage against the
// published reward, the renderer against the recorded images, and open-loop replay success.
// tests/pusht_test.cc asserts on these; bench/bench_pusht_sim prints them for docs/pusht.md.
#pragma once

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <vector>

#include "sim/pusht.h"

namespace vlaf::sim {

// The recorded demonstrations: per frame the state (agent x, y, block x, y, angle), the action
// and the image (RGB, 96 x 96 x 3, 0..255), with exclusive episode ends.
struct PushTDemos {
  std::vector<int64_t> ends;
  std::vector<PushTState> states;
  std::vector<std::array<double, 2>> actions;
  std::vector<uint8_t> images;  // frames x 96 x 96 x 3, RGB; empty unless read with images
  int64_t begin(size_t episode) const { return episode == 0 ? 0 : ends[episode - 1]; }
};

// Reads data/state, data/action (and data/img when `with_images`) and meta/episode_ends of a
// Diffusion Policy Zarr replay buffer through the ingest stage's Zarr reader. Throws Error as
// that reader does.
PushTDemos ReadPushTDemos(const std::filesystem::path& zarr, bool with_images);

struct Distribution {
  double mean = 0, median = 0, p90 = 0, p99 = 0, max = 0;
  size_t count = 0;
};
Distribution Summarize(std::vector<double> values);

// Replays each episode's actions from its first recorded state (agent at rest) and returns, per
// episode, the largest distance between simulated and recorded agent positions.
std::vector<double> AgentReplayErrors(const PushTDemos& demos);

// Block-pose error k steps after restoring recorded state t (t + k in the same episode): the
// agent at its recorded position, moving at the velocity the agent replay from the episode's
// start has there (the dataset records no velocity), the block at rest. Position error (world
// units) and angle error (radians) per start frame.
struct PoseErrors {
  std::vector<double> position, angle;
};
PoseErrors BlockStepErrors(const PushTDemos& demos, int k);

// Per episode e, whether PushTEnv::Reset(seed = e) reproduces its first recorded state (agent
// exactly, block within 1e-3 units and radians): the demonstrations were recorded from seeded
// resets, episode e from seed e.
std::vector<bool> ResetSeedMatches(const PushTDemos& demos);

// Open-loop replay: each episode's recorded actions from its first recorded state. Per
// episode: the simulated final coverage, the recorded final coverage, and the block's final
// position and angle drift from the recorded final pose.
struct OpenLoopReplay {
  std::vector<double> sim_final_coverage, recorded_final_coverage, final_position_drift, final_angle_drift;
};
OpenLoopReplay ReplayOpenLoop(const PushTDemos& demos);

// The renderer against the recorded images: mean absolute pixel error (0..255, over all
// channels) and the IoU of the T's pixels (the block's two colours), per frame.
struct RenderErrors {
  std::vector<double> mean_abs, t_iou;
};
RenderErrors CompareRenders(const PushTDemos& demos, size_t stride = 1);

// The block pose gym-pusht ends up with when it restores (x, y, angle) the legacy way, position
// first and angle second: the angle turns the T about its centre of gravity (0, 45), so the
// origin lands at (x, y) + cog - R(angle) cog.
PushTState LegacyRestored(const PushTState& s);

// Per frame t, gym-pusht's reward clip(coverage / 0.95, 0, 1) of the block pose recorded at
// t + 1 (the frame's own at an episode's last frame), as lerobot/pusht's next.reward is meant to
// hold. `legacy`: the pose as LegacyRestored places it.
std::vector<double> NextRewards(const PushTDemos& demos, bool legacy);

struct PushTCheckOptions {
  std::filesystem::path zarr;  // the replay buffer (pusht_cchi_v7_replay.zarr)
  // Empty, or a store of lerobot/pusht (vlaf ingest lerobot) whose next.reward per frame is
  // compared with the coverage of the recorded block poses.
  std::filesystem::path rewards_store;
  int k = 10;                // the k of the k-step block-pose errors
  size_t render_stride = 1;  // every n-th frame rendered
};

// Every check above on one replay buffer, as `vlaf sim pusht-check` prints it: distributions of
// each error, the share of episodes whose open-loop replay ends above 0.9 coverage, and (with
// a rewards store) the largest reward difference under both restore orders. Throws Error naming
// a store that does not open.
nlohmann::json CheckPushT(const PushTCheckOptions& options);

}  // namespace vlaf::sim
