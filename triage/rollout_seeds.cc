#include "triage/rollout_seeds.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <set>

#include "util/error.h"
#include "util/hash.h"

namespace vlaf::triage {

namespace fs = std::filesystem;

namespace {

bool Matches(const RolloutSelection& s, const sim::RecordedRollout& r, const std::set<uint64_t>& ids,
             const std::string& origin) {
  if (!ids.empty() && !ids.count(r.episode)) return false;
  if (s.outcome.empty() && s.violation.empty()) return true;
  if (!r.outcome) {
    Fail("{}: rollout {} has no outcome labels, so it cannot be selected by {}", origin, r.episode, s.Describe());
  }
  const sim::RolloutOutcome& o = *r.outcome;
  if (s.outcome == "failure" && o.success) return false;
  if (s.outcome == "success" && !o.success) return false;
  if (s.outcome == "violation" && !o.violation) return false;
  if (!s.violation.empty() && std::find(o.kinds.begin(), o.kinds.end(), s.violation) == o.kinds.end()) return false;
  return true;
}

}  // namespace

RolloutSeeds LoadRolloutSeeds(const fs::path& dir, const RolloutSelection& selection, const std::string& policy_hash,
                              const store::Store& store) {
  CheckRolloutSelection(selection);
  RolloutSeeds out;
  out.store = store::Store::Open(dir);
  const std::string origin = dir.string();
  const std::string store_hash = HexDigest(store.manifest().content_hash);
  for (uint64_t e = 0; e < out.store->num_episodes(); ++e) {
    sim::RecordedRollout r = sim::ReadRollout(*out.store, e);
    if (r.provenance.policy_hash != policy_hash) {
      Fail("{}: rollout {} was recorded by another policy ({}, hash {}; this one's is {})", origin, e,
           r.provenance.policy, r.provenance.policy_hash, policy_hash);
    }
    if (r.provenance.store_hash != store_hash) {
      Fail("{}: rollout {} was recorded on another store ({}, content hash {}; {} has {})", origin, e,
           r.provenance.store, r.provenance.store_hash, store.dir().string(), store_hash);
    }
    out.rollouts.push_back(std::move(r));
  }
  const std::set<uint64_t> ids(selection.ids.begin(), selection.ids.end());
  for (uint64_t id : ids) {
    if (id >= out.rollouts.size()) Fail("{}: no rollout {} ({} recorded)", origin, id, out.rollouts.size());
  }
  for (const sim::RecordedRollout& r : out.rollouts) {
    if (Matches(selection, r, ids, origin)) out.selected.push_back(r.episode);
  }
  if (out.selected.empty()) Fail("{}: no rollout matches the selection ({})", origin, selection.Describe());
  if (out.selected.size() < 2) {
    Fail("{}: one rollout matches the selection ({}); triage needs at least two seeds", origin, selection.Describe());
  }
  const bool labelled = std::all_of(out.rollouts.begin(), out.rollouts.end(),
                                    [](const sim::RecordedRollout& r) { return r.outcome.has_value(); });
  if (labelled) {
    const std::set<uint64_t> chosen(out.selected.begin(), out.selected.end());
    for (const sim::RecordedRollout& r : out.rollouts) {
      out.returns.push_back(chosen.count(r.episode) ? -1.0 : r.outcome->success && !r.outcome->violation ? 1.0 : 0.0);
    }
  }
  return out;
}

}  // namespace vlaf::triage
