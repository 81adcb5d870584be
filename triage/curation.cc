#include "triage/curation.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <map>
#include <random>
#include <set>

#include "sim/rollout_recorder.h"
#include "splits/request.h"
#include "splits/splits.h"
#include "store/store.h"
#include "triage/triage_report.h"
#include "util/atomic_dir.h"
#include "util/error.h"
#include "util/file_writer.h"
#include "util/hash.h"
#include "util/json_field.h"
#include "util/json_fields.h"

namespace vlaf::triage {

namespace fs = std::filesystem;

namespace {

// The triage (and the embedding triage, when an arm needs it) checked against each other and
// against the splits: the same rollouts and selection, recorded on the splits' store.
struct CurationInputs {
  TriageReport triage;
  std::optional<TriageReport> nearest;
  splits::SplitsDir sdir;
  std::unique_ptr<store::Store> store;
  splits::Request request;
};

void CheckRolloutStore(const TriageReport& t, const fs::path& dir, const store::Store& store) {
  const auto rollouts = store::Store::Open(t.rollouts->dir);
  if (rollouts->num_episodes() == 0) Fail("{}: the rollout store {} is empty", dir.string(), t.rollouts->dir);
  const std::string recorded = sim::ReadRollout(*rollouts, 0).provenance.store_hash;
  if (recorded != HexDigest(store.manifest().content_hash)) {
    Fail("{}: its rollouts ({}) were recorded on a store with content hash {}, not the splits' store {}", dir.string(),
         t.rollouts->dir, recorded, store.dir().string());
  }
}

bool SameDir(const fs::path& a, const fs::path& b) { return fs::weakly_canonical(a) == fs::weakly_canonical(b); }

CurationInputs OpenCurationInputs(const CurationOptions& o) {
  TriageReport t = TriageReport::Read(o.triage);
  if (!t.rollouts)
    Fail("{}: not seeded by rollouts (vlaf triage --from-rollouts): no performance influence", o.triage.string());
  for (const EpisodeScore& e : t.episodes) {
    if (!e.performance) Fail("{}: episode {} has no performance influence", o.triage.string(), e.episode);
  }
  const bool wants_nearest = std::count(o.arms.begin(), o.arms.end(), CurationArm::kNearest) > 0;
  std::optional<TriageReport> nearest;
  if (wants_nearest && o.nearest.empty())
    Fail("the nearest arm needs an embedding triage of the same rollouts (--nearest)");
  if (!o.nearest.empty()) {
    nearest = TriageReport::Read(o.nearest);
    if (nearest->method != Method::kEmbedding) {
      Fail("{}: a {} triage, not the embedding baseline (--method embedding)", o.nearest.string(),
           NameOf(nearest->method));
    }
    if (!nearest->rollouts || !SameDir(nearest->rollouts->dir, t.rollouts->dir) ||
        nearest->rollouts->selection != t.rollouts->selection) {
      Fail("{}: not seeded by the rollouts {} selected by \"{}\" as {} is", o.nearest.string(), t.rollouts->dir,
           t.rollouts->selection, o.triage.string());
    }
  }
  splits::SplitsDir sdir = splits::SplitsDir::Open(o.splits);
  auto store = sdir.OpenStore(o.store);
  splits::Request request = splits::LoadRequest(o.request);
  if (sdir.request_name() != request.name) {
    Fail("{}: the splits were made from request \"{}\", not \"{}\"", o.request.string(), sdir.request_name(),
         request.name);
  }
  CheckRolloutStore(t, o.triage, *store);
  for (const EpisodeScore& e : t.episodes) {
    if (e.episode >= store->num_episodes()) {
      Fail("{}: episode {} is not an episode of {}", o.triage.string(), e.episode, store->dir().string());
    }
  }
  return {std::move(t), std::move(nearest), std::move(sdir), std::move(store), std::move(request)};
}

// The triage's scored episodes in the train split, ranked by `key` (highest first; ties by id).
template <typename Key>
std::vector<uint64_t> Ranked(const std::vector<EpisodeScore>& episodes, const std::set<uint64_t>& train, Key key) {
  std::vector<std::pair<double, uint64_t>> scored;
  for (const EpisodeScore& e : episodes) {
    if (train.count(e.episode)) scored.push_back({key(e), e.episode});
  }
  std::sort(scored.begin(), scored.end(),
            [](const auto& a, const auto& b) { return a.first != b.first ? a.first > b.first : a.second < b.second; });
  std::vector<uint64_t> ids;
  for (const auto& s : scored) ids.push_back(s.second);
  return ids;
}

// Each arm's order of removal over the pool: most harmful first, nearest first, a seeded shuffle.
std::map<CurationArm, std::vector<uint64_t>> RemovalOrders(const CurationInputs& in, const std::set<uint64_t>& pool,
                                                           uint64_t seed) {
  std::map<CurationArm, std::vector<uint64_t>> order;
  order[CurationArm::kHarmful] =
      Ranked(in.triage.episodes, pool, [](const EpisodeScore& e) { return -*e.performance; });
  if (in.nearest)
    order[CurationArm::kNearest] = Ranked(in.nearest->episodes, pool, [](const EpisodeScore& e) { return e.score; });
  std::vector<uint64_t> shuffled(pool.begin(), pool.end());
  std::mt19937_64 rng(seed);
  std::shuffle(shuffled.begin(), shuffled.end(), rng);
  order[CurationArm::kRandom] = std::move(shuffled);
  order[CurationArm::kNone] = {};
  return order;
}

// The request again with `removed` as its only (flagged) forget episodes, split with the input's
// train / val / test.
splits::Splits ArmSplits(const CurationInputs& in, const CuratedArm& arm, splits::Request* request) {
  request->select.reset();
  request->seeds = arm.removed;
  std::sort(request->seeds.begin(), request->seeds.end());
  request->description = fmt::format("curation: the {} demonstrations of the {} arm removed, by vlaf triage curate",
                                     arm.k, NameOf(arm.arm));
  splits::MakeOptions keep;
  keep.partition = in.sdir.Partition(*in.store);
  keep.partition_from = in.sdir.dir().string();
  return splits::MakeSplits(*in.store, *request, keep);
}

}  // namespace

CurationReport CurationReport::Read(const fs::path& out) {
  return ReadJsonFileAs<CurationReport>(out / "curation.json");
}

CurationReport Curate(const CurationOptions& o) {
  if (o.arms.empty()) Fail("curation: no arm asked for");
  CurationInputs in = OpenCurationInputs(o);
  // The pool: the demonstrations the policy was trained on that the triage scored.
  std::set<uint64_t> train;
  for (splits::Role r : {splits::kForget, splits::kRetain, splits::kBoundary}) {
    for (uint64_t e : in.sdir.Ids(splits::kTrain, r)) train.insert(e);
  }
  std::set<uint64_t> pool, slice;
  for (const EpisodeScore& e : in.triage.episodes) {
    if (!train.count(e.episode)) continue;
    pool.insert(e.episode);
    if (e.added) slice.insert(e.episode);
  }
  std::vector<size_t> ks = o.k.empty() ? std::vector<size_t>{slice.size()} : o.k;
  for (size_t k : ks) {
    if (k == 0 || k > pool.size()) {
      Fail("curation: k {} is not between 1 and the {} train-split demonstrations {} scored", k, pool.size(),
           o.triage.string());
    }
  }
  const auto orders = RemovalOrders(in, pool, o.seed);
  CurationReport report{o.triage.string(),
                        o.nearest.string(),
                        o.splits.string(),
                        in.triage.rollouts->dir,
                        in.triage.rollouts->selection,
                        pool.size(),
                        slice.size(),
                        o.seed,
                        {}};
  AtomicDir dir(o.out);
  for (CurationArm arm : o.arms) {
    for (size_t k : arm == CurationArm::kNone ? std::vector<size_t>{0} : ks) {
      CuratedArm a{arm, k, arm == CurationArm::kNone ? "none" : fmt::format("{}_k{}", NameOf(arm), k), {}, 0, true};
      const std::vector<uint64_t>& order = orders.at(arm);
      a.removed.assign(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(k));
      a.removed_in_slice = static_cast<size_t>(
          std::count_if(a.removed.begin(), a.removed.end(), [&](uint64_t e) { return slice.count(e) > 0; }));
      a.exclude_forget = arm != CurationArm::kNone;
      if (arm == CurationArm::kNone) {
        fs::copy(in.sdir.dir(), dir.path() / a.name, fs::copy_options::recursive);
      } else {
        splits::Request request = splits::LoadRequest(o.request);
        splits::WriteSplits(*in.store, request, ArmSplits(in, a, &request), dir.path() / a.name);
      }
      spdlog::info("curation: {}: {} removed ({} in the refined slice)", a.name, a.removed.size(), a.removed_in_slice);
      report.arms.push_back(std::move(a));
    }
  }
  WriteFileAtomic(dir.path() / "curation.json", ToJson(report).dump(1) + "\n");
  dir.Commit();
  return report;
}

}  // namespace vlaf::triage
