// How a later stage refined a request's forget slice (vlaf triage), as the refined splits carry
// it (DIR/refinement.json) and the splits report shows it. One schema, the Fields functions
// below, writes and reads it (util/json_fields.h). The refiner's settings, verdict and course
// stay its own (open objects: triage.json documents them, docs/triage.md).
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace vlaf::splits {

// An episode that joined the slice or was flagged, with its score and rank (1: highest).
struct RefinedEpisode {
  uint64_t episode = 0;
  double score = 0;
  size_t rank = 0;
};
template <typename Visit>
void Fields(RefinedEpisode& e, Visit&& v) {
  v("episode", e.episode);
  v("score", e.score);
  v("rank", e.rank);
}

// Every score, for the report's histogram.
struct RefinementScores {
  std::vector<double> seeds, candidates;
};
template <typename Visit>
void Fields(RefinementScores& s, Visit&& v) {
  v("seeds", s.seeds);
  v("candidates", s.candidates);
}

struct Refinement {
  std::string by;                                // the stage that refined ("vlaf triage")
  std::string method;                            // its method
  nlohmann::json settings;                       // its settings
  std::string rule;                              // how a candidate joins, in words
  std::optional<double> threshold, pool_median;  // unset: there were no candidates
  std::vector<RefinedEpisode> added, flagged;    // flagged: seeds that score like the pool
  std::vector<uint64_t> flagged_rollouts;        // seeded by rollouts: rollout ids that did
  nlohmann::json guard, reseed;                  // the refiner's verdict and its course
  RefinementScores scores;

  // Reads FILE (a splits directory's refinement.json). Throws Error naming the file and field.
  static Refinement Read(const std::filesystem::path& file);
};
template <typename Visit>
void Fields(Refinement& r, Visit&& v) {
  v("by", r.by);
  v("method", r.method);
  v("settings", r.settings);
  v("rule", r.rule);
  v("threshold", r.threshold);
  v("pool_median", r.pool_median);
  v("added", r.added);
  v("flagged", r.flagged);
  v("flagged_rollouts", r.flagged_rollouts);
  v("guard", r.guard);
  v("reseed", r.reseed);
  v("scores", r.scores);
}

}  // namespace vlaf::splits
