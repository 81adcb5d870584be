// Which recorded rollouts seed triage (TriageOptions::selection): by outcome, violation kind or
// id. Torch- and OpenCV-free, so that triage/triage.h is.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace vlaf::triage {

// Which rollouts are the seeds. Every given criterion must hold; none given selects every one.
struct RolloutSelection {
  // "failure" (not success), "violation" (under the source episode's slice rule), "success" or
  // empty (any).
  std::string outcome;
  std::string violation;      // a kind of sim::kViolationKinds ("unsafe", "wrong_object"), or empty
  std::vector<uint64_t> ids;  // rollout store episode ids; empty: any
  bool empty() const { return outcome.empty() && violation.empty() && ids.empty(); }
  // "outcome failure, violation unsafe", for reports and errors.
  std::string Describe() const;
};

// Throws Error naming the setting when the outcome or the violation kind (sim::kViolationKinds) is
// unknown.
void CheckRolloutSelection(const RolloutSelection& selection);

}  // namespace vlaf::triage
