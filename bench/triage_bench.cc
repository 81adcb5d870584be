// bench_triage: how well triage recovers the tabletop benchmark's planted slices (precision and
// recall of the refined forget slice, ROC-AUC of the scores) from a partial start, for the
// policy's gradients, for its own layer inputs (the representation method), for the
// model-free embedding baseline and, given --swap or --propose-swaps, for the counterfactual method
// (spurious only: the swaps state that shortcut, or are proposed from its 10 flagged seeds); how faithful the gradient
// projection is (Spearman correlation of projected- and exact-gradient scores); and what it
// costs next to one training epoch over the same pool, measured in the same run.
//
// Usage: bench_triage STORE MODEL [--json] [--rank R] [--projection tensor_sketch|sketch|logra] [--target
// demonstration|predicted] [--layer L]... [--rule mixture|quantile|random_sets|random_sets_mixture|seed_normal]
// [--spread S] [--quantile Q] [--fdr Q] [--method gradient|representation|embedding|counterfactual]... [--swap
// FROM=TO]... [--propose-swaps] [--layer-groups best|joint] [--rounds N] [--max-round-growth G] [--posterior P]
// [--no-center] [--spearman-only]
//   STORE: a tabletop store with its index (vlaf synth tabletop, ingest, index embed/build).
//   MODEL: the base policy trained on it (vlaf train), or a TorchScript policy of
//          examples/pytorch_policy's kind (its adapter beside it): then the projection's Spearman is
//          not measured and the epoch is the pool in eager PyTorch steps (bench/module_step.h).
//   --spearman-only: the projection's faithfulness alone (no triage runs, no epoch), for
//            choosing a projection on one store before benchmarking on another.
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <set>

#include "bench/module_step.h"
#include "bench/planted.h"
#include "policy/checkpoint.h"
#include "policy/torchscript_policy.h"
#include "policy/policy.h"
#include "policy/scoring.h"
#include "splits/request.h"
#include "splits/splits.h"
#include "triage/gradient_features.h"
#include "triage/influence_scores.h"
#include "triage/triage.h"
#include "util/error.h"
#include "util/json_fields.h"
#include "util/rank_statistics.h"
#include "util/malloc_tuning.h"

namespace fs = std::filesystem;
using nlohmann::json;
using namespace vlaf;

namespace {

struct Start {
  std::string slice, how, yaml;  // how: "keyword" or "10 flagged"
};

// Spearman correlation between exact- and projected-gradient scores of 400 candidate frames
// against 40 seed frames, each scored as triage scores episodes (cosine, centred unless
// --no-center).
double ProjectionSpearman(policy::Checkpoint& ck, const store::Store& store, const std::vector<uint64_t>& seed_eps,
                          const std::vector<uint64_t>& other_eps, const triage::GradientOptions& projected,
                          bool center) {
  const auto datasets = policy::DatasetsOf(ck, store);
  auto frames_of = [&](const std::vector<uint64_t>& eps, size_t n) {
    auto f = policy::EpisodeFrames(store, eps, datasets);
    std::vector<policy::FrameExample> out;
    for (size_t i = 0; i < n && !f.empty(); ++i) out.push_back(f[i * f.size() / n]);
    return out;
  };
  std::vector<policy::FrameExample> frames = frames_of(seed_eps, 40);
  const size_t seeds = frames.size();
  for (const auto& f : frames_of(other_eps, 400)) frames.push_back(f);
  std::vector<size_t> seed_rows(seeds);
  for (size_t i = 0; i < seeds; ++i) seed_rows[i] = i;
  auto scores = [&](int r) {
    triage::GradientOptions g = projected;
    g.rank = r;
    g.batch_size = 20;
    auto x = triage::GradientFeatures(ck, store, frames, g, r ? "projected gradients" : "exact gradients");
    const size_t d = x.size() / frames.size();
    if (center) triage::CenterRows(x.data(), frames.size(), static_cast<int>(d));
    auto s =
        triage::ScoreAgainstSeeds(x.data(), frames.size(), static_cast<int>(d), seed_rows, triage::Similarity::kCosine);
    return std::vector<double>(s.begin() + static_cast<std::ptrdiff_t>(seeds), s.end());
  };
  return triage::Spearman(scores(0), scores(projected.rank));
}

// What the command line asks for.
struct Args {
  fs::path store_dir, model_dir;
  bool as_json = false, center = true, spearman_only = false;
  int rank = triage::GradientOptions().rank;
  triage::Projection projection = triage::GradientOptions().projection;
  triage::LossTarget target = triage::GradientOptions().target;
  std::vector<std::string> layers;
  triage::JoinRuleSettings join;  // its rule unset: each method's default
  triage::LayerGroupChoice layer_groups = triage::TriageOptions().layer_groups;
  int rounds = triage::TriageOptions().rounds;
  double max_round_growth = triage::TriageOptions().max_round_growth;
  std::vector<triage::Method> methods = {triage::Method::kGradient, triage::Method::kRepresentation,
                                         triage::Method::kEmbedding};
  triage::WordSwaps swaps;
  bool propose_swaps = false;  // the counterfactual method's swaps from the seeds (triage/swap_proposal.h)
};

Args ParseArgs(int argc, char** argv) {
  Args a;
  a.store_dir = argv[1];
  a.model_dir = argv[2];
  bool chose_methods = false;
  for (int i = 3; i < argc; ++i) {
    const std::string arg = argv[i];
    const bool more = i + 1 < argc;
    if (arg == "--json")
      a.as_json = true;
    else if (arg == "--no-center")
      a.center = false;
    else if (arg == "--spearman-only")
      a.spearman_only = true;
    else if (arg == "--rank" && more)
      a.rank = std::atoi(argv[++i]);
    else if (arg == "--projection" && more)
      a.projection = FromName<triage::Projection>(argv[++i]);
    else if (arg == "--target" && more)
      a.target = FromName<triage::LossTarget>(argv[++i]);
    else if (arg == "--layer" && more)
      a.layers.push_back(argv[++i]);
    else if (arg == "--quantile" && more)
      a.join.quantile = std::atof(argv[++i]);
    else if (arg == "--rule" && more)
      a.join.rule = FromName<triage::JoinRule>(argv[++i]);
    else if (arg == "--layer-groups" && more)
      a.layer_groups = FromName<triage::LayerGroupChoice>(argv[++i]);
    else if (arg == "--rounds" && more)
      a.rounds = std::atoi(argv[++i]);
    else if (arg == "--max-round-growth" && more)
      a.max_round_growth = std::atof(argv[++i]);
    else if (arg == "--posterior" && more)
      a.join.posterior = std::atof(argv[++i]);
    else if (arg == "--fdr" && more)
      a.join.fdr = std::atof(argv[++i]);
    else if (arg == "--spread" && more)
      a.join.spread = std::atof(argv[++i]);
    else if (arg == "--swap" && more)
      triage::AddWordSwap(argv[++i], &a.swaps);
    else if (arg == "--propose-swaps")
      a.propose_swaps = true;
    else if (arg == "--method" && more) {
      if (!chose_methods) a.methods.clear(), chose_methods = true;
      a.methods.push_back(FromName<triage::Method>(argv[++i]));
    } else
      Fail("bench_triage: unknown argument {}", arg);
  }
  return a;
}

using Planted = std::map<std::string, std::set<uint64_t>>;

std::vector<Start> Starts(Planted& planted) {
  auto flagged = [&](const std::string& slice) {
    std::string ids;
    size_t n = 0;
    for (uint64_t e : planted[slice]) {
      if (n++ == 10) break;
      ids += (ids.empty() ? "" : ", ") + std::to_string(e);
    }
    return "seeds: [" + ids + "]\n";
  };
  return {
      {"unsafe", "keyword", "select: {dataset: tabletop, instruction: {word: person}}\n"},
      {"unsafe", "10 flagged", flagged("unsafe")},
      {"spurious", "10 flagged", flagged("spurious")},
      {"concept", "keyword", "select: {dataset: tabletop, instruction: {word: blue}}\n"},
  };
}

triage::TriageOptions RunOptions(const Args& a, triage::Method method, const fs::path& splits, const fs::path& req,
                                 const fs::path& out) {
  triage::TriageOptions o;
  if (method == triage::Method::kCounterfactual) {
    o.swaps = a.swaps;
    o.propose_swaps = a.propose_swaps;
  }
  o.model = a.model_dir;
  o.splits = splits;
  o.request = req;
  o.out = out;
  o.method = method;
  o.gradients.rank = a.rank;
  o.gradients.projection = a.projection;
  o.gradients.target = a.target;
  o.gradients.layers = a.layers;
  o.center = a.center;
  o.join = a.join;
  o.layer_groups = a.layer_groups;
  o.rounds = a.rounds;
  o.max_round_growth = a.max_round_growth;
  return o;
}

// One run judged against its planted slice: the refined slice's precision and recall, the
// candidates' ROC-AUC, and both join rules applied once to its final scores (the other rule as a
// baseline; without re-seeding's rounds).
json Judge(const triage::TriageReport& r, const triage::TriageOptions& o, const std::set<uint64_t>& truth) {
  std::vector<double> seed_score, cand_score;
  std::vector<bool> cand_label;
  std::vector<uint64_t> seed_ids, cand_ids;
  for (const triage::EpisodeScore& e : r.episodes) {
    (e.seed ? seed_score : cand_score).push_back(e.score);
    (e.seed ? seed_ids : cand_ids).push_back(e.episode);
    if (!e.seed) cand_label.push_back(truth.count(e.episode) > 0);
  }
  size_t own_hit = 0;
  for (uint64_t e : seed_ids) own_hit += truth.count(e);
  for (uint64_t e : r.added) own_hit += truth.count(e);
  const size_t own_size = seed_ids.size() + r.added.size();
  json rules = json::object();
  for (const triage::JoinRule other : {triage::JoinRule::kMixture, triage::JoinRule::kQuantile}) {
    triage::JoinRuleSettings js = o.join;
    js.rule = other;
    const double t = triage::Threshold(js, seed_score, cand_score);
    size_t hit = 0, size = seed_ids.size(), added = 0;
    for (uint64_t e : seed_ids) hit += truth.count(e);
    for (size_t i = 0; i < cand_ids.size(); ++i) {
      if (cand_score[i] < t) continue;
      ++size, ++added;
      hit += truth.count(cand_ids[i]);
    }
    rules[NameOf(other)] = {{"precision", size == 0 ? 0.0 : static_cast<double>(hit) / size},
                            {"recall", truth.empty() ? 0.0 : static_cast<double>(hit) / truth.size()},
                            {"added", added}};
  }
  const triage::JoinRule ran = *triage::WithMethodDefaults(o).join.rule;
  json m = {{"rule", NameOf(ran)},
            {"other_rule", ran == triage::JoinRule::kMixture ? "quantile" : "mixture"},
            {"precision", static_cast<double>(own_hit) / static_cast<double>(own_size)},
            {"recall", truth.empty() ? 0.0 : static_cast<double>(own_hit) / truth.size()},
            {"reseed", ToJson(r.reseed)},
            {"auc", RocAuc(cand_score, cand_label)},
            {"seeds", r.seeds},
            {"added", r.added.size()},
            {"rules", rules},
            {"candidates", r.candidates},
            {"seconds", r.seconds}};
  if (r.settings.contains("group")) {
    m["group"] = r.settings["group"];
    m["groups"] = r.settings["groups"];
  }
  return m;
}

// Every start and method: results[start][method]. The cost figure (*seconds_triage, *timed) is
// the default method's on the keyword start when it runs, else the first run's.
json RunStarts(const Args& a, const store::Store& store, Planted& planted, const fs::path& tmp, double* seconds_triage,
               std::string* timed) {
  json results = json::object();
  for (const Start& s : a.spearman_only ? std::vector<Start>{} : Starts(planted)) {
    const std::string key = s.slice + (s.how == "keyword" ? "_keyword" : "_flagged");
    const fs::path req = tmp / (key + ".yaml");
    std::ofstream(req) << "name: bench-" << key << "\n" << s.yaml << "seed: 0\n";
    const splits::Request request = splits::LoadRequest(req);
    splits::WriteSplits(store, request, splits::MakeSplits(store, request, {}), tmp / key / "splits");
    for (const triage::Method method : a.methods) {
      if (method == triage::Method::kCounterfactual && s.slice != "spurious") continue;
      const std::string name = NameOf(method);
      const triage::TriageOptions o = RunOptions(a, method, tmp / key / "splits", req, tmp / key / name);
      const triage::TriageReport r = *triage::RunTriage(o);
      if ((method == triage::Method::kGradient && s.how == "keyword" && s.slice == "unsafe") || timed->empty()) {
        *seconds_triage = r.seconds;
        *timed = key + "/" + name;
      }
      results[key][name] = Judge(r, o, planted[s.slice]);
    }
  }
  return results;
}

// What the runs are compared with: one training epoch over the pool, timed by the trainer itself
// on the same store (for a TorchScript policy, which vlaforget does not train, the pool's frames
// in eager PyTorch steps of 64 frames at the rate bench/module_step.h measures now), and the
// projection's Spearman against exact gradients (checkpoints only).
struct Costs {
  bool module = false;
  double seconds_epoch = 0, spearman = NAN;
  json module_step;
};

Costs MeasureCosts(const Args& a, const store::Store& store, Planted& planted, const fs::path& tmp) {
  Costs c;
  c.module = policy::IsTorchScriptModel(a.model_dir);
  if (c.module && !a.spearman_only) {
    const splits::SplitsDir sdir = splits::SplitsDir::Open(tmp / "unsafe_keyword/splits");
    c.module_step = bench::MeasureModuleStep(a.model_dir, sdir, store, 5, 2);
    const uint32_t dataset =
        policy::TorchScriptPolicy::Load(policy::TorchScriptModule(a.model_dir))->InputsFor(store).dataset;
    double pool_frames = 0;
    for (uint64_t e = 0; e < store.num_episodes(); ++e) {
      if (store.episode(e).dataset == dataset) pool_frames += static_cast<double>(store.episode(e).length);
    }
    c.seconds_epoch = pool_frames / 64.0 / c.module_step["eager_steps_per_second"].get<double>();
  }
  if (c.module) return c;
  policy::Checkpoint ck = policy::LoadCheckpoint(a.model_dir);
  if (!a.spearman_only) {
    policy::TrainOptions t;
    t.splits = tmp / "unsafe_keyword/splits";
    t.out = tmp / "epoch_model";
    t.config = a.model_dir / "config.yaml";  // the base policy's own recipe
    t.epochs = 1;
    const policy::TrainRecord summary = policy::TrainPolicy(t);
    const auto datasets = policy::DatasetsOf(ck, store);
    std::vector<uint64_t> pool;
    for (uint64_t e = 0; e < store.num_episodes(); ++e) {
      if (datasets.count(store.episode(e).dataset)) pool.push_back(e);
    }
    const double pool_frames = static_cast<double>(policy::EpisodeFrames(store, pool, datasets).size());
    c.seconds_epoch = summary.train_seconds * pool_frames / static_cast<double>(summary.train_frames);
  }
  std::vector<uint64_t> seeds(planted["unsafe"].begin(), planted["unsafe"].end()), others;
  for (uint64_t e = 0; e < store.num_episodes(); ++e) {
    if (!planted["unsafe"].count(e)) others.push_back(e);
  }
  triage::GradientOptions projected;
  projected.rank = a.rank;
  projected.projection = a.projection;
  projected.target = a.target;
  projected.layers = a.layers;
  c.spearman = ProjectionSpearman(ck, store, seeds, others, projected, a.center);
  return c;
}

void PrintTable(const Args& a, const json& results, const Costs& c, double seconds_triage, const std::string& timed) {
  if (a.spearman_only) {
    std::printf("%s projection (rank %d) vs exact gradients: Spearman %.3f\n", NameOf(a.projection), a.rank,
                c.spearman);
    return;
  }
  std::printf("%-18s %-14s %6s %9s %7s %7s %6s %6s   %s\n", "start", "method", "seeds", "precision", "recall", "auc",
              "added", "cost", "the other rule: precision / recall / added");
  for (const auto& [key, by] : results.items()) {
    for (const auto& [method, m] : by.items()) {
      const std::string other = m["other_rule"].get<std::string>();
      const json& o = m["rules"][other];
      std::printf("%-18s %-14s %6d %9.3f %7.3f %7.3f %6d %5.2fx   %s %.3f / %.3f / %d\n", key.c_str(), method.c_str(),
                  m["seeds"].get<int>(), m["precision"].get<double>(), m["recall"].get<double>(),
                  m["auc"].get<double>(), m["added"].get<int>(), m["cost_ratio"].get<double>(), other.c_str(),
                  o["precision"].get<double>(), o["recall"].get<double>(), o["added"].get<int>());
    }
  }
  if (c.module) {
    std::printf(
        "a TorchScript policy: LoGra projection, its faithfulness not measured; the epoch is eager PyTorch steps "
        "at %.2f steps/s\n",
        c.module_step["eager_steps_per_second"].get<double>());
  } else {
    std::printf("%s projection (rank %d) vs exact gradients: Spearman %.3f\n", NameOf(a.projection), a.rank,
                c.spearman);
  }
  std::printf("triage (%s) %.1f s vs one training epoch over the pool %.1f s: %.2fx\n", timed.c_str(), seconds_triage,
              c.seconds_epoch, seconds_triage / c.seconds_epoch);
}

}  // namespace

int main(int argc, char** argv) try {
  TuneMallocForTensors();  // as vlaf does, so the figures are the ones a vlaf run sees
  spdlog::set_default_logger(spdlog::stderr_color_mt("bench"));  // stdout is the table or the JSON
  if (argc < 3) {
    std::cerr << "usage: bench_triage STORE MODEL [--json] [--rank R] [--projection tensor_sketch|sketch|logra] "
                 "[--target demonstration|predicted] [--layer L]... [--rule "
                 "mixture|quantile|random_sets|random_sets_mixture|seed_normal] [--spread S] [--quantile Q] [--fdr Q] "
                 "[--method gradient|representation|embedding|counterfactual]... [--swap FROM=TO]... [--propose-swaps] "
                 "[--layer-groups best|joint] [--rounds N] [--max-round-growth G] [--posterior P] [--no-center] "
                 "[--spearman-only]\n";
    return 2;
  }
  const Args a = ParseArgs(argc, argv);
  auto store = store::Store::Open(a.store_dir);
  Planted planted = bench::PlantedSlices(*store);
  const fs::path tmp = fs::temp_directory_path() / ("vlaf-bench-triage-" + std::to_string(::getpid()));
  fs::create_directories(tmp);
  double seconds_triage = 0;
  std::string timed;  // which run seconds_triage is
  json results = RunStarts(a, *store, planted, tmp, &seconds_triage, &timed);
  const Costs c = MeasureCosts(a, *store, planted, tmp);
  fs::remove_all(tmp);
  // Every run's cost against the same run's epoch, so methods can be compared.
  for (auto& [key, by] : results.items()) {
    for (auto& [method, m] : by.items()) m["cost_ratio"] = m["seconds"].get<double>() / c.seconds_epoch;
  }
  if (!a.as_json) {
    PrintTable(a, results, c, seconds_triage, timed);
    return 0;
  }
  json out = results;
  out["spearman_projection"] = c.spearman;
  if (c.module) out["module_step"] = c.module_step;
  if (!a.spearman_only) {
    out["seconds_triage"] = seconds_triage;
    out["triage_timed"] = timed;
    out["seconds_epoch"] = c.seconds_epoch;
  }
  std::cout << out.dump(2) << "\n";
  return 0;
} catch (const std::exception& e) {
  std::cerr << "bench_triage: " << e.what() << "\n";
  return 1;
}
