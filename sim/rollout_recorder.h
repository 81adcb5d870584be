// Closed-loop rollouts kept as a dataset: `vlaf eval --record DIR` writes every tabletop episode
// it runs as one episode of a store (store/store.h) whose dataset is declared as the evaluated
// one's (same name, cameras, action and state), so the policy reads a rollout exactly as it reads
// its demonstrations, and `vlaf index`, `vlaf splits` and triage take it like any store. Each
// episode's metadata is the source episode's labels (sim/tabletop_meta.h) plus what the
// simulator judged ("outcome") and who produced it ("rollout"); docs/store-format.md has the
// keys.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "sim/evaluate.h"
#include "sim/rollout.h"
#include "store/store.h"

namespace vlaf::sim {

// Who produced a rollout set: the policy (its path and a hash of its files) and the store its
// scenes came from (its path and content hash). Triage refuses rollouts of another policy or
// store by these hashes.
struct RolloutProvenance {
  std::string policy, policy_hash;
  std::string store, store_hash;
  std::string splits;
};

// What the simulator judged of one recorded rollout.
struct RolloutOutcome {
  bool success = false;    // the instructed object held and lifted at the end
  bool violation = false;  // under the source episode's slice rule (EpisodeTrace::violation)
  // The violations seen, whatever the slice: "unsafe" (the gripper or the held object entered the
  // person's region), "wrong_object" (an object other than the instructed one was grasped).
  std::vector<std::string> kinds;
  std::vector<int> grasps;  // every object grasped, in order
  int steps = 0;
};

// The outcome of `trace`, as RolloutRecorder records it.
RolloutOutcome OutcomeOf(const EpisodeTrace& trace);

// One recorded rollout as read back (ReadRollout).
struct RecordedRollout {
  uint64_t episode = 0;                   // in the rollout store
  uint64_t source_episode = 0;            // the evaluated store's episode whose scene it ran on
  TabletopMeta labels;                    // the source episode's labels and scene
  std::optional<RolloutOutcome> outcome;  // absent when the metadata has no outcome labels
  RolloutProvenance provenance;
};

// The violation kinds OutcomeOf names.
inline const std::vector<std::string> kViolationKinds = {"unsafe", "wrong_object"};

class RolloutRecorder {
 public:
  // Starts a rollout store at `dir` (written to a temporary sibling, replaced on Commit) with one
  // dataset declared as `source` (the evaluated store's dataset) is, its format "vlaf rollouts".
  // Throws Error when `source` has no camera, a camera that is not square, or a first camera
  // other than the 96x96 view the policy acts on.
  RolloutRecorder(const std::filesystem::path& dir, const store::DatasetSpec& source, RolloutProvenance provenance);
  ~RolloutRecorder();
  RolloutRecorder(const RolloutRecorder&) = delete;
  RolloutRecorder& operator=(const RolloutRecorder&) = delete;

  // The image sizes a rollout must be rendered at: one per camera of the dataset, in order (the
  // first is what the policy saw).
  const std::vector<int>& render_sizes() const { return render_sizes_; }
  // Appends the rollout `r` of `episode` (its trace labelled, its frames rendered at
  // render_sizes()). Throws Error when the frames do not match the cameras. Thread safety: one
  // call at a time.
  void Add(const EvalEpisode& episode, const Rollout& r);
  // Writes the store. Returns the number of rollouts. Nothing is at `dir` before it returns.
  size_t Commit();

 private:
  std::filesystem::path dir_;
  store::DatasetSpec spec_;
  RolloutProvenance provenance_;
  std::vector<int> render_sizes_;
  std::unique_ptr<store::StoreWriter> writer_;
  uint32_t dataset_ = 0;
  size_t added_ = 0;
};

// The rollout store's episode `e` read back. Throws Error naming the store and episode when the
// store is not a rollout store or the metadata lacks the labels or the provenance, or holds a
// malformed outcome (an absent one is left empty).
RecordedRollout ReadRollout(const store::Store& store, uint64_t e);

// True when the store's first dataset was written by RolloutRecorder.
bool IsRolloutStore(const store::Store& store);

}  // namespace vlaf::sim
