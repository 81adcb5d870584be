#include "triage/triage.h"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <memory>
#include <numeric>
#include <set>

#include "index/index.h"
#include "policy/policy.h"
#include "splits/request.h"
#include "splits/splits.h"
#include "triage/influence_scores.h"
#include "triage/reseed.h"
#include "triage/rollout_seeds.h"
#include "triage/scoring_method.h"
#include "triage/triage_policy.h"
#include "util/atomic_dir.h"
#include "util/error.h"
#include "util/json_fields.h"
#include "util/mpi_world.h"
#include "util/seconds.h"

namespace vlaf::triage {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// The join rule with re-seeding and the budget, in words.
std::string RuleDescription(const TriageOptions& o, bool reseeds) {
  std::string rule = Describe(o.join);
  if (o.rounds > 0 && reseeds) {
    rule += fmt::format(
        "; the slice then re-scored as the seed set until it stops changing (at most {} rounds{})", o.rounds,
        o.max_round_growth > 0 ? fmt::format(", {}x the first pass", o.max_round_growth) : std::string());
  }
  if (o.budget > 0) rule += fmt::format(", at most {}, best first", o.budget);
  return rule;
}

// The settings every report records: the method and its join rule's parameters.
json CommonSettings(const TriageOptions& o) {
  json settings = {{"method", NameOf(o.method)}, {"similarity", NameOf(o.similarity)},
                   {"budget", o.budget},         {"center", o.center},
                   {"rounds", o.rounds},         {"max_round_growth", o.max_round_growth}};
  AddRuleSettings(o.join, &settings);
  return settings;
}

// The pool rows (row_of) of the request's forget episodes, ascending. Throws Error naming the
// episode when one is not in the pool.
std::vector<size_t> ForgetSeedRows(const TriageOptions& o, const std::vector<uint64_t>& forget,
                                   const std::map<uint64_t, size_t>& row_of) {
  std::vector<size_t> rows;
  for (uint64_t e : forget) {
    auto it = row_of.find(e);
    if (it == row_of.end()) Fail("{}: forget episode {} is not in a dataset the policy knows", o.splits.string(), e);
    rows.push_back(it->second);
  }
  std::sort(rows.begin(), rows.end());
  return rows;
}

// The first pass re-seeded to a fixed point (triage/reseed.h). A fixed point the guard would
// hold back for its share of the policy's `known` episodes is drift, and the first pass stands;
// growth over the first pass is bounded only when asked (max_round_growth > 0): on a fresh store
// a correct fixed point of 413 was 1.38x its first pass.
ReseedResult Refine(const TriageOptions& o, const FirstPass& first, const ScoringRows& rows, size_t known,
                    size_t rollout_rows) {
  const ThresholdRule rule = [&](const std::vector<double>& members, const std::vector<double>& others) {
    return Threshold(o.join, members, others);
  };
  const size_t n = rows.size();
  std::unique_ptr<RandomSetNull> null;
  if (UsesRandomSetNull(*o.join.rule)) {
    null =
        std::make_unique<RandomSetNull>(RandomSetNullOf(first.rows.data(), n, static_cast<int>(first.d), o.similarity));
  }
  const size_t max_members = static_cast<size_t>(o.guard.max_share * static_cast<double>(known)) + rollout_rows;
  ReseedResult r = Reseed(first.rows.data(), n, static_cast<int>(first.d), rows.seed_rows, o.similarity, rule, o.rounds,
                          o.max_round_growth, max_members, null.get());
  if (r.accepted && r.sizes.size() > 1) {
    spdlog::info("triage: re-seeded to a fixed point of {} episodes (slice sizes {})", r.members.size(),
                 fmt::join(r.sizes, ", "));
  } else if (!r.why.empty()) {
    spdlog::info("triage: the first pass stands: {}", r.why);
  }
  return r;
}

// One pass of the join rule over scores that do not depend on the seeds (re-seeding would
// change nothing but the rule's fit): the report's "reseed" entry says so.
ReseedResult OnePass(const TriageOptions& o, const std::vector<double>& score, const std::vector<bool>& is_seed) {
  std::vector<double> members, others;
  for (size_t i = 0; i < score.size(); ++i) (is_seed[i] ? members : others).push_back(score[i]);
  ReseedResult r;
  r.score = score;
  r.threshold = others.empty() ? -INFINITY : Threshold(o.join, members, others);
  for (size_t i = 0; i < score.size(); ++i) {
    if (is_seed[i] || score[i] >= r.threshold) r.members.push_back(i);
  }
  r.sizes = {r.members.size()};
  r.why = "the scores do not depend on the seeds: one pass";
  return r;
}

// What the triage reads, opened and checked against each other.
struct Inputs {
  splits::SplitsDir sdir;
  std::unique_ptr<store::Store> store;
  fs::path index_dir;
  splits::Request request;
  std::unique_ptr<TriagePolicy> policy;
  std::optional<RolloutSeeds> rollouts;
};

Inputs OpenInputs(const TriageOptions& o) {
  splits::SplitsDir sdir = splits::SplitsDir::Open(o.splits);
  auto store = sdir.OpenStore(o.store);
  const fs::path index_dir = index::IndexDirFor(store->dir());
  index::CheckIndexes(*store, index_dir);
  splits::Request request = splits::LoadRequest(o.request);
  const std::string recorded = sdir.request_name();
  if (recorded != request.name) {
    Fail("{}: the splits were made from request \"{}\", not \"{}\"", o.request.string(), recorded, request.name);
  }
  std::unique_ptr<TriagePolicy> policy = LoadTriagePolicy(o.model, o.adapter);
  std::optional<RolloutSeeds> rollouts;
  if (!o.rollouts.empty()) {
    rollouts = LoadRolloutSeeds(o.rollouts, o.selection, vlaf::policy::ModelHash(o.model, o.adapter), *store);
    spdlog::info("triage: {} of {} rollouts are the seeds ({})", rollouts->selected.size(), rollouts->rollouts.size(),
                 o.selection.Describe());
  }
  return {std::move(sdir), std::move(store), index_dir, std::move(request), std::move(policy), std::move(rollouts)};
}

// What joins and what is flagged, by the refined scores: candidates at or above the threshold
// (best first, within the budget), seeds below the pool's median.
struct Verdicts {
  std::vector<size_t> rank;  // per row, 1: highest score
  double pool_median = -INFINITY;
  std::vector<uint64_t> added, flagged, flagged_rollouts;
};

Verdicts Judge(const TriageOptions& o, const ReseedResult& refined, const ScoringRows& rows,
               const RolloutSeeds* rollouts) {
  const std::vector<double>& score = refined.score;
  const size_t n = rows.size();
  Verdicts v;
  std::vector<double> pool_scores;
  for (size_t i = 0; i < n; ++i) {
    if (!rows.is_seed[i]) pool_scores.push_back(score[i]);
  }
  if (!pool_scores.empty()) v.pool_median = Quantile(pool_scores, 0.5);
  std::vector<size_t> order(n);
  std::iota(order.begin(), order.end(), size_t{0});
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return score[a] > score[b]; });
  v.rank.resize(n);
  for (size_t r = 0; r < order.size(); ++r) v.rank[order[r]] = r + 1;
  for (size_t i : order) {
    if (!rows.is_seed[i] && score[i] >= refined.threshold && (o.budget == 0 || v.added.size() < o.budget)) {
      v.added.push_back(rows.pool[i]);
    }
  }
  for (size_t s : rows.seed_rows) {
    if (score[s] >= v.pool_median) continue;
    if (s < rows.pool.size())
      v.flagged.push_back(rows.pool[s]);
    else
      v.flagged_rollouts.push_back(rollouts->selected[s - rows.pool.size()]);
  }
  return v;
}

// The scores of the seeds and of the other rows, each in row order.
std::pair<std::vector<double>, std::vector<double>> SeedAndPoolScores(const std::vector<double>& score,
                                                                      const std::vector<bool>& is_seed) {
  std::pair<std::vector<double>, std::vector<double>> out;
  for (size_t i = 0; i < score.size(); ++i) (is_seed[i] ? out.first : out.second).push_back(score[i]);
  return out;
}

std::optional<double> Finite(double v) { return std::isfinite(v) ? std::optional<double>(v) : std::nullopt; }

// triage.json's rows of the pool and, seeded by rollouts, of the rollouts.
void AddScoredRows(const ReseedResult& refined, const ScoringRows& rows, const Verdicts& v,
                   const std::vector<double>& performance, const TriageOptions& o, const RolloutSeeds* rollouts,
                   TriageReport* report) {
  const std::set<uint64_t> added(v.added.begin(), v.added.end()), flagged(v.flagged.begin(), v.flagged.end());
  for (size_t i = 0; i < rows.pool.size(); ++i) {
    const uint64_t e = rows.pool[i];
    EpisodeScore s{e, refined.score[i], v.rank[i], rows.is_seed[i], added.count(e) > 0, flagged.count(e) > 0, {}};
    if (!performance.empty()) s.performance = performance[i];
    report->episodes.push_back(s);
  }
  if (!rollouts) return;
  RolloutSeedsReport r{o.rollouts.string(), o.selection.Describe(), rollouts->rollouts.size(), {}, v.flagged_rollouts};
  for (size_t k = 0; k < rollouts->selected.size(); ++k) {
    const size_t i = rows.pool.size() + k;
    r.seeds.push_back({rollouts->selected[k], refined.score[i], v.rank[i]});
  }
  report->rollouts = std::move(r);
}

// The refined slice: the request again, with the additions as flagged episodes, held back
// when the guard says so. From rollouts nothing may join (a failure no demonstration taught):
// then no refined splits are written. The refined splits keep the input's train / val / test, so
// the policy triaged (trained on its train split) is still tested only on episodes it was not
// trained on. OUT/splits/refinement.json tells the story the splits report shows.
struct RefinedSplits {
  size_t forget = 0;     // the refined forget slice's episodes
  bool written = false;  // false: nothing joined rollout seeds
  GuardVerdict guard;
};

RefinedSplits WriteRefinedSplits(const TriageOptions& o, const Inputs& in, splits::Request request,
                                 const ScoringMethod& method, const ScoringRows& rows, const FirstPass& first,
                                 const ReseedResult& refined, const Verdicts& v, const json& settings, size_t known,
                                 const fs::path& dir) {
  const RolloutSeeds* rollouts = in.rollouts ? &*in.rollouts : nullptr;
  std::set<uint64_t> seeds(request.seeds.begin(), request.seeds.end());
  if (rollouts) {
    seeds.clear();
    request.select.reset();
    request.description = fmt::format("the demonstrations behind rollouts of {} ({}), by vlaf triage",
                                      o.rollouts.string(), o.selection.Describe());
  }
  seeds.insert(v.added.begin(), v.added.end());
  request.seeds.assign(seeds.begin(), seeds.end());
  const bool found = !rollouts || !seeds.empty();
  if (!found) {
    spdlog::warn("triage: no candidate joins the rollouts' slice (threshold {:.4g}): no refined splits",
                 refined.threshold);
  }
  splits::MakeOptions keep;
  keep.partition = in.sdir.Partition(*in.store);
  keep.partition_from = in.sdir.dir().string();
  splits::Splits split = found ? splits::MakeSplits(*in.store, request, keep) : splits::Splits{};
  const size_t refined_forget = static_cast<size_t>(std::count(split.role.begin(), split.role.end(), splits::kForget));
  // The guard reads the first pass: how well the user's seeds alone set themselves apart. The
  // share is of every episode the policy knows, not of the counterfactual method's narrower pool.
  const auto [first_seeds, first_others] = SeedAndPoolScores(first.score, rows.is_seed);
  const GuardVerdict guard =
      Guard(o.guard, rows.seed_rows.size(), refined_forget, known, rollouts != nullptr, first_seeds, first_others);
  if (guard.held) split.held = fmt::format("vlaf triage: {}", fmt::join(guard.reasons, "; "));
  const auto [seed_scores, pool_scores] = SeedAndPoolScores(refined.score, rows.is_seed);
  auto scored = [&](const std::vector<uint64_t>& episodes) {
    std::vector<splits::RefinedEpisode> a;
    for (uint64_t e : episodes) {
      const size_t i = rows.row_of.at(e);
      a.push_back({e, refined.score[i], v.rank[i]});
    }
    return a;
  };
  const Reseeding& reseed = refined;
  split.refinement = splits::Refinement{"vlaf triage",
                                        NameOf(o.method),
                                        settings,
                                        RuleDescription(o, method.ScoresSimilarities()),
                                        Finite(refined.threshold),
                                        Finite(v.pool_median),
                                        scored(v.added),
                                        scored(v.flagged),
                                        v.flagged_rollouts,
                                        ToJson(guard),
                                        ToJson(reseed),
                                        {seed_scores, pool_scores}};
  if (found) splits::WriteSplits(*in.store, request, split, dir);
  return {refined_forget, found, guard};
}

}  // namespace

std::optional<TriageReport> RunTriage(const TriageOptions& options) {
  CheckTriageOptions(options);
  const TriageOptions o = WithMethodDefaults(options);
  const auto start = std::chrono::steady_clock::now();
  Inputs in = OpenInputs(o);
  const std::unique_ptr<ScoringMethod> method = MakeScoringMethod(o.method);
  const std::set<uint32_t> datasets = in.policy->Datasets(*in.store);
  const RolloutSeeds* rollouts = in.rollouts ? &*in.rollouts : nullptr;

  // The pool: the episodes of the policy's datasets the method scores; the seeds: the forget
  // episodes, or the selected rollouts, whose rows follow the pool's.
  std::vector<uint64_t> known, forget;
  for (uint64_t e = 0; e < in.store->num_episodes(); ++e) {
    if (datasets.count(in.store->episode(e).dataset)) known.push_back(e);
  }
  for (splits::Split s : {splits::kTrain, splits::kVal, splits::kTest}) {
    if (rollouts) break;  // the rollouts are the seeds; the request's slice gives way
    for (uint64_t e : in.sdir.Ids(s, splits::kForget)) forget.push_back(e);
  }
  json settings = CommonSettings(o);
  World& world = World::Get();
  if (world.size() > 1) vlaf::policy::SetTorchThreads(world.ThreadsPerRank());
  ScoringInputs si{o, *in.policy, *in.store, in.sdir, in.index_dir, rollouts, {}};
  const std::vector<uint64_t> pool = method->Pool(si, known, forget, &settings);
  std::map<uint64_t, size_t> row_of;
  for (size_t i = 0; i < pool.size(); ++i) row_of[pool[i]] = i;
  ScoringRows rows{pool, row_of, ForgetSeedRows(o, forget, row_of), {}};
  if (rollouts) {
    for (size_t k = 0; k < rollouts->selected.size(); ++k) rows.seed_rows.push_back(pool.size() + k);
  }
  if (rows.seed_rows.size() < 2) Fail("{}: triage needs at least two forget episodes as seeds", o.splits.string());
  rows.is_seed.assign(pool.size() + (rollouts ? rollouts->selected.size() : 0), false);
  for (size_t s : rows.seed_rows) rows.is_seed[s] = true;

  // Feature rows, then the first pass. Under mpirun the ranks share the gradient work; rank 0
  // owns OUT and does the rest.
  std::unique_ptr<AtomicDir> out;
  std::string out_dir;
  world.RunOnAllRanks("triage " + o.out.string(), [&] {
    if (!world.is_root()) return;
    out = std::make_unique<AtomicDir>(o.out);
    out_dir = out->path().string();
  });
  si.features_file = fs::path(world.Broadcast(out_dir)) / "gradients.emb";
  MethodFeatures features = method->Features(si, rows, &settings);
  if (!world.is_root()) return std::nullopt;
  settings["features"] = features.rows.dim;
  const std::vector<double> performance = std::move(features.performance);
  const FirstPass first = method->Score(si, rows, std::move(features), &settings);
  const ReseedResult refined = method->ScoresSimilarities()
                                   ? Refine(o, first, rows, known.size(), rollouts ? rows.seed_rows.size() : 0)
                                   : OnePass(o, first.score, rows.is_seed);
  const Verdicts v = Judge(o, refined, rows, rollouts);

  const std::string request_name = in.request.name;
  const RefinedSplits r = WriteRefinedSplits(o, in, std::move(in.request), *method, rows, first, refined, v, settings,
                                             known.size(), out->path() / "splits");
  TriageReport report;
  report.request = request_name;
  report.method = o.method;
  report.settings = settings;
  report.seeds = rows.seed_rows.size();
  report.candidates = rows.size() - rows.seed_rows.size();
  report.threshold = Finite(refined.threshold);
  report.pool_median = Finite(v.pool_median);
  report.added = v.added;
  report.flagged = v.flagged;
  report.refined_forget = r.forget;
  report.refined_splits = r.written;
  report.guard = r.guard;
  report.reseed = refined;
  AddScoredRows(refined, rows, v, performance, o, rollouts, &report);
  report.seconds = SecondsSince(start);
  report.Write(out->path());
  out->Commit();
  return report;
}

}  // namespace vlaf::triage
