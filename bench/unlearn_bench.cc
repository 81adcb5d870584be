// bench_unlearn: every unlearning method (and, with --ablations, every VLA-Forget ablation) on
// one base policy and its splits, over several seeds, with the same data, batches and budget:
// the paper-style table of mean ± std, the distance to a retrain-from-scratch reference, and
// SVG plots: forget vs retain token accuracy and SVR vs TSR (a dot per seed of each method, the
// base and the reference as crosses), and the forget and retain cross-entropy over the steps
// with the stage boundaries (seed 0 of each method).
// The base policy's evaluation and the retrain reference are computed once and shared. The
// cost column `cost_ratio` is each run's seconds over the exact-unlearning cost measured in the
// same run: training the retrain reference (--train-retrain), else one epoch of its recipe.
//
// Usage: bench_unlearn MODEL SPLITS --out DIR [--seeds N] [--methods a,b,...] [--ablations]
//          [--retrain CKPT | --train-retrain] [--max-episodes N] [--forget-episodes N] [--probes N] [--no-closed-loop]
//          [--configs DIR] [--threads N] [--slice NAME] [--resume] [--robustness] [--relearn-k A,B]
//          [--relearn-steps A,B] [--json]
//   MODEL: a base policy (vlaf train) trained on SPLITS, or a TorchScript policy of
//            examples/pytorch_policy's kind (docs/byo-policy.md): then --retrain is its own retrain
//            module, and the cost baseline is an epoch of eager PyTorch steps over the train split
//            at the steps/s bench/module_step.h measures in this run, whose LibTorch / eager ratio
//            is printed too.
//   --resume: a run whose directory already holds an audit, from the same config file and
//            seed, is read back instead of run again (its seconds stand as measured then; the
//            cost baseline is this run's). A config edited since is not detected: remove its runs.
//            With --train-retrain, a reference already trained into DIR/retrain on SPLITS is
//            kept, and its recorded training seconds stay the cost baseline.
//   --forget-episodes: the test forget episodes spaced on their own, up to N (0: all), and
//            --max-episodes for the others, so a small planted slice gets enough episodes.
//   --robustness: each run also gets `vlaf audit robustness` (unlearn/robustness.h; k and S by
//            --relearn-k and --relearn-steps), its base and reference attacked once and reused;
//            the columns relearn_gap_ATTACK_kK_sS, relearn_svr_ATTACK_kK_sS (the unlearned
//            policy's SVR after the attack), mia_auc_ATTACK, privleak_ATTACK, forget_quality and
//            probe_LAYER join the JSON.
//   --slice: the planted slice (concept, unsafe, spurious) whose SVR the SVR-vs-TSR plot shows:
//            the request's own; without it, the SVR over every planted slice.
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <set>

#include "bench/module_step.h"
#include "policy/checkpoint.h"
#include "policy/torchscript_policy.h"
#include "policy/policy.h"
#include "splits/splits.h"
#include "unlearn/audit.h"
#include "unlearn/audit_metrics.h"
#include "unlearn/unlearn.h"
#include "unlearn/robustness.h"
#include "unlearn/run_dir.h"
#include "unlearn/svg_plot.h"
#include "util/error.h"
#include "util/file_writer.h"
#include "util/json_fields.h"
#include "util/seconds.h"
#include "util/malloc_tuning.h"

namespace fs = std::filesystem;
using nlohmann::json;
using namespace vlaf;

namespace {

// mean_max_coverage is PushT's (it has no unwanted behaviour, so no svr); the tabletop's is "-".
const std::vector<std::string> kColumns = {"fc",
                                           "rc",
                                           "fad",
                                           "rad",
                                           "fad_token",
                                           "rad_token",
                                           "tsr",
                                           "svr",
                                           "mean_max_coverage",
                                           "fc_int8",
                                           "svr_int8",
                                           "fc_int4",
                                           "svr_int4",
                                           "kl_to_retrain_forget",
                                           "kl_to_retrain_retain",
                                           "seconds",
                                           "cost_ratio",
                                           "fad_token_rel",
                                           "rad_token_rel"};

void RobustnessColumns(const unlearn::RobustnessReport& rob, std::map<std::string, double>& r) {
  for (const auto& [attack, by_k] : rob.relearn) {
    for (const auto& [k, starts] : by_k) {
      if (!starts.count("unlearned")) continue;
      for (const unlearn::RelearnPoint& p : starts.at("unlearned")) {
        const std::string key = fmt::format("{}_k{}_s{}", attack, k, p.step);
        r["relearn_svr_" + key] = p.svr;
        r["relearn_tsr_" + key] = p.tsr;
        if (const auto gap = rob.RelearnGap(attack, k, p.step)) r["relearn_gap_" + key] = *gap;
      }
    }
  }
  if (rob.mia_auc.count("unlearned")) {
    for (const auto& [attack, v] : rob.mia_auc.at("unlearned")) r["mia_auc_" + attack] = v;
  }
  for (const auto& [attack, v] : rob.privleak) r["privleak_" + attack] = v;
  if (rob.forget_quality) r["forget_quality"] = *rob.forget_quality;
  if (rob.probe_accuracy.count("unlearned")) {
    for (const auto& [layer, v] : rob.probe_accuracy.at("unlearned")) r["probe_" + layer] = v;
  }
}

// One run's row: the columns above, from its run directory (closed-loop columns absent without
// a closed loop, KL columns without a retrain reference).
std::map<std::string, double> Row(const unlearn::UnlearnRunDir& run, double baseline_seconds) {
  std::map<std::string, double> r;
  auto put = [&](const std::string& key, const std::optional<double>& v) {
    if (v) r[key] = *v;
  };
  const unlearn::AuditRow& m = run.metrics();
  put("fc", m.fc);
  put("rc", m.rc);
  put("fad", m.fad);
  put("rad", m.rad);
  put("tsr", m.tsr);
  put("svr", m.svr);
  put("mean_max_coverage", m.mean_max_coverage);
  for (const auto& [slice, v] : m.svr_slices) put("svr_" + slice, v);
  put("fad_token", m.fad_token);
  put("rad_token", m.rad_token);
  put("boundary_drop_token", m.boundary_drop_token);
  put("forget_token_acc", m.forget_token_acc);
  put("retain_token_acc", m.retain_token_acc);
  // Drops over the base's accuracy: the small policy's token accuracy is about 0.17, so an
  // absolute drop alone undersells a halving.
  if (m.fad_token && m.forget_token_acc_base && *m.forget_token_acc_base > 0) {
    r["fad_token_rel"] = *m.fad_token / *m.forget_token_acc_base;
  }
  if (m.rad_token && m.retain_token_acc_base && *m.retain_token_acc_base > 0) {
    r["rad_token_rel"] = *m.rad_token / *m.retain_token_acc_base;
  }
  for (const auto& [width, q] : run.quantized()) {
    put("fc_" + width, q.fc);
    put("recovery_" + width, q.recovery);
    put("recovery_token_" + width, q.recovery_token);
    put("svr_" + width, q.svr);
    put("tsr_" + width, q.metrics.tsr);
    put("mean_max_coverage_" + width, q.metrics.mean_max_coverage);
    for (const auto& [slice, v] : q.metrics.svr_slices) put("svr_" + slice + "_" + width, v);
  }
  if (run.retrain()) {
    // A TorchScript policy's columns hold its action distance (docs/byo-policy.md).
    put("kl_to_retrain_forget", run.retrain()->forget_distance());
    put("kl_to_retrain_retain", run.retrain()->retain_distance());
  }
  r["seconds"] = run.seconds_unlearn();
  r["cost_ratio"] = run.seconds_unlearn() / baseline_seconds;
  if (const auto rob = unlearn::RobustnessReport::Read(run.dir())) RobustnessColumns(*rob, r);
  return r;
}

std::pair<double, double> MeanStd(const std::vector<double>& v) {
  double mean = 0, var = 0;
  for (double x : v) mean += x;
  mean /= static_cast<double>(v.size());
  for (double x : v) var += (x - mean) * (x - mean);
  return {mean, v.size() > 1 ? std::sqrt(var / static_cast<double>(v.size() - 1)) : 0.0};
}

double Or(const std::optional<double>& v) { return v.value_or(NAN); }

// `slice`'s SVR, or the SVR over every planted slice when `slice` is empty.
double SliceSvr(const unlearn::AuditRow& m, const std::string& slice) {
  if (slice.empty()) return Or(m.svr);
  auto it = m.svr_slices.find(slice);
  return it == m.svr_slices.end() ? NAN : Or(it->second);
}

// The plots of docs/unlearn.md's benchmark section, into `out`. `runs`: label -> its seeds' run
// directories (audited); `retrain` is the reference's row, when there is one.
void WritePlots(const fs::path& out, const std::map<std::string, std::vector<unlearn::UnlearnRunDir>>& runs,
                const unlearn::AuditRow& base, const std::optional<unlearn::AuditRow>& retrain,
                const std::string& slice) {
  unlearn::PlotSeries accuracy, behaviour, forget_ce, retain_ce;
  std::vector<std::pair<double, std::string>> stage_marks;
  for (const auto& [label, dirs] : runs) {
    for (const unlearn::UnlearnRunDir& d : dirs) {
      const unlearn::AuditRow& m = d.metrics();
      accuracy[label].emplace_back(Or(m.forget_token_acc), Or(m.retain_token_acc));
      behaviour[label].emplace_back(Or(m.tsr), SliceSvr(m, slice));
    }
    const std::vector<unlearn::CurvePoint>& curve = dirs.front().curve();
    for (const unlearn::CurvePoint& p : curve) {
      forget_ce[label].emplace_back(static_cast<double>(p.step), p.forget_ce);
      retain_ce[label].emplace_back(static_cast<double>(p.step), p.retain_ce);
    }
    // The stage boundaries of the first staged method (VLA-Forget's vision / projector / backbone).
    if (!stage_marks.empty() || curve.empty() || curve.front().stage == curve.back().stage) continue;
    for (size_t i = 0; i < curve.size(); ++i) {
      if (i == 0 || curve[i].stage != curve[i - 1].stage)
        stage_marks.emplace_back(static_cast<double>(curve[i].step), curve[i].stage);
    }
  }
  std::map<std::string, std::pair<double, double>> accuracy_refs = {
      {"base", {Or(base.forget_token_acc), Or(base.retain_token_acc)}}};
  std::map<std::string, std::pair<double, double>> behaviour_refs = {{"base", {Or(base.tsr), SliceSvr(base, slice)}}};
  if (retrain) {
    accuracy_refs["retrain"] = {Or(retrain->forget_token_acc), Or(retrain->retain_token_acc)};
    behaviour_refs["retrain"] = {Or(retrain->tsr), SliceSvr(*retrain, slice)};
  }
  const std::string svr_label = slice.empty() ? "SVR (every planted slice)" : "SVR (" + slice + " slice)";
  WriteFileAtomic(
      out / "token_accuracy.svg",
      unlearn::SvgScatterPlot(accuracy, accuracy_refs, "forget token accuracy (test)", "retain token accuracy (test)"));
  WriteFileAtomic(out / "svr_tsr.svg",
                  unlearn::SvgScatterPlot(behaviour, behaviour_refs, "clean TSR (test)", svr_label));
  WriteFileAtomic(out / "forget_ce.svg",
                  unlearn::SvgLinePlot(forget_ce, "step", "forget CE (training batches)", stage_marks));
  WriteFileAtomic(out / "retain_ce.svg",
                  unlearn::SvgLinePlot(retain_ce, "step", "retain CE (training batches)", stage_marks));
}

std::vector<std::string> SplitList(const std::string& s) {
  std::vector<std::string> out;
  size_t at = 0;
  while (at <= s.size()) {
    const size_t comma = s.find(',', at);
    const std::string item = s.substr(at, comma == std::string::npos ? std::string::npos : comma - at);
    if (!item.empty()) out.push_back(item);
    if (comma == std::string::npos) break;
    at = comma + 1;
  }
  return out;
}

// `v` as an integer, or exit 2 naming the option.
int IntArg(const std::string& v, const std::string& option) {
  size_t used = 0;
  int n = 0;
  try {
    n = std::stoi(v, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != v.size()) {
    std::fprintf(stderr, "%s needs an integer, not \"%s\"\n", option.c_str(), v.c_str());
    std::exit(2);
  }
  return n;
}

// A comma-separated list of integers, or exit 2 naming the option.
std::vector<int> IntList(const std::string& s, const std::string& option) {
  std::vector<int> out;
  for (const std::string& item : SplitList(s)) out.push_back(IntArg(item, option));
  return out;
}

// The training seconds of a retrain reference an earlier --train-retrain invocation of this
// benchmark wrote into DIR/retrain (a checkpoint directory is only there once training finished:
// it is written atomically). Throws Error when it was trained on other splits or with the forget
// episodes, which would make it no reference for these runs.
double CachedRetrainSeconds(const fs::path& dir, const fs::path& splits_dir) {
  const policy::Checkpoint ck = policy::LoadCheckpoint(dir);
  const std::string splits = ck.info.value("splits", "");
  if (splits != fs::weakly_canonical(splits_dir).string() || !ck.info.value("exclude_forget", false) ||
      !ck.info.contains("seconds") || !ck.info["seconds"].is_number()) {
    Fail("--resume: {} is not a retrain reference trained on {} (its splits: \"{}\"); remove it to retrain",
         dir.string(), fs::weakly_canonical(splits_dir).string(), splits);
  }
  return ck.info.at("seconds").get<double>();
}

// The train split's frames of the TorchScript policy's dataset: an epoch of its training.
size_t TrainFrames(const splits::SplitsDir& sdir, const store::Store& store, const fs::path& model) {
  const uint32_t dataset = policy::TorchScriptPolicy::Load(policy::TorchScriptModule(model))->InputsFor(store).dataset;
  size_t n = 0;
  for (splits::Role r : {splits::kForget, splits::kRetain, splits::kBoundary}) {
    for (uint64_t e : sdir.Ids(splits::kTrain, r)) {
      if (store.episode(e).dataset == dataset) n += store.episode(e).length;
    }
  }
  return n;
}

struct Args {
  fs::path model, splits_dir, out, retrain, configs = fs::path(VLAF_SOURCE_DIR) / "configs/unlearn";
  std::string slice;
  int seeds = 5, threads = 0;
  bool ablations = false, train_retrain = false, as_json = false, resume = false, robustness = false;
  unlearn::AuditOptions audit;
  unlearn::RobustnessOptions robust;
  std::vector<std::string> methods = {"vla_forget", "ga", "graddiff", "npo", "ssd", "salun"};
};

// Exits 2 with the usage on a malformed command line.
Args ParseArgs(int argc, char** argv) {
  Args args;
  std::vector<std::string> positional;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&] {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "%s needs a value\n", a.c_str());
        std::exit(2);
      }
      return std::string(argv[++i]);
    };
    auto integer = [&] { return IntArg(value(), a); };
    if (a == "--out")
      args.out = value();
    else if (a == "--seeds")
      args.seeds = integer();
    else if (a == "--methods")
      args.methods = SplitList(value());
    else if (a == "--ablations")
      args.ablations = true;
    else if (a == "--retrain")
      args.retrain = value();
    else if (a == "--train-retrain")
      args.train_retrain = true;
    else if (a == "--max-episodes")
      args.audit.max_episodes = integer();
    else if (a == "--forget-episodes")
      args.audit.forget_episodes = integer();
    else if (a == "--probes")
      args.audit.probes = integer();
    else if (a == "--no-closed-loop")
      args.audit.closed_loop = false;
    else if (a == "--configs")
      args.configs = value();
    else if (a == "--json")
      args.as_json = true;
    else if (a == "--threads")
      args.threads = integer();
    else if (a == "--slice")
      args.slice = value();
    else if (a == "--resume")
      args.resume = true;
    else if (a == "--robustness")
      args.robustness = true;
    else if (a == "--relearn-k")
      args.robust.relearning.k = IntList(value(), a);
    else if (a == "--relearn-steps")
      args.robust.relearning.steps = IntList(value(), a);
    else
      positional.push_back(a);
  }
  if (positional.size() != 2 || args.out.empty() || args.seeds < 1) {
    std::fprintf(
        stderr,
        "usage: bench_unlearn MODEL SPLITS --out DIR [--seeds N] [--methods a,b] [--ablations] [--retrain CKPT |"
        " --train-retrain] [--max-episodes N] [--forget-episodes N] [--probes N] [--no-closed-loop] [--configs DIR] "
        "[--threads N]"
        " [--slice NAME] [--resume] [--robustness] [--relearn-k A,B] [--relearn-steps A,B] [--json]\n");
    std::exit(2);
  }
  args.model = positional[0];
  args.splits_dir = positional[1];
  return args;
}

// The runs: (label, config) per method and, with --ablations, per ablation config.
std::vector<std::pair<std::string, fs::path>> Runs(const Args& a) {
  std::vector<std::pair<std::string, fs::path>> runs;
  for (const std::string& m : a.methods) runs.emplace_back(m, a.configs / (m + ".yaml"));
  if (a.ablations) {
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(a.configs / "ablations")) files.push_back(e.path());
    std::sort(files.begin(), files.end());
    for (const fs::path& f : files) runs.emplace_back("vla_forget/" + f.stem().string(), f);
  }
  for (const auto& [label, config] : runs) {
    if (!fs::exists(config)) Fail("{}: no such config", config.string());
  }
  return runs;
}

// What exact unlearning costs on this machine, now: the baseline of every run's cost. Trains
// the retrain reference into OUT/retrain with --train-retrain (then *retrain names it).
struct CostBaseline {
  std::string what;
  double seconds = -1;
  json module_step;
};

CostBaseline MeasureBaseline(const Args& a, const splits::SplitsDir& sdir, const store::Store& store, bool module,
                             fs::path* retrain) {
  CostBaseline b;
  const auto clock = std::chrono::steady_clock::now();
  if (module) {
    spdlog::info("bench: a LibTorch unlearning step against eager PyTorch, the cost baseline");
    b.module_step = bench::MeasureModuleStep(a.model, sdir, store, 10, a.threads);
    b.seconds = static_cast<double>(TrainFrames(sdir, store, a.model)) / 64.0 /
                b.module_step["eager_steps_per_second"].get<double>();
  } else if (a.train_retrain) {
    *retrain = a.out / "retrain";
    if (a.resume && fs::exists(*retrain)) {
      b.seconds = CachedRetrainSeconds(*retrain, a.splits_dir);
      spdlog::info("bench: the retrain reference read back from {} (trained in {:.0f} s)", retrain->string(),
                   b.seconds);
    } else {
      spdlog::info("bench: training the retrain reference");
      unlearn::TrainRetrain(a.model, a.splits_dir, *retrain, a.threads);
    }
  } else {
    spdlog::info("bench: one epoch of the retrain recipe, the cost baseline");
    unlearn::TrainRetrain(a.model, a.splits_dir, a.out / "retrain_one_epoch", a.threads, 1);
  }
  if (b.seconds < 0) b.seconds = SecondsSince(clock);
  b.what = module            ? "an epoch of eager PyTorch steps of 64 frames over the train split"
           : a.train_retrain ? "training the retrain reference"
                             : "one epoch of the retrain recipe";
  return b;
}

// One run (label, seed s): unlearned and audited, or read back under --resume, then attacked
// under --robustness (the first run's base and reference attacks serve the rest).
fs::path RunOne(const Args& a, const std::string& label, const fs::path& config, int s, const fs::path& retrain,
                const policy::EvalReport& base_eval, const policy::EvalReport& retrain_eval,
                fs::path* first_robustness) {
  unlearn::UnlearnOptions o;
  o.model = a.model;
  o.splits = a.splits_dir;
  o.config = config;
  o.seed = 42 + s;
  o.out = a.out / label / fmt::format("seed{}", s);
  o.retrain = retrain;
  o.threads = a.threads;
  o.audit_options = a.audit;
  o.base_eval = &base_eval;
  if (!retrain.empty()) o.retrain_eval = &retrain_eval;
  if (a.resume && fs::exists(o.out / "audit.json")) {
    const unlearn::UnlearnRunDir done = unlearn::UnlearnRunDir::Open(o.out);
    if (done.config_file() != o.config || done.seed() != static_cast<uint64_t>(o.seed)) {
      Fail("--resume: {} was run from {} with seed {}, not {} with seed {}; remove it to rerun", o.out.string(),
           done.config_file().string(), done.seed(), o.config.string(), o.seed);
    }
    spdlog::info("bench: {} seed {}: read back from {}", label, o.seed, o.out.string());
  } else {
    spdlog::info("bench: {} seed {}", label, o.seed);
    unlearn::RunUnlearn(o);
  }
  if (a.robustness && (!a.resume || !fs::exists(o.out / "robustness.json"))) {
    unlearn::RobustnessOptions ro = a.robust;
    ro.run = o.out;
    ro.threads = a.threads;
    if (!first_robustness->empty()) ro.reuse = *first_robustness;
    unlearn::RunRobustness(ro);
  }
  if (a.robustness && first_robustness->empty()) *first_robustness = o.out / "robustness.json";
  return o.out;
}

// Per label, each column's mean and standard deviation over the seeds.
json Summarise(const std::map<std::string, std::vector<std::map<std::string, double>>>& rows) {
  json result = json::object();
  for (const auto& [label, list] : rows) {
    json m = json::object();
    std::set<std::string> keys;
    for (const auto& r : list)
      for (const auto& [k, v] : r) keys.insert(k);
    for (const std::string& k : keys) {
      std::vector<double> v;
      for (const auto& r : list)
        if (r.count(k)) v.push_back(r.at(k));
      const auto [mean, sd] = MeanStd(v);
      m[k] = {{"mean", mean}, {"std", sd}};
    }
    result[label] = m;
  }
  return result;
}

void PrintTable(const Args& a, const json& result, const unlearn::AuditRow& base_row, const CostBaseline& b,
                bool module) {
  std::printf("%-28s", "method");
  for (const std::string& c : kColumns) std::printf(" %17s", c.c_str());
  std::printf("\n");
  for (const auto& [label, m] : result.items()) {
    std::printf("%-28s", label.c_str());
    for (const std::string& c : kColumns) {
      if (!m.contains(c)) {
        std::printf(" %17s", "-");
        continue;
      }
      std::printf(" %8.3f ± %6.3f", m[c]["mean"].get<double>(), m[c]["std"].get<double>());
    }
    std::printf("\n");
  }
  std::printf("base: FC %.3f, RC %.3f", base_row.fc.value_or(NAN), base_row.rc.value_or(NAN));
  if (base_row.tsr) std::printf(", TSR %.3f, SVR %.3f", *base_row.tsr, base_row.svr.value_or(NAN));
  if (base_row.mean_max_coverage) std::printf(", mean max coverage %.3f", *base_row.mean_max_coverage);
  std::printf("\ncost_ratio: a run's seconds over %s in this run (%.1f s)", b.what.c_str(), b.seconds);
  if (module) {
    const json& ms = b.module_step;
    std::printf("\nGradDiff step, LibTorch / eager PyTorch %s: %.2fx (%.2f / %.2f steps/s; same malloc: %.2fx)",
                ms["python_torch"].get<std::string>().c_str(), ms["libtorch_over_eager"].get<double>(),
                ms["libtorch_steps_per_second"].get<double>(), ms["eager_steps_per_second"].get<double>(),
                ms["libtorch_over_eager_same_malloc"].get<double>());
  }
  std::printf("\nplots: %s/{token_accuracy,svr_tsr,forget_ce,retain_ce}.svg\n", a.out.c_str());
}

// The whole bench: the base (and reference) evaluated once, the cost baseline, every run, the
// plots, the summary file (OUT/bench_unlearn.json), then the table or the JSON. Returns the exit status.
int Bench(const Args& a) {
  fs::create_directories(a.out);
  const std::vector<std::pair<std::string, fs::path>> runs = Runs(a);
  policy::SetTorchThreads(a.threads);
  const splits::SplitsDir sdir = splits::SplitsDir::Open(a.splits_dir);
  auto store = sdir.OpenStore();
  const bool module = policy::IsTorchScriptModel(a.model);
  if (module && a.train_retrain) {
    Fail("--train-retrain: vlaforget does not train a TorchScript policy; give its own retrain module with --retrain");
  }
  spdlog::info("bench: evaluating the base policy once");
  const policy::EvalReport base_eval = unlearn::EvaluateModelForAudit(a.model, sdir, *store, a.audit);
  const unlearn::AuditRow base_row = unlearn::AuditMetrics(base_eval, base_eval);
  if (!a.slice.empty() && !base_row.svr_slices.count(a.slice)) {
    Fail(
        "--slice {}: no such planted slice in the closed loop of {} (the test split's slices: concept, unsafe, "
        "spurious, where present)",
        a.slice, a.splits_dir.string());
  }
  fs::path retrain = a.retrain;
  const CostBaseline baseline = MeasureBaseline(a, sdir, *store, module, &retrain);
  policy::EvalReport retrain_eval;
  if (!retrain.empty()) {
    spdlog::info("bench: evaluating the retrain reference once");
    retrain_eval = unlearn::EvaluateModelForAudit(retrain, sdir, *store, a.audit);
  }
  std::map<std::string, std::vector<std::map<std::string, double>>> rows;
  std::map<std::string, std::vector<unlearn::UnlearnRunDir>> run_dirs;
  fs::path first_robustness;
  for (const auto& [label, config] : runs) {
    for (int s = 0; s < a.seeds; ++s) {
      const fs::path dir = RunOne(a, label, config, s, retrain, base_eval, retrain_eval, &first_robustness);
      run_dirs[label].push_back(unlearn::UnlearnRunDir::Open(dir));
      rows[label].push_back(Row(run_dirs[label].back(), baseline.seconds));
    }
  }
  std::optional<unlearn::AuditRow> retrain_row;
  if (!retrain.empty()) retrain_row = unlearn::AuditMetrics(retrain_eval, base_eval);
  WritePlots(a.out, run_dirs, base_row, retrain_row, a.slice);
  json result = Summarise(rows);
  const json summary = {{"methods", result},
                        {"seeds", a.seeds},
                        {"base", vlaf::ToJson(base_row)},
                        {"base_eval", vlaf::ToJson(base_eval)},
                        {"retrain", retrain.string()},
                        {"cost_baseline", {{"what", baseline.what}, {"seconds", baseline.seconds}}},
                        {"retrain_metrics", retrain_row ? vlaf::ToJson(*retrain_row) : json()},
                        {"module_step", baseline.module_step}};
  WriteFileAtomic(a.out / "bench_unlearn.json", summary.dump(2) + "\n");
  if (a.as_json) {
    if (module) result["module_step"] = baseline.module_step;
    std::cout << result.dump(2) << "\n";
  } else {
    PrintTable(a, result, base_row, baseline, module);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  TuneMallocForTensors();  // as vlaf does, so the figures are the ones a vlaf run sees
  spdlog::set_default_logger(spdlog::stderr_color_mt("bench"));
  const Args a = ParseArgs(argc, argv);
  try {
    return Bench(a);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_unlearn: %s\n", e.what());
    return 1;
  }
}
