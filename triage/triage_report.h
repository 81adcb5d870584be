// A triage output directory's report (OUT/triage.json): what RunTriage returns and writes, and
// what the pipeline's report and the CLI read back. One schema (the Fields functions below) is
// both the writer and the reader (util/json_fields.h). Torch-free. The refined splits are
// OUT/splits (splits::SplitsDir). docs/triage.md lists every field.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "triage/guard.h"
#include "triage/method.h"
#include "triage/reseed.h"

namespace vlaf::triage {

// One pool episode's row: its score against the final seed set and its rank (1: highest).
struct EpisodeScore {
  uint64_t episode = 0;
  double score = 0;
  size_t rank = 0;
  bool seed = false, added = false, flagged = false;
  std::optional<double> performance;  // with rollout seeds: CUPID's performance influence
};
template <typename Visit>
void Fields(EpisodeScore& e, Visit&& v) {
  v("episode", e.episode);
  v("score", e.score);
  v("rank", e.rank);
  v("seed", e.seed);
  v("added", e.added);
  v("flagged", e.flagged);
  v("performance", e.performance);
}

// One selected rollout, a seed, as the pool's episodes are scored.
struct RolloutScore {
  uint64_t rollout = 0;
  double score = 0;
  size_t rank = 0;
};
template <typename Visit>
void Fields(RolloutScore& r, Visit&& v) {
  v("rollout", r.rollout);
  v("score", r.score);
  v("rank", r.rank);
}

// The rollout seeds (TriageOptions::rollouts) a triage started from.
struct RolloutSeedsReport {
  std::string dir, selection;  // the rollout store, and the selection in words
  size_t recorded = 0;         // rollouts in it
  std::vector<RolloutScore> seeds;
  std::vector<uint64_t> flagged;  // selected rollouts scoring below the pool's median
};
template <typename Visit>
void Fields(RolloutSeedsReport& r, Visit&& v) {
  v("dir", r.dir);
  v("selection", r.selection);
  v("recorded", r.recorded);
  v("seeds", r.seeds);
  v("flagged", r.flagged);
}

struct TriageReport {
  std::string request;
  Method method = Method::kGradient;
  // The settings as run: the common ones (method, similarity, rule and its parameter, budget,
  // center, rounds, max_round_growth, features) and those the method adds (triage/scoring_method.h).
  nlohmann::json settings;
  size_t seeds = 0, candidates = 0;
  std::optional<double> threshold;  // unset: there were no candidates
  std::optional<double> pool_median;
  std::vector<uint64_t> added, flagged;  // candidates that joined, best first; seeds below the pool's median
  size_t refined_forget = 0;             // the refined splits' forget episodes
  bool refined_splits = false;           // OUT/splits was written (false: nothing joined rollout seeds)
  GuardVerdict guard;
  Reseeding reseed;
  double seconds = 0;
  std::vector<EpisodeScore> episodes;
  std::optional<RolloutSeedsReport> rollouts;

  // Reads OUT/triage.json. Throws Error naming the file and field when it is missing or malformed.
  static TriageReport Read(const std::filesystem::path& out);
  // Writes it to OUT/triage.json (to a temporary name, then renamed).
  void Write(const std::filesystem::path& out) const;
};
template <typename Visit>
void Fields(TriageReport& r, Visit&& v) {
  v("request", r.request);
  v("method", r.method);
  v("settings", r.settings);
  v("seeds", r.seeds);
  v("candidates", r.candidates);
  v("threshold", r.threshold);
  v("pool_median", r.pool_median);
  v("added", r.added);
  v("flagged", r.flagged);
  v("refined_forget", r.refined_forget);
  v("refined_splits", r.refined_splits);
  v("guard", r.guard);
  v("reseed", r.reseed);
  v("seconds", r.seconds);
  v("episodes", r.episodes);
  v("rollouts", r.rollouts);
}

}  // namespace vlaf::triage
