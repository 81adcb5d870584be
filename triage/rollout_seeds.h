// Triage seeded by closed-loop rollouts instead of flagged demonstrations: a rollout store that
// `vlaf eval --record` wrote (sim/rollout_recorder.h) with the triaged policy on the triaged
// store, and a selection of its rollouts (by outcome, violation kind or id). The selected
// rollouts are the seed set; every recorded rollout, with the return its outcome gives it, feeds
// the performance influence (triage/influence_scores.h's PerformanceInfluence).
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "sim/rollout_recorder.h"
#include "store/store.h"
#include "triage/rollout_selection.h"

namespace vlaf::triage {

struct RolloutSeeds {
  std::unique_ptr<store::Store> store;         // the rollout store
  std::vector<sim::RecordedRollout> rollouts;  // every rollout, by episode id
  std::vector<uint64_t> selected;              // the seeds, ascending
  // Per rollout: -1 for a selected one, +1 for one that succeeded without a violation, 0
  // otherwise; empty when some rollout has no outcome labels.
  std::vector<double> returns;
};

// Opens the rollout store `dir` and selects its seeds. Throws Error, naming the store and the
// rollout, when it is not a rollout store, when a rollout was recorded by another policy than
// `policy_hash` (policy::ModelHash) or on another store than `store` (its content hash), when an
// outcome or violation selection meets a rollout without outcome labels, when an id is not a
// rollout, or when fewer than two rollouts match.
RolloutSeeds LoadRolloutSeeds(const std::filesystem::path& dir, const RolloutSelection& selection,
                              const std::string& policy_hash, const store::Store& store);

}  // namespace vlaf::triage
