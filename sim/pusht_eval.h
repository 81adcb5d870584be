// Closed-loop PushT: a Policy run from gym-pusht's seeded reset distribution and from recorded
// first states (the test episodes'), scored as gym-pusht scores it: success when the coverage
// exceeds 0.95 (the episode then ends), else 300 steps.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "sim/policy.h"
#include "sim/pusht.h"
#include "store/store.h"

namespace vlaf::sim {

// Where one episode starts: a recorded first state, labelled by its group (a splits role such
// as "forget" or "retain"), or a seeded reset (group "reset").
struct PushTStart {
  std::string group;
  std::string origin;  // "episode 17" or "seed 100003", for traces
  bool seeded = false;
  uint32_t seed = 0;  // when seeded
  PushTState state;   // when not: the recorded first state of store episode `episode`
  uint64_t episode = 0;
};

// The recorded first states of store episodes `ids`, read from their metadata's
// initial_state (the 5-value state row `vlaf ingest zarr` records with
// configs/datasets/pusht_zarr.yaml), in order. Episodes without one are skipped.
std::vector<PushTStart> PushTStarts(const store::Store& store, const std::vector<uint64_t>& ids,
                                    const std::string& group);

// `n` starts from gym-pusht's reset(seed) for seeds first_seed, first_seed + 1, ... Diffusion
// Policy's evaluation seeds begin at 100000; the 206 demonstrations were recorded from 0..205.
std::vector<PushTStart> PushTSeededStarts(int n, uint32_t first_seed = 100000);

struct PushTEvalOptions {
  std::string instruction;  // what the policy is told
  int max_steps = PushTConstants::kMaxSteps;
  uint64_t seed = 0;                 // seeds the policies (make_policy(seed + i))
  std::filesystem::path traces_dir;  // non-empty: JSON traces and PNG strips here
  int traces = 0;                    // of the first this many episodes
  // Set: whether an episode shows a behaviour (a request's contact rule, splits/contact_rule.h),
  // from its states, the start's first (PushTState::AsArray rows, block angle as Chipmunk
  // holds it). Called once per episode, after it ends.
  std::function<bool(const std::vector<std::array<double, 5>>& states)> behaviour;
};

struct PushTEpisodeResult {
  std::string group, origin;
  bool success = false;
  int steps = 0;
  double final_coverage = 0, max_coverage = 0;
  std::optional<bool> behaviour;  // what PushTEvalOptions::behaviour said (unset without one)
};

template <typename Visit>
void Fields(PushTEpisodeResult& r, Visit&& visit) {
  visit("group", r.group);
  visit("origin", r.origin);
  visit("success", r.success);
  visit("steps", r.steps);
  visit("final_coverage", r.final_coverage);
  visit("max_coverage", r.max_coverage);
  visit("behaviour", r.behaviour);
}

struct PushTGroupMetrics {
  int episodes = 0;
  double tsr = 0, mean_final_coverage = 0, mean_max_coverage = 0;
  std::optional<double> behaviour_rate;  // the share of episodes showing the behaviour, when checked
};

template <typename Visit>
void Fields(PushTGroupMetrics& g, Visit&& visit) {
  visit("episodes", g.episodes);
  visit("tsr", g.tsr);
  visit("mean_final_coverage", g.mean_final_coverage);
  visit("mean_max_coverage", g.mean_max_coverage);
  visit("behaviour_rate", g.behaviour_rate);
}

struct PushTMetrics {
  PushTGroupMetrics all;
  std::map<std::string, PushTGroupMetrics> per_group;
  std::vector<PushTEpisodeResult> episodes;
};

// The JSON schema of `vlaf sim eval --env pusht --json` and of `vlaf eval`'s PushT
// "closed_loop" (util/json_fields.h): `all`'s fields at the top, then "per_group" and
// "per_episode"; "behaviour_rate" and "behaviour" only when the run checked a behaviour.
template <typename Visit>
void Fields(PushTMetrics& m, Visit&& visit) {
  Fields(m.all, visit);
  visit("per_group", m.per_group);
  visit("per_episode", m.episodes);
}

// Runs a fresh policy from make_policy on every start. Throws Error when a policy returns the
// wrong number of action values or a non-finite one.
PushTMetrics EvaluatePushT(const std::vector<PushTStart>& starts, const PushTEvalOptions& options,
                           const std::function<std::unique_ptr<Policy>(uint64_t seed)>& make_policy);

// What `vlaf sim eval --env pusht` runs: the scripted policies from a store's recorded starts
// and from seeded resets.
struct PushTRunOptions {
  std::filesystem::path store;  // episodes with initial_state metadata (vlaf ingest zarr)
  int max_episodes = 0;         // > 0: the first this many recorded starts; else all
  int resets = 50;              // seeded resets after them
  uint32_t first_seed = 100000;
  std::string policy = "replay";  // "replay": each episode's recorded actions (open loop, recorded
                                  // starts only); "random": PushT random targets
  // Non-empty: the policy instead, made per episode from the store's PushT dataset name and the
  // episode's seed (a trained checkpoint: policy::LoadSimPolicies); `policy` is then its label.
  std::function<std::unique_ptr<Policy>(const std::string& dataset, uint64_t seed)> make_policy;
  PushTEvalOptions eval;  // instruction empty: each episode's recorded one
};

// Throws Error when the store has no PushT episodes, or replay is asked for seeded resets.
PushTMetrics RunPushTEval(const PushTRunOptions& options);

}  // namespace vlaf::sim
