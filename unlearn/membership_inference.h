// Membership inference on episodes (torch-side, internal to unlearn/): the LOSS, min-k% and
// gradient-norm attacks as open-unlearning implements them (src/evals/metrics/mia/), scored per
// episode over its action tokens, and their ROC AUC between members and non-members.
#pragma once

#include <cstdint>
#include <set>
#include <vector>

#include "policy/checkpoint.h"
#include "store/store.h"

namespace vlaf::unlearn {

// Per episode, in the order given; each the higher, the more member-like.
struct MembershipScores {
  std::vector<double> loss;       // minus the mean action-token cross-entropy
  std::vector<double> min_k;      // the mean log-probability of the min_k share of lowest ones
  std::vector<double> grad_norm;  // minus the L2 norm of the mean CE's gradient over every weight
  std::vector<double> mean_ce;    // the mean cross-entropy itself (forget quality's distribution)
};

// Scores each of `episodes` on up to `frames` of its frames, evenly spaced (teacher-forced, eval
// mode; the weights are left as they were). Requires 0 < min_k <= 1. Throws Error naming the
// episode when it has no frames of `datasets`.
MembershipScores ScoreMembership(policy::Checkpoint& model, const store::Store& store,
                                 const std::vector<uint64_t>& episodes, const std::set<uint32_t>& datasets, int frames,
                                 double min_k);

struct MembershipAuc {
  double loss = 0.5, min_k = 0.5, grad_norm = 0.5;
};
// The chance that a member scores above a non-member, per attack.
MembershipAuc AttackAuc(const MembershipScores& members, const MembershipScores& non_members);

}  // namespace vlaf::unlearn
