// The join rule: where on the scores a candidate joins the slice. Each rule owns its threshold,
// its description in words (the refinement a splits report shows) and the settings the report
// records of it.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "util/enum_names.h"

namespace vlaf::triage {

enum class JoinRule {
  // Where a two-Gaussian fit of all the scores, the seeds in one component, says a candidate is
  // at least `posterior` likely a seed (MixtureThreshold).
  kMixture,
  // The `quantile` of the seeds' own leave-one-out scores.
  kQuantile,
  // A test per candidate: is it more similar to the seeds than to a random set of as many pool
  // episodes (its z against that null, RandomSetNullOf); the candidates that pass
  // Benjamini-Hochberg at false-discovery rate `fdr` join. Scores and threshold are z's.
  kRandomSets,
  // The same z's, cut where the mixture fit of them says.
  kRandomSetsMixture,
  // The seeds' mean less `spread` of their standard deviations (SeedNormalThreshold), a fit of the
  // seeds alone.
  kSeedNormal,
};

// A rule with the parameters it reads (the others are ignored).
struct JoinRuleSettings {
  // Unset: the scoring method's default (WithMethodDefaults); every function below requires it set.
  std::optional<JoinRule> rule;
  double quantile = 0.05;  // kQuantile: in [0, 1]
  double spread = 2.0;     // kSeedNormal: >= 0
  double fdr = 0.01;       // kRandomSets: in (0, 1)
  double posterior = 0.5;  // kMixture and kRandomSetsMixture: in [0.5, 1)
};

// Whether the rule's scores are z's against the random-set null (RandomSetNullOf).
bool UsesRandomSetNull(JoinRule rule);

// The threshold on the scores of the current members and of the other rows (z's under the
// random-set rules). Requires both lists non-empty. Thread safety: a pure function.
double Threshold(const JoinRuleSettings& s, const std::vector<double>& members, const std::vector<double>& others);

// The rule in words, for the refinement a splits report shows.
std::string Describe(const JoinRuleSettings& s);

// Adds the rule's name and the one parameter it reads to *settings ("rule", and "quantile",
// "spread", "posterior" or "fdr").
void AddRuleSettings(const JoinRuleSettings& s, nlohmann::json* settings);

// Throws Error naming the parameter out of range (spread, posterior, fdr).
void CheckJoinRule(const JoinRuleSettings& s);

}  // namespace vlaf::triage

namespace vlaf {

template <>
struct EnumNames<triage::JoinRule> {
  static constexpr const char* kWhat = "rule";
  static constexpr std::array<std::pair<triage::JoinRule, const char*>, 5> kTable{{
      {triage::JoinRule::kMixture, "mixture"},
      {triage::JoinRule::kQuantile, "quantile"},
      {triage::JoinRule::kRandomSets, "random_sets"},
      {triage::JoinRule::kRandomSetsMixture, "random_sets_mixture"},
      {triage::JoinRule::kSeedNormal, "seed_normal"},
  }};
};

}  // namespace vlaf
