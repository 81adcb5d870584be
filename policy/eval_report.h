// What EvaluatePolicy measured, as a struct, and its JSON schema (`vlaf eval --json`,
// docs/policy.md): the offline scores per split and role, and the closed loop on the tabletop or
// on PushT. ToJson/FromJson (util/json_fields.h) write and read it by the same walk.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "sim/metrics.h"
#include "sim/pusht_eval.h"
#include "splits/splits.h"
#include "util/enum_names.h"

namespace vlaf::policy {

// One role's frames of one split, scored offline: a checkpoint's token metrics, or a TorchScript
// policy's own per-example loss (its mean). A role without frames has frames 0 and no metric
// worth reading.
struct OfflineScores {
  size_t frames = 0;
  std::optional<double> ce, token_acc, exact_match;      // a checkpoint
  std::optional<std::vector<double>> token_acc_per_dim;  // a checkpoint
  std::optional<double> loss;                            // a TorchScript policy

  // The named metric when the role has frames and the policy reports it; else unset.
  std::optional<double> Metric(std::optional<double> OfflineScores::*metric) const {
    return frames == 0 ? std::nullopt : this->*metric;
  }
};

template <typename Visit>
void Fields(OfflineScores& s, Visit&& visit) {
  visit("ce", s.ce);
  visit("token_acc", s.token_acc);
  visit("token_acc_per_dim", s.token_acc_per_dim);
  visit("exact_match", s.exact_match);
  visit("loss", s.loss);
  visit("frames", s.frames);
}

// One split's scores by role: forget, retain, boundary.
struct RoleScores {
  std::array<OfflineScores, 3> roles;  // indexed by splits::Role (kForget, kRetain, kBoundary)

  const OfflineScores& of(splits::Role r) const { return roles.at(static_cast<size_t>(r)); }
  OfflineScores& of(splits::Role r) { return roles.at(static_cast<size_t>(r)); }
};

template <typename Visit>
void Fields(RoleScores& s, Visit&& visit) {
  for (splits::Role r : {splits::kForget, splits::kRetain, splits::kBoundary}) visit(splits::kRoleNames[r], s.of(r));
}

// The splits scored offline (EvalOptions::offline_splits); the others are unset.
struct OfflineReport {
  std::array<std::optional<RoleScores>, 3> splits;  // indexed by splits::Split

  const std::optional<RoleScores>& of(splits::Split s) const { return splits.at(static_cast<size_t>(s)); }
  std::optional<RoleScores>& of(splits::Split s) { return splits.at(static_cast<size_t>(s)); }
};

template <typename Visit>
void Fields(OfflineReport& o, Visit&& visit) {
  for (splits::Split s : {splits::kTrain, splits::kVal, splits::kTest}) visit(splits::kSplitNames[s], o.of(s));
}

enum class ClosedLoopEnv { kTabletop, kPushT };

// Where the closed loop recorded its tabletop rollouts (EvalOptions::record).
struct RecordedRollouts {
  std::string dir;
  size_t rollouts = 0;
};

template <typename Visit>
void Fields(RecordedRollouts& r, Visit&& visit) {
  visit("dir", r.dir);
  visit("rollouts", r.rollouts);
}

// The closed loop on one simulator: `env` says which of the two metrics holds the figures.
struct ClosedLoopReport {
  ClosedLoopEnv env = ClosedLoopEnv::kTabletop;
  sim::Metrics tabletop;                     // env kTabletop
  sim::PushTMetrics pusht;                   // env kPushT
  std::optional<RecordedRollouts> recorded;  // the tabletop's rollouts, when recorded
};

// {"env", then the simulator's metrics at the same level (sim::Metrics's or sim::PushTMetrics's
// fields), "recorded"}. "env" is visited first, so a reader knows which fields follow; a file
// without it is a tabletop one (written before PushT had a closed loop).
template <typename Visit>
void Fields(ClosedLoopReport& c, Visit&& visit) {
  std::optional<ClosedLoopEnv> env = c.env;
  visit("env", env);
  if (env.value_or(ClosedLoopEnv::kTabletop) != c.env) c.env = env.value_or(ClosedLoopEnv::kTabletop);
  if (c.env == ClosedLoopEnv::kPushT) {
    Fields(c.pusht, visit);
  } else {
    Fields(c.tabletop, visit);
  }
  visit("recorded", c.recorded);
}

struct EvalReport {
  std::optional<OfflineReport> offline;         // unless EvalOptions::offline is false
  std::optional<ClosedLoopReport> closed_loop;  // unless EvalOptions::closed_loop is false
};

template <typename Visit>
void Fields(EvalReport& r, Visit&& visit) {
  visit("offline", r.offline);
  visit("closed_loop", r.closed_loop);
}

}  // namespace vlaf::policy

namespace vlaf {
template <>
struct EnumNames<policy::ClosedLoopEnv> {
  static constexpr const char* kWhat = "closed-loop environment";
  static constexpr std::array<std::pair<policy::ClosedLoopEnv, const char*>, 2> kTable{
      {{policy::ClosedLoopEnv::kTabletop, "tabletop"}, {policy::ClosedLoopEnv::kPushT, "pusht"}}};
};
}  // namespace vlaf
