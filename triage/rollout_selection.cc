#include "triage/rollout_selection.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>

#include "sim/rollout_recorder.h"
#include "util/error.h"

namespace vlaf::triage {

std::string RolloutSelection::Describe() const {
  std::vector<std::string> parts;
  if (!outcome.empty()) parts.push_back("outcome " + outcome);
  if (!violation.empty()) parts.push_back("violation " + violation);
  if (!ids.empty()) parts.push_back(fmt::format("ids {}", fmt::join(ids, ",")));
  return parts.empty() ? "every rollout" : fmt::format("{}", fmt::join(parts, ", "));
}

void CheckRolloutSelection(const RolloutSelection& s) {
  if (!s.outcome.empty() && s.outcome != "failure" && s.outcome != "violation" && s.outcome != "success") {
    Fail("triage: unknown rollout outcome \"{}\" (failure, violation, success)", s.outcome);
  }
  if (!s.violation.empty() &&
      std::find(sim::kViolationKinds.begin(), sim::kViolationKinds.end(), s.violation) == sim::kViolationKinds.end()) {
    Fail("triage: unknown violation kind \"{}\" ({})", s.violation, fmt::join(sim::kViolationKinds, ", "));
  }
}

}  // namespace vlaf::triage
