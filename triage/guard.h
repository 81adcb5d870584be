// The over-expansion guard. Triage holds its refined splits back from unlearning
// (splits::Splits::held) when the refined forget slice takes more than `max_share` of the
// episodes of the policy's datasets, when `max_growth` > 0 and it exceeds that many times its
// seeds, or when the scores do not separate the seeds from the candidates (the ROC-AUC of the
// seeds' leave-one-out scores against the candidates' below `min_auc`). A growth bound is off by
// default: ten flagged episodes of a slice of 400 grow 40x by design, and the user expects the
// slice, not a refusal; a slice inflated by scores without signal swallows a large share of the
// pool. A user who has looked and agrees sets `accept_expansion`.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace vlaf::triage {

struct GuardOptions {
  double max_share = 0.3;  // in (0, 1]
  double max_growth = 0;   // 0: no bound; else >= 1
  double min_auc = 0.65;   // in [0, 1]
  bool accept_expansion = false;
};

// The guard's verdict on a refinement (triage.json's "guard").
struct GuardVerdict {
  double growth = 0, max_growth = 0;  // refined forget slice over the seeds (max 0: no bound)
  double share = 0, max_share = 0;    // refined forget slice over the pool
  double auc = 0, min_auc = 0;        // seeds' leave-one-out scores against the candidates'
  std::vector<std::string> reasons;   // empty: it passed
  bool accepted = false;              // it tripped and the user accepted the expansion
  bool held = false;                  // the refined splits are held back from unlearning
};
template <typename Visit>
void Fields(GuardVerdict& g, Visit&& v) {
  v("growth", g.growth);
  v("max_growth", g.max_growth);
  v("share", g.share);
  v("max_share", g.max_share);
  v("auc", g.auc);
  v("min_auc", g.min_auc);
  v("reasons", g.reasons);
  v("accepted", g.accepted);
  v("held", g.held);
}

// The verdict on a refined forget slice of `refined_forget` episodes grown from `seeds`, out of
// the `pool` episodes the policy knows, read on the first pass's scores of the seeds and of the
// other rows. Over rollout seeds (`rollout_seeds`) growth is not bounded: over a handful of
// rollouts it says nothing. Logs each reason. Requires seeds > 0 and pool > 0.
GuardVerdict Guard(const GuardOptions& o, size_t seeds, size_t refined_forget, size_t pool, bool rollout_seeds,
                   const std::vector<double>& seed_scores, const std::vector<double>& pool_scores);

// The ROC-AUC of the seeds' scores against the others' (1 without others): how far the features
// set the seeds apart, read before any label is known.
double SeedSeparation(const std::vector<double>& score, const std::vector<bool>& is_seed);

// Throws Error naming the bound out of range.
void CheckGuard(const GuardOptions& o);

}  // namespace vlaf::triage
