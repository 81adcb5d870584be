// What a triage run is asked to do (RunTriage, triage/triage.h), and the defaults each scoring
// method fills in. The CLI and the pipeline file parse names into these values; nothing past them
// compares a name.
#pragma once

#include <filesystem>
#include <optional>

#include "triage/gradient_options.h"
#include "triage/guard.h"
#include "triage/influence_scores.h"
#include "triage/join_rule.h"
#include "triage/method.h"
#include "triage/rollout_selection.h"
#include "triage/word_swaps.h"

namespace vlaf::triage {

struct TriageOptions {
  std::filesystem::path store;  // empty: the store the splits were made from
  // The base policy: a checkpoint directory, or a TorchScript policy (docs/byo-policy.md) with
  // its adapter YAML (empty: adapter.yaml beside the module).
  std::filesystem::path model;
  std::filesystem::path adapter;
  std::filesystem::path splits;   // the request's splits (their forget set is the seed)
  std::filesystem::path request;  // the request file those splits were made from
  std::filesystem::path out;      // written atomically: triage.json, gradients.emb, splits/

  Method method = Method::kGradient;  // triage/scoring_method.h says what each scores
  // Method kCounterfactual only, one of the two: the swaps stated, or proposed from the seeds
  // (triage/swap_proposal.h; the report's settings carry the evidence).
  WordSwaps swaps;
  bool propose_swaps = false;
  GradientOptions gradients;
  Similarity similarity = Similarity::kCosine;
  // > 0: the damped Gauss-Newton preconditioner from the train split's frames (gradient and
  // representation methods; for the latter the second moment of the inputs; for a TorchScript
  // policy its train episodes' rows); 0: plain similarities. Unset: the method's default.
  std::optional<double> damping;
  LayerGroupChoice layer_groups = LayerGroupChoice::kBest;
  // Subtract the pool's mean episode row before scoring. An unconverged policy's per-example
  // gradients share the mean-loss descent direction, which swamps what tells examples apart.
  bool center = true;
  JoinRuleSettings join;  // its rule unset: the method's default
  // Re-seeding (triage/reseed.h): the first pass's refined slice becomes the seed set and the
  // pool is scored again, up to `rounds` times, until the slice stops changing. A fixed point the
  // guard would hold for its share (guard.max_share), one larger than `max_round_growth` times the
  // first pass's slice when that is > 0, or none within `rounds`, is drift, and the first pass
  // stands (the report's "reseed" says which). rounds 0: one pass. Until 2026-12-24
  // max_round_growth was 1.25 by default; on a fresh store it refused a correct fixed point
  // 1.38x its first pass (docs/results/2026-12-24-triage-rollouts.md).
  int rounds = 3;
  double max_round_growth = 0;
  size_t budget = 0;  // > 0: at most this many additions, best first
  GuardOptions guard;

  // Seeds from closed-loop rollouts (triage/rollout_seeds.h): a rollout store `vlaf eval
  // --record` wrote with `model` on this store. The selected rollouts are the seed set instead of
  // the request's forget slice, every episode of the policy's datasets is a candidate, and the
  // refined request's forget slice is what joins (the request's selector and seeds give way).
  // Every recorded rollout with its outcome's return also gives each candidate CUPID's
  // performance influence (PerformanceInfluence), reported beside the scores. Gradient,
  // representation, embedding and counterfactual (stated swaps) methods.
  std::filesystem::path rollouts;
  RolloutSelection selection;
};

// Returns `options` with the settings it leaves to the method filled in, as RunTriage runs them:
// the join rule and the damping (ScoringMethod::DefaultRule, DefaultDamping). Touches nothing else.
TriageOptions WithMethodDefaults(const TriageOptions& options);

// Throws Error naming the first setting that is out of range or that the method refuses (the
// guard's bounds, the rule's parameters, rounds, damping, swaps or their proposal without the
// counterfactual method, that method without one of them or with both, or under a random-set
// rule, a rollout selection without rollouts); touches no file. RunTriage calls it first; a
// pipeline file calls it when it is loaded, so a mistake fails before any stage runs.
void CheckTriageOptions(const TriageOptions& options);

}  // namespace vlaf::triage
