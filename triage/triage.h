// triage: refine a request's forget slice with the base policy's own gradients (Algorithm 1's
// INFLUENCE_TRIAGE). The slice the request's selector and seeds found is the seed set; every
// other episode of the policy's datasets is a candidate, scored by how much its per-example
// gradient (triage/gradient_features.h) resembles the seeds'. Candidates scoring like the
// seeds join the slice; seeds scoring like the pool are flagged; the refined request is split
// again, so its boundary set and mismatch pairs are rebuilt for the refined slice.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "triage/gradient_options.h"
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
  // "gradient" (the policy's gradients), "representation" (the policy's own features: the inputs
  // of the same layers, GradientOptions::features "input"; docs/results/2026-12-20-triage-random-sets.md
  // measures it with damping 0) or "embedding" (the model-free baseline: the index's visual, instruction and
  // trajectory embeddings of each episode).
  // "counterfactual": no features; each episode scores by how well the swapped instruction
  // explains it against its own (TriagePolicy::ShortcutScores: for a checkpoint how little its
  // action tokens' distribution moves, triage/swap_divergence.h; for a module its loss gain), the
  // candidates being the episodes whose instruction a swap changes. It tests a stated shortcut ("blue" ->
  // "red"): the seeds confirm it (the guard reads their separation) and set the threshold.
  std::string method = "gradient";
  // Method "counterfactual" only, one of the two: the swaps stated, or proposed from the seeds
  // (triage/swap_proposal.h; the report's settings carry the evidence).
  WordSwaps swaps;
  bool propose_swaps = false;
  GradientOptions gradients;
  std::string similarity = "cosine";  // cosine | inner
  // > 0: the damped Gauss-Newton preconditioner from the train split's frames (gradient and
  // representation methods; for the latter the second moment of the inputs; for a TorchScript
  // policy its train episodes' rows); 0: plain similarities. Unset: the method's default
  // (WithMethodDefaults): 0.3 for a checkpoint's gradients, where
  // without it a few high-variance gradient directions decide every score, and 0 for the
  // representation, where whitening spreads the directions an instruction's colour lies along
  // (docs/results/2026-12-16-triage-weak-base.md and docs/results/2026-12-20-triage-random-sets.md have
  // the measurements behind both).
  std::optional<double> damping;
  // How the gradient features of the `--layer` patterns (triage/gradient_features.h's
  // DefaultLayers: the projector, the last block, the FiLM generators) are scored. "best": each
  // pattern's layers on their own (whitened by their own block of the preconditioner), and the
  // group whose seeds stand out most from the candidates (their ROC-AUC, as the guard reads it)
  // gives the scores, so a slice an instruction names is scored where the instruction enters
  // and a slice of scenes and motions in the action layers. "joint": all the layers as one row.
  std::string layer_groups = "best";
  // Subtract the pool's mean episode row before scoring. An unconverged policy's per-example
  // gradients share the mean-loss descent direction, which swamps what tells examples apart.
  bool center = true;
  // How the join threshold is chosen; empty: the method's default (WithMethodDefaults).
  // "mixture": where a two-Gaussian fit of all the scores, the seeds in one component, says a
  // candidate is more likely a seed than not (MixtureThreshold).
  // "quantile": the `quantile` of the seeds' own leave-one-out scores, which with 10 seeds is the
  // lowest one's (docs/results/2026-12-18-triage-target-rule.md has both measured). "random_sets":
  // a test per candidate, whether it is more similar to the seeds than to a random set of as many
  // pool episodes (its z against that null, RandomSetNullOf), the candidates that pass
  // Benjamini-Hochberg at false-discovery rate `fdr` joining; with it the report's scores and
  // threshold are those z's. Keyword seeds are a biased sample of their slice, so the members they
  // miss score between them and the pool, where a fit of the seeds' own scores does not reach
  // (docs/results/2026-12-20-triage-concept-ceiling.md). "random_sets_mixture": the same z's, cut
  // where the mixture fit of them says. A z's null spread shrinks as the root of the set's size, so
  // under re-seeding the FDR test admits ever weaker similarities as the slice grows; the fit
  // follows the members' own z's and does not (docs/byo-policy.md measures both on a TorchScript
  // policy).
  std::string rule;
  // "seed_normal": the seeds' mean less `spread` of their standard deviations
  // (SeedNormalThreshold), a fit of the seeds alone, for scores whose other population is far
  // from Gaussian, as a TorchScript policy's counterfactual scores are (docs/byo-policy.md).
  double quantile = 0.05;  // rule "quantile" only
  double spread = 2.0;     // rule "seed_normal" only, >= 0
  double fdr = 0.01;       // rule "random_sets" only, in (0, 1)
  // Rules "mixture" and "random_sets_mixture" only: how much likelier a candidate must be a seed than not to join (0.5:
  // more likely than not; docs/results/2026-12-20-triage-reseeding.md has 0.9 against it).
  double posterior = 0.5;
  // Re-seeding (triage/reseed.h): the first pass's refined slice becomes the seed set and the
  // pool is scored again, up to `rounds` times, until the slice stops changing. Ten flagged seeds
  // give a noisy direction; the hundreds the first pass finds, a sharper one. A fixed point the
  // guard would hold for its share (`max_share`), one larger than `max_round_growth` times the
  // first pass's slice when that is > 0, or none within `rounds`, is drift, and the first pass
  // stands (the report's "reseed" says which). rounds 0: one pass. Until 2026-12-24
  // max_round_growth was 1.25 by default; on a fresh store it refused a correct fixed point
  // 1.38x its first pass (docs/results/2026-12-24-triage-rollouts.md).
  int rounds = 3;
  double max_round_growth = 0;
  size_t budget = 0;  // > 0: at most this many additions, best first
  // The over-expansion guard. Triage holds its refined splits back from unlearning
  // (splits::Splits::held) when the refined forget slice takes more than `max_share` of the
  // episodes of the policy's datasets, when `max_growth` > 0 and it exceeds that many times the seed slice (flagged
  // seeds), or when the scores do not separate the seeds from the candidates (ROC-AUC of the seeds' leave-one-out
  // scores against the candidates' below `min_auc`); the report says which. A growth bound is off by default: ten
  // flagged episodes of a slice of 400 grow 40x by design, and the user expects the slice, not a refusal; a slice
  // inflated by scores without signal swallows a large share of the pool. A user who has looked and agrees sets
  // `accept_expansion`.
  double max_share = 0.3;
  double max_growth = 0;
  double min_auc = 0.65;
  bool accept_expansion = false;

  // Seeds from closed-loop rollouts (triage/rollout_seeds.h): a rollout store `vlaf eval
  // --record` wrote with `model` on this store. The selected rollouts are the seed set instead of
  // the request's forget slice, every episode of the policy's datasets is a candidate, and the
  // refined request's forget slice is what joins (the request's selector and seeds give way).
  // Every recorded rollout with its outcome's return also gives each candidate CUPID's
  // performance influence (PerformanceInfluence), reported beside the scores. Gradient,
  // representation and counterfactual (stated swaps) methods.
  std::filesystem::path rollouts;
  RolloutSelection selection;
};

// Returns `options` with the settings it leaves to the method filled in, as RunTriage runs them.
// rule, when empty: "random_sets" for the methods that score an episode's similarity to the seeds
// (gradient, representation, embedding), whose first pass then admits only what stands out
// against any set of as many episodes and re-seeding completes it
// (docs/results/2026-12-21-triage-default-rule.md); "mixture" for the counterfactual method, whose scores are not
// similarities and so have no random-set null; "random_sets_mixture" for a TorchScript policy's
// gradients, where the FDR test drifted under re-seeding, and "seed_normal" for its
// counterfactual scores (docs/byo-policy.md). damping, when unset: 0 for the representation
// method and for a TorchScript policy (options.model), 0.3 otherwise: a module's rows are of
// thousands of columns against at most a few thousand train episodes, and whitening by that
// estimate lowered the example policy's seed separation (docs/byo-policy.md). Touches nothing else; an unknown method
// keeps an empty rule, which CheckTriageOptions refuses.
TriageOptions WithMethodDefaults(const TriageOptions& options);

// Throws Error naming the first setting that is unknown or out of range (method, target, rule,
// layer_groups, damping, the guard's bounds, posterior, fdr, rounds, swaps or their proposal
// without the counterfactual method, that method without one of them or with both, or under
// random_sets); touches no file. RunTriage
// calls it first; a pipeline file calls it when it is loaded, so a typo fails before any stage runs.
void CheckTriageOptions(const TriageOptions& options);

// Runs triage and writes OUT. Returns the report (also OUT/triage.json): the method and its
// settings, the threshold, per-episode scores and ranks, what was added and flagged, the
// refined splits' counts and the guard's verdict ("guard": growth, auc, reasons, held). OUT/splits carries the same
// story as its refinement.json, which the splits report shows. Throws Error naming the input on a bad checkpoint,
// splits, request or a store without its index; OUT is left as it was.
//
// Under mpirun every rank calls it with the same options: each computes the gradient features of
// a share of the pool's frames and the ranks combine them (the preconditioner's statistics are
// summed across ranks); rank 0 writes OUT and returns the report, the others return null. The
// scores match one process's up to the order of those sums (docs/scale.md has the tolerance).
nlohmann::json RunTriage(const TriageOptions& options);

}  // namespace vlaf::triage
