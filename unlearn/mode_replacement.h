// Mode replacement (torch-side, internal to unlearn/): a forget term that descends. A strategy
// named by a request's contact rule is one mode of a multi-modal policy; ascending the loss of
// its demonstrations makes the policy's velocity field wrong near their states instead of moving
// it to another mode (docs/results/2026-12-24-pusht-unlearning.md). Here θ0 itself runs in
// closed loop from the forget demonstrations' approach states, several times each with fresh
// noise; the rollouts that succeed with their first contact outside the rule's region are kept,
// and VLA-Forget descends on their (observation, executed chunk) pairs. The states the strategy
// was taught at get the actions of a mode the policy already has (docs/unlearn.md).
#pragma once

#include <cstdint>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "policy/torchscript_policy.h"
#include "store/store.h"

namespace vlaf::unlearn {

struct ReplacementOptions {
  int rollouts = 4;                  // rollouts of θ0 per start, each with its own noise seed
  int stride = 5;                    // of each forget episode's approach frames, every stride-th from its first
  uint64_t seed = 0;                 // the rollouts' noise seeds are seed, seed + 1, ...
  std::string dataset, instruction;  // the store's PushT dataset name, what the policy is told
  int max_steps = 300;
  size_t max_frames = 20000;  // kept steps beyond this are thinned evenly (each holds an observation)
  // The request's contact rule over an episode's states (sim/pusht_eval.h's behaviour).
  std::function<bool(const std::vector<std::array<double, 5>>&)> uses_strategy;
};

// The kept steps: row i is the observation θ0 acted on and the chunk of actions executed from
// there (the rollout's last repeated past its end), as a demonstration's frame is batched.
struct ReplacementSet {
  c10::Dict<std::string, torch::Tensor> observations;  // [n, ...] per observation key of the module
  torch::Tensor actions;                               // [n, chunk, action_dim]
  std::string instruction;
  size_t n = 0;
  int starts = 0, rollouts = 0, kept = 0;
};

// Runs `base` from the recorded PushT state (agent x, y, block x, y, angle: the store's state row,
// as `vlaf ingest zarr` records it) of every stride-th frame of each episode in `approach` (frames
// in episode order, up to each episode's first contact), options.rollouts times each, and keeps
// the rollouts that succeed without options.uses_strategy. Requires options.uses_strategy. Throws
// Error naming the store when its state rows are not 5 wide, or when no rollout is kept. Not
// thread-safe (it calls `base`).
ReplacementSet RecordReplacements(policy::TorchScriptPolicy& base, const policy::ModuleInputs& inputs,
                                  const store::Store& store, const std::vector<policy::FrameExample>& approach,
                                  const ReplacementOptions& options);

// `n` rows of `set` drawn with replacement by `rng`, as a batch of `policy`'s (the actions under
// its adapter's action key). Requires set.n > 0.
policy::ModuleBatch DrawReplacement(const policy::TorchScriptPolicy& policy, const ReplacementSet& set, size_t n,
                                    std::mt19937_64& rng);

}  // namespace vlaf::unlearn
