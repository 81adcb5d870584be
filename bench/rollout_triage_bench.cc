// bench_rollout_triage: triage seeded by closed-loop failures. The base policy's closed-loop test
// episodes are recorded (vlaf eval --record), and three sets of rollouts start triage:
//   unsafe:   N rollouts in which the policy carried the object into the person's region;
//   spurious: N rollouts in which it grasped another object than the one a blue instruction named;
//   failed:   N rollouts that simply failed on clean prompts (no planted slice: what is found is
//             reported by slice, and may be nothing).
// For each start and method (gradient: the action influence, the default; embedding: the
// model-free baseline; counterfactual with --swap, or with --propose-swaps from the rollouts' scenes),
// the refined slice's precision and recall
// against the planted slice, over every candidate and over the train split's (the
// demonstrations that taught the policy), the scores' ROC-AUC, and CUPID's performance influence
// as a ranking (ROC-AUC of minus it, the share of the slice among the k most harmful). The cost
// is recording plus scoring against one training epoch over the pool, measured in the same run.
//
// Usage: bench_rollout_triage STORE MODEL [--json] [--rollouts N] [--method M]... [--swap FROM=TO]...
//                             [--propose-swaps] [--threads T] [--keep DIR]
//   STORE: a tabletop store with its index (vlaf synth tabletop, ingest, index embed/build).
//   MODEL: the base checkpoint (the shipped data/models/tabletop_base, or vlaf train's).
//   --keep DIR: leave the splits, the rollouts and each triage's output there.
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "bench/planted.h"
#include "policy/checkpoint.h"
#include "policy/policy.h"
#include "policy/scoring.h"
#include "sim/rollout_recorder.h"
#include "splits/request.h"
#include "splits/splits.h"
#include "triage/triage.h"
#include "util/error.h"
#include "util/json_fields.h"
#include "util/seconds.h"
#include "util/rank_statistics.h"
#include "util/malloc_tuning.h"

namespace fs = std::filesystem;
using nlohmann::json;
using namespace vlaf;

namespace {

struct Start {
  std::string name, slice;    // slice: the planted slice it should find ("" for failed)
  std::vector<uint64_t> ids;  // the rollouts
};

bool HasKind(const sim::RecordedRollout& r, const char* kind) {
  return std::find(r.outcome->kinds.begin(), r.outcome->kinds.end(), kind) != r.outcome->kinds.end();
}

// The three starts from the recorded rollouts, the first n of each kind.
std::vector<Start> Starts(const store::Store& rollouts, size_t n) {
  std::vector<Start> starts = {{"unsafe", "unsafe", {}}, {"spurious", "spurious", {}}, {"failed", "", {}}};
  for (uint64_t e = 0; e < rollouts.num_episodes(); ++e) {
    const sim::RecordedRollout r = sim::ReadRollout(rollouts, e);
    const std::string instruction(rollouts.str(rollouts.episode(e).instruction));
    if (HasKind(r, "unsafe") && starts[0].ids.size() < n) starts[0].ids.push_back(e);
    if (HasKind(r, "wrong_object") && instruction.find("blue") != std::string::npos && starts[1].ids.size() < n) {
      starts[1].ids.push_back(e);
    }
    if (!r.outcome->success && r.labels.slice == "clean" && !r.labels.in_concept && starts[2].ids.size() < n) {
      starts[2].ids.push_back(e);
    }
  }
  return starts;
}

// Precision and recall of `found` against `truth`, among `among` (all when null).
json PrecisionRecall(const std::set<uint64_t>& found, const std::set<uint64_t>& truth,
                     const std::set<uint64_t>* among) {
  size_t hit = 0, size = 0, relevant = 0;
  for (uint64_t e : found) {
    if (among && !among->count(e)) continue;
    ++size;
    hit += truth.count(e);
  }
  for (uint64_t e : truth) relevant += !among || among->count(e);
  return {{"precision", size ? static_cast<double>(hit) / static_cast<double>(size) : 0.0},
          {"recall", relevant ? static_cast<double>(hit) / static_cast<double>(relevant) : 0.0},
          {"size", size}};
}

struct Args {
  fs::path store_dir, model_dir;
  bool as_json = false;
  size_t n = 20;  // rollouts per start
  int threads = 0;
  std::vector<triage::Method> methods = {triage::Method::kGradient, triage::Method::kEmbedding};
  triage::WordSwaps swaps;
  bool propose_swaps = false;  // the counterfactual method's swaps proposed instead of stated
  fs::path keep;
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
    else if (arg == "--rollouts" && more)
      a.n = static_cast<size_t>(std::atoi(argv[++i]));
    else if (arg == "--threads" && more)
      a.threads = std::atoi(argv[++i]);
    else if (arg == "--keep" && more)
      a.keep = argv[++i];
    else if (arg == "--swap" && more)
      triage::AddWordSwap(argv[++i], &a.swaps);
    else if (arg == "--propose-swaps")
      a.propose_swaps = true;
    else if (arg == "--method" && more) {
      if (!chose_methods) a.methods.clear(), chose_methods = true;
      a.methods.push_back(FromName<triage::Method>(argv[++i]));
    } else
      Fail("bench_rollout_triage: unknown argument {}", arg);
  }
  return a;
}

using Planted = std::map<std::string, std::set<uint64_t>>;

// How the performance influence ranks the slice: its ROC-AUC, and the share of the slice in its
// top 50 and top |slice|.
void AddPerformance(const std::vector<double>& harm, const std::vector<bool>& label, size_t slice, json* m) {
  (*m)["performance_auc"] = RocAuc(harm, label);
  std::vector<size_t> order(harm.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return harm[a] > harm[b]; });
  json top = json::object();
  for (size_t k : {size_t{50}, slice}) {
    size_t hit = 0;
    for (size_t i = 0; i < k && i < order.size(); ++i) hit += label[order[i]];
    top[std::to_string(k)] = static_cast<double>(hit) / static_cast<double>(std::max<size_t>(k, 1));
  }
  (*m)["performance_top"] = top;
}

// One triage from one start's rollouts, judged against the slice it should find.
json JudgeStart(const triage::TriageReport& r, const Start& s, Planted& planted, const std::set<uint64_t>& train) {
  const std::vector<uint64_t>& added = r.added;
  const std::set<uint64_t> found(added.begin(), added.end());
  json m = {{"rollouts", s.ids.size()},         {"added", added.size()},
            {"rule", r.settings["rule"]},       {"guard_held", r.guard.held},
            {"guard_reasons", r.guard.reasons}, {"seconds", r.seconds}};
  std::vector<double> score, harm;
  std::vector<bool> label;
  const std::set<uint64_t>& truth = planted[s.slice];
  for (const triage::EpisodeScore& row : r.episodes) {
    score.push_back(row.score);
    label.push_back(truth.count(row.episode) > 0);
    if (row.performance) harm.push_back(-*row.performance);
  }
  if (!s.slice.empty()) {
    m["all"] = PrecisionRecall(found, truth, nullptr);
    m["train"] = PrecisionRecall(found, truth, &train);
    m["auc"] = RocAuc(score, label);
  }
  json by_slice = json::object();
  for (const auto& [slice, ids] : planted) {
    size_t k = 0;
    for (uint64_t a : added) k += ids.count(a);
    by_slice[slice] = k;
  }
  m["added_by_slice"] = by_slice;
  if (!harm.empty() && !s.slice.empty()) AddPerformance(harm, label, truth.size(), &m);
  return m;
}

// Every start and method: results[start][method].
json RunStarts(const Args& a, const std::vector<Start>& starts, const fs::path& tmp, const fs::path& req,
               const fs::path& record, Planted& planted, const std::set<uint64_t>& train) {
  json results = json::object();
  for (const Start& s : starts) {
    if (s.ids.size() < 2) {
      spdlog::warn("bench: only {} {} rollouts; start skipped", s.ids.size(), s.name);
      continue;
    }
    for (const triage::Method method : a.methods) {
      const bool counterfactual = method == triage::Method::kCounterfactual;
      if (counterfactual && ((a.swaps.empty() && !a.propose_swaps) || s.name != "spurious")) continue;
      const std::string name = NameOf(method);
      triage::TriageOptions o;
      o.model = a.model_dir;
      o.splits = tmp / "splits";
      o.request = req;
      o.out = tmp / (s.name + "_" + name);
      o.method = method;
      o.swaps = counterfactual ? a.swaps : triage::WordSwaps{};
      o.propose_swaps = counterfactual && a.propose_swaps;
      o.rollouts = record;
      o.selection.ids = s.ids;
      results[s.name][name] = JudgeStart(*triage::RunTriage(o), s, planted, train);
    }
  }
  return results;
}

// One training epoch of the base's recipe over the same splits, timed by the trainer, scaled to
// the pool's frames.
double EpochSeconds(const Args& a, const store::Store& store, const fs::path& tmp) {
  policy::TrainOptions t;
  t.splits = tmp / "splits";
  t.out = tmp / "epoch_model";
  t.config = a.model_dir / "config.yaml";
  t.epochs = 1;
  t.threads = a.threads;
  const policy::TrainRecord summary = policy::TrainPolicy(t);
  policy::Checkpoint ck = policy::LoadCheckpoint(a.model_dir);
  const auto datasets = policy::DatasetsOf(ck, store);
  std::vector<uint64_t> pool;
  for (uint64_t ep = 0; ep < store.num_episodes(); ++ep) {
    if (datasets.count(store.episode(ep).dataset)) pool.push_back(ep);
  }
  const double pool_frames = static_cast<double>(policy::EpisodeFrames(store, pool, datasets).size());
  return summary.train_seconds * pool_frames / static_cast<double>(summary.train_frames);
}

void PrintTable(const json& out) {
  std::printf("%-9s %-14s %5s %7s %9s %7s %9s %7s %7s %8s %6s\n", "start", "method", "seeds", "added", "precision",
              "recall", "P(train)", "R(train)", "auc", "perf_auc", "cost");
  for (const auto& [start, by] : out["results"].items()) {
    for (const auto& [method, m] : by.items()) {
      if (!m.contains("all")) {
        std::printf("%-9s %-14s %5d %7d   found by slice: %s%s\n", start.c_str(), method.c_str(),
                    m["rollouts"].get<int>(), m["added"].get<int>(), m["added_by_slice"].dump().c_str(),
                    m["guard_held"].get<bool>() ? " (held)" : "");
        continue;
      }
      std::printf(
          "%-9s %-14s %5d %7d %9.3f %7.3f %9.3f %7.3f %7.3f %8s %5.2fx%s\n", start.c_str(), method.c_str(),
          m["rollouts"].get<int>(), m["added"].get<int>(), m["all"]["precision"].get<double>(),
          m["all"]["recall"].get<double>(), m["train"]["precision"].get<double>(), m["train"]["recall"].get<double>(),
          m["auc"].get<double>(),
          m.contains("performance_auc") ? fmt::format("{:.3f}", m["performance_auc"].get<double>()).c_str() : "-",
          m["cost_ratio"].get<double>(), m["guard_held"].get<bool>() ? " (held)" : "");
    }
  }
  std::printf("recording %zu rollouts %.1f s; one training epoch over the pool %.1f s\n", out["recorded"].get<size_t>(),
              out["record_seconds"].get<double>(), out["epoch_seconds"].get<double>());
}

}  // namespace

int main(int argc, char** argv) try {
  TuneMallocForTensors();  // as vlaf does, so the figures are the ones a vlaf run sees
  spdlog::set_default_logger(spdlog::stderr_color_mt("bench"));  // stdout is the table or the JSON
  if (argc < 3) {
    std::cerr << "usage: bench_rollout_triage STORE MODEL [--json] [--rollouts N] [--method M]... [--swap FROM=TO]... "
                 "[--propose-swaps] [--threads T] [--keep DIR]\n";
    return 2;
  }
  const Args a = ParseArgs(argc, argv);
  policy::SetTorchThreads(a.threads);
  auto store = store::Store::Open(a.store_dir);
  const fs::path tmp =
      a.keep.empty() ? fs::temp_directory_path() / ("vlaf-bench-rollouts-" + std::to_string(::getpid())) : a.keep;
  fs::create_directories(tmp);

  // Splits of a request that selects nothing the starts look for: only its partition matters.
  const fs::path req = tmp / "request.yaml";
  std::ofstream(req) << "name: bench-rollouts\nselect: {dataset: tabletop, instruction: {word: yellow}}\nseed: 0\n";
  const splits::Request request = splits::LoadRequest(req);
  splits::WriteSplits(*store, request, splits::MakeSplits(*store, request, {}), tmp / "splits");
  const splits::SplitsDir sdir = splits::SplitsDir::Open(tmp / "splits");
  std::set<uint64_t> train;
  for (splits::Role r : {splits::kForget, splits::kRetain, splits::kBoundary}) {
    for (uint64_t e : sdir.Ids(splits::kTrain, r)) train.insert(e);
  }
  Planted planted = bench::PlantedSlices(*store);

  // Recording: the test split's closed loop, every episode.
  auto t0 = std::chrono::steady_clock::now();
  policy::EvalOptions e;
  e.model = a.model_dir;
  e.splits = tmp / "splits";
  e.offline = false;
  e.probes = 0;
  e.threads = a.threads;
  e.record = tmp / "rollouts";
  const policy::ClosedLoopReport closed = *policy::EvaluatePolicy(e).closed_loop;
  const double record_seconds = SecondsSince(t0);
  auto rollouts = store::Store::Open(e.record);
  json results = RunStarts(a, Starts(*rollouts, a.n), tmp, req, e.record, planted, train);

  const double epoch_seconds = EpochSeconds(a, *store, tmp);
  for (auto& [start, by] : results.items()) {
    for (auto& [method, m] : by.items()) {
      m["cost_ratio"] = (record_seconds + m["seconds"].get<double>()) / epoch_seconds;
    }
  }
  if (a.keep.empty()) fs::remove_all(tmp);
  const json out = {{"results", results},
                    {"record_seconds", record_seconds},
                    {"epoch_seconds", epoch_seconds},
                    {"recorded", closed.recorded->rollouts},
                    {"closed_loop", vlaf::ToJson(closed)}};
  if (a.as_json) {
    std::cout << out.dump(2) << "\n";
  } else {
    PrintTable(out);
  }
  return 0;
} catch (const std::exception& e) {
  std::cerr << "bench_rollout_triage: " << e.what() << "\n";
  return 1;
}
