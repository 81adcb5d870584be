#include "triage/join_rule.h"

#include <fmt/format.h>

#include "triage/influence_scores.h"
#include "util/error.h"

namespace vlaf::triage {

namespace {
JoinRule RuleOf(const JoinRuleSettings& s) {
  if (!s.rule) Fail("triage: the join rule is unset (WithMethodDefaults sets it)");
  return *s.rule;
}
}  // namespace

bool UsesRandomSetNull(JoinRule rule) { return rule == JoinRule::kRandomSets || rule == JoinRule::kRandomSetsMixture; }

double Threshold(const JoinRuleSettings& s, const std::vector<double>& members, const std::vector<double>& others) {
  switch (RuleOf(s)) {
    case JoinRule::kRandomSets:
      return FdrThreshold(others, s.fdr);
    case JoinRule::kQuantile:
      return Quantile(members, s.quantile);
    case JoinRule::kSeedNormal:
      return SeedNormalThreshold(members, s.spread);
    case JoinRule::kMixture:
    case JoinRule::kRandomSetsMixture:
      break;
  }
  return MixtureThreshold(members, others, s.posterior);
}

std::string Describe(const JoinRuleSettings& s) {
  switch (RuleOf(s)) {
    case JoinRule::kQuantile:
      return fmt::format("a candidate joins when its score reaches the {} quantile of the seeds' leave-one-out scores",
                         s.quantile);
    case JoinRule::kRandomSets:
      return fmt::format(
          "a candidate joins when it is more similar to the seeds than to random sets of as many "
          "episodes, at false-discovery rate {} (Benjamini-Hochberg; scores are z's)",
          s.fdr);
    case JoinRule::kSeedNormal:
      return fmt::format(
          "a candidate joins when its score is at least the seeds' mean less {} of their standard "
          "deviations",
          s.spread);
    case JoinRule::kRandomSetsMixture:
      return "each episode's similarity to the seeds as a z against random sets of as many episodes; a candidate "
             "joins when the mixture fit of those z's (two Gaussians, the seeds in one) makes it more likely a seed "
             "than not";
    case JoinRule::kMixture:
      break;
  }
  return "a candidate joins when a two-Gaussian fit of all the scores (the seeds in one component) makes it more "
         "likely a seed than not";
}

void AddRuleSettings(const JoinRuleSettings& s, nlohmann::json* settings) {
  const JoinRule rule = RuleOf(s);
  (*settings)["rule"] = NameOf(rule);
  switch (rule) {
    case JoinRule::kQuantile:
      (*settings)["quantile"] = s.quantile;
      break;
    case JoinRule::kSeedNormal:
      (*settings)["spread"] = s.spread;
      break;
    case JoinRule::kMixture:
    case JoinRule::kRandomSetsMixture:
      (*settings)["posterior"] = s.posterior;
      break;
    case JoinRule::kRandomSets:
      (*settings)["fdr"] = s.fdr;
      break;
  }
}

void CheckJoinRule(const JoinRuleSettings& s) {
  if (!(s.spread >= 0)) Fail("triage: spread must be 0 or more, got {}", s.spread);
  if (!(s.posterior >= 0.5 && s.posterior < 1)) Fail("triage: posterior must be in [0.5, 1), got {}", s.posterior);
  if (!(s.fdr > 0 && s.fdr < 1)) Fail("triage: fdr must be in (0, 1), got {}", s.fdr);
}

}  // namespace vlaf::triage
