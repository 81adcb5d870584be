#include "triage/guard.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>

#include "util/error.h"
#include "util/rank_statistics.h"

namespace vlaf::triage {

double SeedSeparation(const std::vector<double>& score, const std::vector<bool>& is_seed) {
  if (std::find(is_seed.begin(), is_seed.end(), false) == is_seed.end()) return 1.0;
  return RocAuc(score, is_seed);
}

GuardVerdict Guard(const GuardOptions& o, size_t seeds, size_t refined_forget, size_t pool, bool rollout_seeds,
                   const std::vector<double>& seed_scores, const std::vector<double>& pool_scores) {
  GuardVerdict g;
  g.growth = static_cast<double>(refined_forget) / static_cast<double>(seeds);
  g.share = static_cast<double>(refined_forget) / static_cast<double>(pool);
  g.max_growth = o.max_growth;
  g.max_share = o.max_share;
  g.min_auc = o.min_auc;
  std::vector<double> all = seed_scores;
  all.insert(all.end(), pool_scores.begin(), pool_scores.end());
  std::vector<bool> is_seed(all.size(), false);
  std::fill(is_seed.begin(), is_seed.begin() + static_cast<std::ptrdiff_t>(seed_scores.size()), true);
  g.auc = SeedSeparation(all, is_seed);
  if (g.share > o.max_share) {
    g.reasons.push_back(
        fmt::format("the forget slice takes {:.3f} of the policy's {} episodes (more than max_share {})", g.share, pool,
                    o.max_share));
  }
  if (!rollout_seeds && o.max_growth > 0 && g.growth > o.max_growth) {
    g.reasons.push_back(fmt::format("the forget slice grows {:.2f}x over its {} seeds (more than max_growth {})",
                                    g.growth, seeds, o.max_growth));
  }
  if (g.auc < o.min_auc) {
    g.reasons.push_back(fmt::format(
        "the scores do not separate the seeds from the candidates (ROC-AUC {:.3f} < min_auc {})", g.auc, o.min_auc));
  }
  for (const std::string& r : g.reasons) spdlog::warn("triage: {}", r);
  g.accepted = !g.reasons.empty() && o.accept_expansion;
  g.held = !g.reasons.empty() && !o.accept_expansion;
  if (g.held) spdlog::warn("triage: the refined splits are held back from unlearning (--accept-expansion to use them)");
  return g;
}

void CheckGuard(const GuardOptions& o) {
  if (!(o.max_share > 0 && o.max_share <= 1)) Fail("triage: max_share must be in (0, 1], got {}", o.max_share);
  if ((o.max_growth != 0 && o.max_growth < 1) || !(o.min_auc >= 0 && o.min_auc <= 1)) {
    Fail("triage: max_growth must be 0 (no bound) or at least 1 and min_auc in [0, 1] (got {} and {})", o.max_growth,
         o.min_auc);
  }
}

}  // namespace vlaf::triage
