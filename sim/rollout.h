// Running one policy for one episode in the simulator, recording what a dataset or an audit
// needs.
#pragma once

#include <string>
#include <vector>

#include "sim/metrics.h"
#include "sim/policy.h"

namespace vlaf::sim {

struct Rollout {
  EpisodeTrace trace;                        // actions, grasps, success, violations
  std::vector<std::vector<float>> states;    // proprioception before each action
  std::vector<std::vector<cv::Mat>> frames;  // [step][render size] BGR images before each action
};

// Resets a simulator on `scene` and steps `policy` until it is done or `max_steps` have run.
// Renders each step at every size in `render_sizes` (none: no frames kept). `trace.target`,
// slice and labels are the caller's to fill; success is judged against `target`.
Rollout RunEpisode(const Scene& scene, Policy& policy, const std::string& instruction, const EpisodePlan* plan,
                   int target, int max_steps, const std::vector<int>& render_sizes);

}  // namespace vlaf::sim
