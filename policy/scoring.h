// Batched scoring of a policy on store frames (torch-side; shared by training's validation, `vlaf
// eval`, triage and the unlearning audit).
#pragma once

#include <functional>
#include <vector>

#include <nlohmann/json.hpp>

#include "policy/checkpoint.h"
#include "policy/eval_report.h"
#include "policy/frame_batches.h"
#include "policy/policy.h"
#include "sim/evaluate.h"
#include "sim/pusht_eval.h"
#include "splits/splits.h"
#include "store/store.h"

namespace vlaf::policy {

struct TokenScores {
  double ce = 0;           // mean cross-entropy per action token (nats)
  double token_acc = 0;    // share of action tokens whose argmax (over action ids) is right
  double exact_match = 0;  // share of frames whose every action token is right
  // token_acc per position of a frame's action tokens (action_dim of them: each step of the
  // chunk, in the tokenizer's dimension order): which dimensions carry the accuracy.
  std::vector<double> token_acc_per_dim;
  size_t frames = 0;
};

// The encoders for `store` of a checkpoint: its camera by name, its datasets' action
// tokenizers (and state normalizers) by the store's dataset indices. Throws Error when the store lacks the camera.
Encoders EncodersFor(const Checkpoint& checkpoint, const store::Store& store);

// The store datasets `checkpoint` has action statistics for.
std::set<uint32_t> DatasetsOf(const Checkpoint& checkpoint, const store::Store& store);

// Teacher-forced scores over `examples` in batches (no gradients). Empty examples give zeros.
TokenScores ScoreFrames(VlaModel& model, const store::Store& store, const std::vector<FrameExample>& examples,
                        const Encoders& encoders, int batch_size);

// EvaluatePolicy on a checkpoint in memory (ignores options.model, .splits, .store and .threads):
// the unlearning audit scores models it never writes, such as quantized copies.
EvalReport EvaluateCheckpoint(Checkpoint& checkpoint, const splits::SplitsDir& splits, const store::Store& store,
                              const EvalOptions& options);

// The closed-loop episodes among `ids` (in order): those of `datasets` whose metadata records a
// tabletop scene; `dataset` receives their dataset's name. Throws Error naming the episode when
// its metadata is malformed.
std::vector<sim::EvalEpisode> TabletopEpisodes(const store::Store& store, const std::vector<uint64_t>& ids,
                                               const std::set<uint32_t>& datasets, std::string* dataset);

// The clean episodes of `episodes` (no planted slice, no blue target), in order: the ones
// whose success is TSR, as training's epoch selection and unlearning's behavioural check use.
std::vector<sim::EvalEpisode> CleanEpisodes(std::vector<sim::EvalEpisode> episodes);

// `n` evenly spaced episodes of `episodes` (all of them when n <= 0 or there are no more), so a
// subset of a list ordered role by role still covers every role.
std::vector<sim::EvalEpisode> EvenlySpaced(std::vector<sim::EvalEpisode> episodes, int n);

// The test split's tabletop episodes to run in closed loop (none: the store has none), by
// opt.max_episodes and opt.forget_episodes, forget episodes first; `dataset` receives their
// dataset's name. Throws Error on a bad forget_episodes.
std::vector<sim::EvalEpisode> ClosedLoopTestEpisodes(const splits::SplitsDir& splits, const store::Store& store,
                                                     const std::set<uint32_t>& datasets, const EvalOptions& opt,
                                                     std::string* dataset);

// PushT's closed-loop starts for the test split, when it has no tabletop episodes: the recorded
// first states of its episodes of `datasets` (grouped by role; opt.max_episodes of them, evenly
// spaced) then opt.pusht_resets seeded resets. `instruction` and `dataset` receive the
// episodes' (PushT's one injected instruction). Throws Error naming the splits when there are
// no PushT episodes either.
std::vector<sim::PushTStart> PushTTestStarts(const splits::SplitsDir& splits, const store::Store& store,
                                             const std::set<uint32_t>& datasets, const EvalOptions& opt,
                                             std::string* instruction, std::string* dataset);

// The contact rule of the splits' request (SplitsDir::contact_rule) as a check on PushT
// rollouts of `dataset`, whose state row is the simulator's (agent x, y, block x, y, angle);
// empty when the request has none. Throws Error naming the dataset when the rule names a state
// it lacks or one outside the simulator's five.
std::function<bool(const std::vector<std::array<double, 5>>&)> PushTBehaviourCheck(const splits::SplitsDir& splits,
                                                                                   const store::Store& store,
                                                                                   const std::string& dataset);

// `vlaf eval`, whichever the policy. Offline: each of opt.offline_splits' roles (their frames
// of `datasets`) scored by `offline`. Closed loop: the test split's tabletop episodes
// (ClosedLoopTestEpisodes) through `tabletop` with opt's probes, traces and recording, or, where
// the split has none, `pusht`'s metrics (a runner of PushTTestStarts). Throws Error on a split
// name that is not train, val or test.
using OfflineScorer = std::function<OfflineScores(const std::vector<FrameExample>& frames)>;
using TabletopLoop = std::function<sim::Metrics(const std::vector<sim::EvalEpisode>& episodes,
                                                const std::string& dataset, const sim::EvalOptions& options)>;
EvalReport EvaluateWith(const splits::SplitsDir& splits, const store::Store& store, const std::set<uint32_t>& datasets,
                        const EvalOptions& opt, const OfflineScorer& offline, const TabletopLoop& tabletop,
                        const std::function<sim::PushTMetrics()>& pusht);

// Runs the checkpoint's greedy policy on `episodes` (and options.probes probes) for its horizon,
// de-tokenising with `dataset`'s statistics. The model is put in eval mode and restored after.
sim::Metrics RunClosedLoop(Checkpoint& checkpoint, const std::vector<sim::EvalEpisode>& episodes,
                           const std::string& dataset, sim::EvalOptions options);

// The batch as tensors that borrow `batch`'s buffers (keep it alive while they are used).
struct BatchTensors {
  torch::Tensor images, instruction, actions;
  torch::Tensor state;    // undefined when the batch has no states
  torch::Tensor targets;  // [n, 2] grasp targets (NaN: none); undefined when the batch has none
};
BatchTensors AsTensors(Batch& batch, const Encoders& encoders, int action_dim);

}  // namespace vlaf::policy
