#include "triage/triage_options.h"

#include "policy/policy.h"
#include "triage/scoring_method.h"
#include "util/error.h"

namespace vlaf::triage {

TriageOptions WithMethodDefaults(const TriageOptions& options) {
  TriageOptions o = options;
  const std::unique_ptr<ScoringMethod> method = MakeScoringMethod(o.method);
  const bool module = vlaf::policy::IsTorchScriptModel(o.model);
  if (!o.join.rule) o.join.rule = method->DefaultRule(module);
  if (!o.damping) o.damping = method->DefaultDamping(module);
  return o;
}

void CheckTriageOptions(const TriageOptions& options) {
  const TriageOptions o = WithMethodDefaults(options);
  const std::unique_ptr<ScoringMethod> method = MakeScoringMethod(o.method);
  const int given = static_cast<int>(!o.swaps.empty()) + static_cast<int>(o.propose_swaps);
  if (method->TakesSwaps() != (given > 0) || given > 1) {
    Fail(
        "triage: word swaps go with the counterfactual method, which needs them stated or proposed, not both "
        "(method {}, {} swaps, propose_swaps {})",
        NameOf(o.method), o.swaps.size(), o.propose_swaps);
  }
  method->Check(o);
  if (o.rollouts.empty() && !o.selection.empty()) {
    Fail("triage: a rollout selection ({}) needs rollouts to select from", o.selection.Describe());
  }
  if (!o.rollouts.empty()) CheckRolloutSelection(o.selection);
  CheckGuard(o.guard);
  CheckJoinRule(o.join);
  if (!(*o.damping >= 0)) Fail("triage: damping must be 0 or more, got {}", *o.damping);
  if (o.rounds < 0 || (o.max_round_growth != 0 && o.max_round_growth < 1)) {
    Fail("triage: rounds must be 0 or more and max_round_growth 0 (no bound) or at least 1 (got {} and {})", o.rounds,
         o.max_round_growth);
  }
}

}  // namespace vlaf::triage
