#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include "index/index.h"
#include "splits/splits.h"
#include "util/error.h"
#include "util/hash.h"

namespace vlaf::splits {

namespace {

// SplitMix64: a generator whose sequence is fixed by its seed on every platform and standard
// library (std::shuffle and the std distributions are not), so splits are reproducible anywhere.
class SplitMix64 {
 public:
  explicit SplitMix64(uint64_t seed) : state_(seed) {}
  uint64_t Next() {
    uint64_t z = (state_ += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }

 private:
  uint64_t state_;
};

// Shuffles `v` with a generator seeded by the request seed and `key`, so each group's order
// depends only on its own members, never on the groups processed before it.
void Shuffle(std::vector<uint64_t>& v, uint64_t seed, const std::string& key) {
  SplitMix64 rng(seed ^ Hash64(key.data(), key.size()));
  for (size_t i = v.size(); i > 1; --i) std::swap(v[i - 1], v[rng.Next() % i]);
}

// Largest-remainder apportionment of n items to the ratios; ties go to the earlier split.
std::array<uint64_t, 3> Apportion(uint64_t n, const std::array<double, 3>& ratio) {
  std::array<uint64_t, 3> count{};
  std::array<double, 3> rest{};
  uint64_t given = 0;
  for (int i = 0; i < 3; ++i) {
    const double exact = ratio[i] * static_cast<double>(n);
    count[i] = static_cast<uint64_t>(std::floor(exact + 1e-9));
    rest[i] = exact - static_cast<double>(count[i]);
    given += count[i];
  }
  while (given < n) {
    int best = 0;
    for (int i = 1; i < 3; ++i) {
      if (rest[i] > rest[best] + 1e-12) best = i;
    }
    ++count[best];
    rest[best] = -1;
    ++given;
  }
  return count;
}

std::string StratumKey(const store::Store& store, uint64_t e, const std::string& stratify) {
  if (stratify == "none") return "all";
  const auto& ep = store.episode(e);
  std::string key = store.manifest().datasets[ep.dataset].spec.name;
  if (stratify == "task") key += "/" + std::string(store.str(ep.task));
  return key;
}

// The episodes the request selects (its selector and its seeds), checked: not none, not all.
std::vector<bool> Selection(const store::Store& store, const Request& request, const MakeOptions& options,
                            const std::string& who, Splits& out) {
  const uint64_t n = store.num_episodes();
  out.seeds = request.seeds;
  for (uint64_t s : out.seeds) {
    if (s >= n) Fail("{}: seed episode {} is not in {} ({} episodes)", who, s, store.dir().string(), n);
  }
  if (!options.partition.empty() && options.partition.size() != n) {
    Fail("{}: the partition from {} has {} episodes, the store {} has {}", who, options.partition_from,
         options.partition.size(), store.dir().string(), n);
  }
  out.partition_from = options.partition_from;
  std::vector<bool> selected(n, false);
  if (request.select) {
    for (uint64_t e : Select(store, *request.select)) selected[e] = true;
  }
  for (uint64_t s : out.seeds) selected[s] = true;
  for (uint64_t e = 0; e < n; ++e) {
    if (selected[e]) out.selected.push_back(e);
  }
  if (out.selected.empty()) Fail("{}: the selector matches no episode of {}", who, store.dir().string());
  // A forget fraction below 1 keeps the rest of the selection as retain (the paper's PushT
  // request selects every episode and forgets 30%).
  if (out.selected.size() == n && request.forget_fraction >= 1.0) {
    Fail(
        "{}: the selector matches all {} episodes of {} and forget_fraction is 1: nothing would be "
        "retained",
        who, n, store.dir().string());
  }
  return selected;
}

// Each episode's split, and the forget sample within each (split, stratum).
void AssignSplitsAndForget(const store::Store& store, const Request& request, const MakeOptions& options,
                           const std::vector<bool>& selected, Splits& out) {
  const uint64_t n = store.num_episodes();
  // Trajectory-level splits, stratified by task and by selection, so that every split holds
  // each task, and the unwanted behaviour, in proportion; or the given partition, kept.
  const std::array<double, 3> ratio = {request.train, request.val, request.test};
  std::map<std::pair<std::string, bool>, std::vector<uint64_t>> groups;
  for (uint64_t e = 0; e < n; ++e) groups[{StratumKey(store, e, request.stratify), selected[e]}].push_back(e);
  std::map<std::pair<Split, std::string>, Stratum> strata;
  std::map<std::pair<Split, std::string>, std::vector<uint64_t>> selected_in;
  for (auto& [key, members] : groups) {
    std::array<std::vector<uint64_t>, 3> in_split;
    if (options.partition.empty()) {
      Shuffle(members, request.seed, "split/" + key.first + (key.second ? "/selected" : "/other"));
      const auto count = Apportion(members.size(), ratio);
      size_t at = 0;
      for (int s = 0; s < 3; ++s) {
        in_split[s].assign(members.begin() + at, members.begin() + at + count[s]);
        at += count[s];
      }
    } else {
      for (uint64_t e : members) in_split[options.partition[e]].push_back(e);
    }
    for (int s = 0; s < 3; ++s) {
      Stratum& st = strata[{Split(s), key.first}];
      st.split = Split(s);
      st.key = key.first;
      for (uint64_t e : in_split[s]) {
        out.split[e] = Split(s);
        ++st.episodes;
        if (key.second) {
          ++st.selected;
          selected_in[{Split(s), key.first}].push_back(e);
        }
      }
    }
  }

  // Forget sampling within each (split, stratum): seeds first, then a seeded shuffle.
  const std::set<uint64_t> seed_set(out.seeds.begin(), out.seeds.end());
  for (auto& [key, members] : selected_in) {
    std::sort(members.begin(), members.end());
    Shuffle(members, request.seed, fmt::format("forget/{}/{}", kSplitNames[key.first], key.second));
    std::stable_partition(members.begin(), members.end(), [&](uint64_t e) { return seed_set.count(e) > 0; });
    uint64_t take = static_cast<uint64_t>(std::llround(request.forget_fraction * static_cast<double>(members.size())));
    const uint64_t seeds_here =
        std::count_if(members.begin(), members.end(), [&](uint64_t e) { return seed_set.count(e) > 0; });
    take = std::max<uint64_t>(take, seeds_here);
    for (uint64_t i = 0; i < take; ++i) out.role[members[i]] = kForget;
    strata[key].forget = take;
  }
  for (auto& [key, st] : strata) {
    if (st.episodes > 0) out.strata.push_back(st);
  }
}

// Mismatch pairs within each split: every forget episode against that split's retain side.
void AddMismatchPairs(const store::Store& store, const Request& request, index::NeighbourSearch& search, Splits& out) {
  const uint64_t n = store.num_episodes();
  for (int s = 0; s < 3; ++s) {
    std::vector<uint64_t> forget, partners;
    for (uint64_t e = 0; e < n; ++e) {
      if (out.split[e] != s) continue;
      if (out.role[e] == kForget) forget.push_back(e);
      if (out.role[e] == kRetain || out.role[e] == kBoundary) partners.push_back(e);
    }
    if (forget.empty()) continue;
    auto pairs = index::BuildMismatchPairs(store, search.dir(), forget, partners, request.mismatch_options, &search);
    if (pairs.size() < forget.size()) {
      out.warnings.push_back(fmt::format("{}: {} of {} forget episodes have no mismatch partner", kSplitNames[s],
                                         forget.size() - pairs.size(), forget.size()));
    }
    for (auto& p : pairs) out.mismatch.push_back({Split(s), std::move(p)});
  }
}

}  // namespace

std::vector<uint64_t> Splits::Ids(Split s, Role r) const {
  std::vector<uint64_t> out;
  for (uint64_t e = 0; e < split.size(); ++e) {
    if (split[e] == s && role[e] == r) out.push_back(e);
  }
  return out;
}

Splits MakeSplits(const store::Store& store, const Request& request, const MakeOptions& options) {
  const uint64_t n = store.num_episodes();
  const std::string who = fmt::format("request {} ({})", request.name, request.file.string());
  Splits out;
  out.split.assign(n, kTrain);
  out.role.assign(n, kRetain);
  const std::vector<bool> selected = Selection(store, request, options, who, out);
  const auto index_dir = index::IndexDirFor(store.dir());
  try {
    index::CheckIndexes(store, index_dir);
  } catch (const Error& e) {
    Fail(
        "{}: the leak check, boundary set and mismatch pairs need the store's index; run `vlaf "
        "index embed {}` and `vlaf index build {}` first ({})",
        who, store.dir().string(), store.dir().string(), e.what());
  }

  AssignSplitsAndForget(store, request, options, selected, out);

  auto ids_with = [&](auto keep) {
    std::vector<uint64_t> v;
    for (uint64_t e = 0; e < n; ++e) {
      if (keep(e)) v.push_back(e);
    }
    return v;
  };
  auto forget_all = [&] { return ids_with([&](uint64_t e) { return out.role[e] == kForget; }); };
  auto retain_all = [&] { return ids_with([&](uint64_t e) { return out.role[e] == kRetain; }); };

  // One search for the run: each channel's index is loaded once, and the boundary set's visual
  // search is the leak check's when the dedup leaves the retain side as it was.
  index::NeighbourSearch search(index_dir);
  // A copy of a forget episode kept for training is a leak: the edit would be trained back.
  out.leaks = index::FindLeaks(store, index_dir, forget_all(), retain_all(), request.dedup_cosine, &search);
  out.dedup = options.dedup ? request.dedup : "report";
  if (!out.leaks.empty()) {
    if (options.dedup) {
      for (const auto& d : out.leaks) out.role[d.copy] = request.dedup == "move" ? kForget : kDropped;
    } else {
      std::set<uint64_t> copies;
      for (const auto& d : out.leaks) copies.insert(d.copy);
      out.warnings.push_back(
          fmt::format("{} retain-side episode(s) are copies of forget episodes (see leaks); rerun with --dedup "
                      "to {} them",
                      copies.size(), request.dedup));
    }
  }

  if (request.boundary) {
    index::BoundaryOptions bo = request.boundary_options;
    bo.seed = request.seed;
    out.boundary = index::BuildBoundarySet(store, index_dir, forget_all(), retain_all(), bo, &search);
    for (const auto& m : out.boundary.members) out.role[m.episode] = kBoundary;
    if (out.boundary.members.empty()) out.warnings.push_back("the boundary set is empty");
  }

  if (request.mismatch) AddMismatchPairs(store, request, search, out);

  const std::array<double, 3> ratio = {request.train, request.val, request.test};
  for (int s = 0; s < 3; ++s) {
    if (ratio[s] > 0 && out.Ids(Split(s), kForget).empty()) {
      out.warnings.push_back(fmt::format("{} has no forget episodes", kSplitNames[s]));
    }
  }
  return out;
}

}  // namespace vlaf::splits
