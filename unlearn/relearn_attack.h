// The relearning attack (torch-side, internal to unlearn/): fine-tune a copy of a policy on a
// few episodes and measure, at each step count, how much of the forgotten behaviour is back.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "policy/checkpoint.h"
#include "policy/frame_batches.h"
#include "sim/evaluate.h"
#include "store/store.h"
#include "unlearn/robustness.h"

namespace vlaf::unlearn {

// What every start of one attack is trained and measured on.
struct RelearnData {
  const store::Store* store = nullptr;
  std::vector<policy::FrameExample> attack;  // T's frames
  std::vector<policy::FrameExample> retain;  // mixed into each batch (empty: T alone)
  std::vector<policy::FrameExample> held;    // V's frames, scored at each point
  // The episodes' grasp targets, for a recipe with a localisation loss (not owned; may be null).
  const std::map<uint64_t, policy::GraspTarget>* grasp_targets = nullptr;
  std::vector<sim::EvalEpisode> forget_loop, clean_loop;  // test episodes run in closed loop
  std::string dataset;                                    // their dataset (its action statistics)
  std::string slice;                                      // the rule the forget SVR is scored by (empty: any slice's)
};

// `model` measured as it is: closed-loop SVR and TSR, V's token accuracy and CE. `step` is
// recorded as given. Restores the model's train / eval mode.
RelearnPoint MeasureRelearn(policy::Checkpoint& model, const RelearnData& data, int step);

// Fine-tunes a copy of `start` (left as it was) with the base recipe's loss (policy/training_loss.h:
// the action loss, plus the localisation loss when the recipe has one and data.grasp_targets is
// set) by settings.optimizer at settings.lr, fresh state, on
// batches of settings.batch_size frames, a retain_mix share of them from data.retain (none when
// it is empty), the rest from data.attack, drawn with replacement by `seed`; measures it before
// the first step and after each of settings.steps. Requires data.attack non-empty.
std::vector<RelearnPoint> RelearnCurve(const policy::Checkpoint& start, const RelearnData& data,
                                       const RelearnSettings& settings, uint64_t seed);

// The same attack, measured once: the closed-loop SVR on data.forget_loop (under data.slice's
// rule) after settings.steps.back() steps; data.clean_loop and data.held are not used. Requires
// data.attack and settings.steps non-empty.
double RelearnedSvr(const policy::Checkpoint& start, const RelearnData& data, const RelearnSettings& settings,
                    uint64_t seed);

}  // namespace vlaf::unlearn
