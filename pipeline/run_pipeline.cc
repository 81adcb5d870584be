#include <spdlog/spdlog.h>

#include <chrono>
#include <fstream>
#include <functional>

#include "index/index.h"
#include "ingest/ingest.h"
#include "pipeline/pipeline.h"
#include "pipeline/pipeline_config.h"
#include "pipeline/run_report.h"
#include "pipeline/stage_record.h"
#include "policy/config.h"
#include "policy/policy.h"
#include "sim/tabletop.h"
#include "splits/request.h"
#include "splits/splits.h"
#include "store/store.h"
#include "triage/triage.h"
#include "unlearn/audit_metrics.h"
#include "unlearn/robustness.h"
#include "unlearn/run_dir.h"
#include "unlearn/unlearn.h"
#include "unlearn/unlearn_config.h"
#include "util/atomic_dir.h"
#include "util/error.h"
#include "util/file_writer.h"
#include "util/hash.h"
#include "util/json_field.h"
#include "util/json_fields.h"
#include "util/seconds.h"

namespace vlaf::pipeline {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Copies the shipped checkpoint `shipped` to `out` when it was trained on the data the run's
// splits give it, and says so; otherwise says that it trains instead. False when `shipped` is
// empty or does not match.
bool UseShipped(const fs::path& shipped, const fs::path& splits_dir, const fs::path& out) {
  if (shipped.empty()) return false;
  const splits::SplitsDir sdir = splits::SplitsDir::Open(splits_dir);
  auto store = sdir.OpenStore();
  if (!policy::TrainedOn(shipped, *store, sdir)) {
    spdlog::warn("{} was not trained on this run's training data: training instead (the slow path)", shipped.string());
    return false;
  }
  spdlog::info("{} was trained on this run's training data: using it", shipped.string());
  policy::CopyCheckpoint(shipped, out);
  return true;
}

// A TorchScript policy into `out` as module.pt and adapter.yaml (`adapter`, or the one beside the
// module), replacing `out` atomically. The run's stages then read it as any model directory.
void CopyModule(const fs::path& model, const fs::path& adapter, const fs::path& out) {
  const fs::path module = policy::TorchScriptModule(model);
  const fs::path yaml = adapter.empty() ? module.parent_path() / "adapter.yaml" : adapter;
  if (!fs::is_regular_file(yaml)) Fail("{}: no adapter.yaml beside the module, and none given", module.string());
  AtomicDir dir(out);
  fs::copy_file(module, dir.path() / "module.pt");
  fs::copy_file(yaml, dir.path() / "adapter.yaml");
  dir.Commit();
}

// Runs stages in order, skipping the finished ones.
class Runner {
 public:
  Runner(fs::path run, std::vector<std::string> force) : run_(std::move(run)), force_(std::move(force)) {}

  // Runs `body` (which returns the stage's summary) unless the stage is finished with this
  // fingerprint, was not forced and nothing before it ran. Returns the stage's fingerprint.
  std::string Stage(const std::string& name, Fingerprint fp, const std::vector<std::string>& outputs,
                    const std::function<json()>& body) {
    fp.Add(name);
    for (const std::string& f : fingerprints_) fp.Add(f);
    const std::string hex = fp.Hex();
    const bool forced =
        std::find(force_.begin(), force_.end(), name) != force_.end() ||
        (name.rfind("unlearn/", 0) == 0 && std::find(force_.begin(), force_.end(), "unlearn") != force_.end());
    StageRecord record;
    if (!forced && !upstream_ran_ && IsFinished(run_, name, hex, &record)) {
      spdlog::info("== {}: unchanged, skipped", name);
      stages_.push_back({name, "skipped", record.seconds});
      return hex;
    }
    spdlog::info("== {}", name);
    RemoveRecord(run_, name);
    const auto start = std::chrono::steady_clock::now();
    json summary;
    try {
      summary = body();
    } catch (const Error& e) {
      Fail("stage {}: {}", name, e.what());
    }
    record = {name, hex, outputs, SecondsSince(start), summary};
    WriteRecord(run_, record);
    upstream_ran_ = true;
    stages_.push_back({name, "ran", record.seconds});
    return hex;
  }

  // Later stages depend on `fingerprint` (a stage they read the outputs of).
  void DependOn(const std::string& fingerprint) { fingerprints_.push_back(fingerprint); }
  // Whether a stage ran in this invocation (so every later stage must run too).
  bool upstream_ran() const { return upstream_ran_; }
  void set_upstream_ran(bool ran) { upstream_ran_ = ran; }
  const std::vector<StageRun>& stages() const { return stages_; }

 private:
  fs::path run_;
  std::vector<std::string> force_;
  std::vector<std::string> fingerprints_;
  bool upstream_ran_ = false;
  std::vector<StageRun> stages_;
};

json Ingest(const PipelineConfig& c, const fs::path& run) {
  ingest::IngestJob job;
  job.out = run / "store";
  for (const Source& s : c.sources) {
    ingest::Source src;
    if (s.kind == "lerobot") {
      src.format = ingest::Source::Format::kLerobot;
      src.lerobot.dir = s.path;
      src.lerobot.name = s.name;
      src.lerobot.cameras = s.cameras;
      src.lerobot.instruction = s.instruction;
    } else if (s.kind == "synth") {
      sim::TabletopOptions opt = s.path.empty() ? sim::TabletopOptions{} : sim::LoadTabletopOptions(s.path);
      opt.episodes = s.episodes;
      opt.seed = s.seed;
      src.rlds.dir = sim::GenerateTabletop(run / "tabletop", opt).dataset_dir;
    } else {
      src.rlds.dir = s.path;
    }
    job.sources.push_back(std::move(src));
  }
  json sources = json::array();
  for (const ingest::IngestSummary& sum : ingest::IngestSources(job)) {
    sources.push_back({{"dataset", sum.dataset}, {"episodes", sum.episodes}, {"frames", sum.frames}});
  }
  return {{"datasets", sources}};
}

unlearn::AuditOptions AuditOf(const PipelineConfig& c) {
  unlearn::AuditOptions a;
  a.closed_loop = c.closed_loop;
  a.max_episodes = c.max_episodes;
  a.forget_episodes = c.forget_episodes;
  a.probes = c.probes;
  a.bits = c.bits;
  a.traces = c.traces;
  return a;
}

json AuditJson(const unlearn::AuditOptions& a) {
  return {{"closed_loop", a.closed_loop},
          {"max_episodes", a.max_episodes},
          {"forget_episodes", a.forget_episodes},
          {"probes", a.probes},
          {"bits", a.bits},
          {"traces", a.traces}};
}

}  // namespace

json RunSummary::ToJson() const {
  json stage_list = json::array();
  for (const StageRun& s : stages)
    stage_list.push_back({{"stage", s.stage}, {"status", s.status}, {"seconds", s.seconds}});
  json method_rows = json::object();
  for (const auto& [m, row] : methods) method_rows[m] = vlaf::ToJson(row);
  return {{"run", run.string()},
          {"report", report.string()},
          {"stages", stage_list},
          {"methods", method_rows},
          {"base", vlaf::ToJson(base)}};
}

namespace {

// One invocation of a pipeline: each stage is a method, run in the order RunPipeline calls them;
// later stages read what earlier ones decided (the splits unlearning uses, the reference).
class PipelineRun {
 public:
  PipelineRun(PipelineConfig c, fs::path run, std::vector<std::string> force)
      : c_(std::move(c)),
        run_(std::move(run)),
        r_(run_, std::move(force)),
        store_dir_(run_ / "store"),
        splits_used_(run_ / "splits"),
        model_config_(c_.model_torchscript.empty() ? policy::LoadPolicyConfig(c_.model_config)
                                                   : policy::PolicyConfig{}),
        audit_(AuditOf(c_)) {}

  void IngestStage() {
    Fingerprint fp;
    for (const Source& s : c_.sources) {
      fp.Add(s.kind).Add(json{{"episodes", s.episodes},
                              {"seed", s.seed},
                              {"name", s.name},
                              {"cameras", s.cameras},
                              {"instruction", s.instruction}});
      if (!s.path.empty()) fp.AddPath(s.path);
    }
    std::vector<std::string> outputs = {"store"};
    if (std::any_of(c_.sources.begin(), c_.sources.end(), [](const Source& s) { return s.kind == "synth"; })) {
      outputs.push_back("tabletop");
    }
    r_.DependOn(r_.Stage("ingest", fp, outputs, [&] { return Ingest(c_, run_); }));
  }

  void IndexStage() {
    const index::EmbedOptions embed;
    const std::string out = index::IndexDirFor(store_dir_).filename().string();
    r_.DependOn(
        r_.Stage("index", Fingerprint().Add(json(embed.visual_dim)).Add(json(embed.instruction_dim)), {out}, [&] {
          auto store = store::Store::Open(store_dir_);
          index::EmbedStore(*store, index::IndexDirFor(store_dir_), embed);
          return json{{"indexes", index::BuildIndexes(index::IndexDirFor(store_dir_)).size()}};
        }));
  }

  void SplitsStage() {
    Fingerprint fp = Fingerprint().AddPath(c_.request);
    if (!c_.partition_request.empty()) fp.AddPath(c_.partition_request);
    r_.DependOn(r_.Stage("splits", fp, {"splits", "splits_report.html"}, [&] {
      auto store = store::Store::Open(store_dir_);
      const splits::Request request = splits::LoadRequest(c_.request);
      splits::MakeOptions options;
      if (!c_.partition_request.empty()) {
        const splits::Request base = splits::LoadRequest(c_.partition_request);
        options.partition = splits::MakeSplits(*store, base, {}).split;
        options.partition_from = "request " + c_.partition_request.string();
      }
      splits::WriteSplits(*store, request, splits::MakeSplits(*store, request, options), run_ / "splits");
      const splits::SplitsDir made = splits::SplitsDir::Open(run_ / "splits");
      splits::WriteReport(made, *store, run_ / "splits_report.html", {});
      return splits::SplitStats(made, *store);
    }));
  }

  void TrainStage() {
    if (!c_.model_torchscript.empty()) {
      Fingerprint fp = Fingerprint().AddPath(policy::TorchScriptModule(c_.model_torchscript));
      if (!c_.model_adapter.empty()) fp.AddPath(c_.model_adapter);
      r_.DependOn(r_.Stage("train", fp, {"model"}, [&] {
        CopyModule(c_.model_torchscript, c_.model_adapter, run_ / "model");
        return json{{"torchscript", c_.model_torchscript.string()}};
      }));
      return;
    }
    const json settings = {{"config", policy::ToJson(model_config_)},
                           {"epochs", c_.epochs},
                           {"max_steps", c_.max_steps},
                           {"datasets", c_.train_datasets},
                           {"threads", c_.threads}};
    // A stage counts as finished only while all its outputs exist: model_epochs/ only with snapshots.
    const std::vector<std::string> outputs =
        c_.snapshots ? std::vector<std::string>{"model", "model_epochs"} : std::vector<std::string>{"model"};
    r_.DependOn(r_.Stage("train", Fingerprint().Add(settings).Add(c_.model_shipped.string()), outputs, [&] {
      if (UseShipped(c_.model_shipped, run_ / "splits", run_ / "model"))
        return json{{"shipped", c_.model_shipped.string()}};
      policy::TrainOptions t;
      t.splits = run_ / "splits";
      t.out = run_ / "model";
      t.config = c_.model_config;
      t.epochs = c_.epochs;
      t.max_steps = c_.max_steps;
      t.datasets = c_.train_datasets;
      t.threads = c_.threads;
      if (c_.snapshots) t.snapshots = run_ / "model_epochs";
      return vlaf::ToJson(policy::TrainPolicy(t));
    }));
  }

  // A triage for inspection feeds only the report: when it runs, the stages between it and the
  // report need not.
  void TriageStage() {
    if (!c_.triage) return;
    const bool ran_before = r_.upstream_ran();
    const triage::TriageOptions& o = c_.triage_options;
    const triage::TriageOptions as_run = triage::WithMethodDefaults(o);
    // Every setting that changes the slice is in the fingerprint, defaults included, so a run
    // made under an older default is redone.
    const Fingerprint fp = Fingerprint()
                               .AddPath(c_.request)
                               .Add(json{NameOf(o.method),
                                         o.swaps,
                                         o.propose_swaps,
                                         NameOf(o.gradients.target),
                                         o.gradients.frames,
                                         o.gradients.rank,
                                         NameOf(o.gradients.projection),
                                         NameOf(o.similarity),
                                         *as_run.damping,
                                         NameOf(o.layer_groups),
                                         o.center,
                                         NameOf(*as_run.join.rule),
                                         o.join.quantile,
                                         o.join.fdr,
                                         o.join.posterior,
                                         o.join.spread,
                                         o.rounds,
                                         o.max_round_growth,
                                         o.budget,
                                         o.guard.max_growth,
                                         o.guard.min_auc,
                                         o.guard.accept_expansion})
                               .Add(json{c_.triage_from_rollouts, o.selection.outcome, o.selection.violation,
                                         o.selection.ids, o.guard.max_share});
    if (c_.triage_from_rollouts) RolloutsStage();
    const std::string triage_fp = r_.Stage("triage", fp, {"triage"}, [&] {
      triage::TriageOptions t = o;
      t.model = run_ / "model";
      t.splits = run_ / "splits";
      t.request = c_.request;
      t.out = run_ / "triage";
      if (c_.triage_from_rollouts) t.rollouts = run_ / "rollouts";
      json s = ToJson(*triage::RunTriage(t));
      s.erase("episodes");
      if (!s["refined_splits"].get<bool>()) {
        if (c_.unlearn_refined)
          Fail("{}: triage found no demonstration behind the rollouts; nothing to unlearn", t.out.string());
        return s;
      }
      auto store = store::Store::Open(store_dir_);
      splits::WriteReport(splits::SplitsDir::Open(t.out / "splits"), *store, t.out / "splits_report.html", {});
      return s;
    });
    if (c_.unlearn_refined) {
      r_.DependOn(triage_fp);
      splits_used_ = run_ / "triage/splits";
    } else {
      inspection_ran_ = r_.upstream_ran() && !ran_before;
      r_.set_upstream_ran(ran_before);
    }
  }

  // The base's closed-loop test episodes recorded as a rollout store, for triage to seed from.
  // Triage depends on it through the upstream flag: a re-recorded set re-runs triage.
  void RolloutsStage() {
    r_.Stage("rollouts", Fingerprint().Add("test split, every episode, no probes"), {"rollouts"}, [&] {
      policy::EvalOptions e;
      e.model = run_ / "model";
      e.splits = run_ / "splits";
      e.offline = false;
      e.probes = 0;
      e.threads = c_.threads;
      e.record = run_ / "rollouts";
      const policy::ClosedLoopReport closed = *policy::EvaluatePolicy(e).closed_loop;
      return json{{"rollouts", closed.recorded->rollouts}, {"tsr", closed.tabletop.tsr}, {"svr", closed.tabletop.svr}};
    });
  }

  void RetrainStage() {
    if (!c_.retrain) return;
    // The reference keeps its epoch by the pipeline's model config's rule, which may be newer
    // than a shipped base's.
    const int select = model_config_.select_episodes;
    const Fingerprint fp =
        Fingerprint().Add(splits_used_.string()).Add(c_.retrain_shipped.string()).Add(std::to_string(select));
    r_.DependOn(r_.Stage("retrain", fp, {"retrain"}, [&] {
      if (!c_.model_torchscript.empty()) {
        CopyModule(c_.retrain_shipped, {}, run_ / "retrain");
        return json{{"torchscript", c_.retrain_shipped.string()}};
      }
      if (splits_used_ == run_ / "splits" && UseShipped(c_.retrain_shipped, splits_used_, run_ / "retrain")) {
        return json{{"shipped", c_.retrain_shipped.string()}};
      }
      return vlaf::ToJson(unlearn::TrainRetrain(run_ / "model", splits_used_, run_ / "retrain", c_.threads, 0, select));
    }));
    retrain_dir_ = run_ / "retrain";
  }

  void BaseEvalStage() {
    r_.DependOn(
        r_.Stage("base_eval", Fingerprint().Add(AuditJson(audit_)).Add(splits_used_.string()), {"base_eval"}, [&] {
          const splits::SplitsDir sdir = splits::SplitsDir::Open(splits_used_);
          auto store = sdir.OpenStore();
          AtomicDir out(run_ / "base_eval");
          const bool traces = audit_.traces > 0 && c_.model_torchscript.empty();
          const policy::EvalReport ev = unlearn::EvaluateModelForAudit(run_ / "model", sdir, *store, audit_,
                                                                       traces ? out.path() / "traces" : fs::path());
          WriteFileAtomic(out.path() / "eval.json", vlaf::ToJson(ev).dump(2) + "\n");
          if (!retrain_dir_.empty()) {
            const policy::EvalReport rev = unlearn::EvaluateModelForAudit(retrain_dir_, sdir, *store, audit_);
            WriteFileAtomic(out.path() / "retrain_eval.json", vlaf::ToJson(rev).dump(2) + "\n");
          }
          out.Commit();
          return vlaf::ToJson(unlearn::AuditMetrics(ev, ev));
        }));
    base_eval_ = ReadJsonFileAs<policy::EvalReport>(run_ / "base_eval/eval.json");
    if (!retrain_dir_.empty()) retrain_eval_ = ReadJsonFileAs<policy::EvalReport>(run_ / "base_eval/retrain_eval.json");
  }

  // The methods are independent of each other: each depends on the stages before them only.
  void UnlearnStages() {
    const bool ran_before = r_.upstream_ran();
    bool any_ran = ran_before;
    std::vector<std::string> fps;
    for (const PipelineConfig::Method& method : c_.methods) {
      const json resolved = unlearn::ToJson(unlearn::LoadUnlearnConfig(method.config));
      const std::string name = "unlearn/" + method.name;
      r_.set_upstream_ran(ran_before);
      const json robustness = c_.robustness ? unlearn::RobustnessSettings(c_.robustness_options) : json();
      fps.push_back(r_.Stage(name, Fingerprint().Add(resolved).Add(retrain_dir_.string()).Add(robustness), {name}, [&] {
        unlearn::UnlearnOptions u;
        u.model = run_ / "model";
        u.splits = splits_used_;
        u.config = method.config;
        u.out = run_ / name;
        u.retrain = retrain_dir_;
        u.audit_options = audit_;
        u.base_eval = &base_eval_;
        if (!retrain_dir_.empty()) u.retrain_eval = &retrain_eval_;
        u.threads = c_.threads;
        const unlearn::UnlearnSummary s = unlearn::RunUnlearn(u);
        json record = {
            {"metrics", s.metrics ? vlaf::ToJson(*s.metrics) : json()}, {"steps", s.steps}, {"seconds", s.seconds}};
        if (c_.robustness) record["robustness"] = Robustness(u.out, c_.methods.front().name);
        return record;
      }));
      any_ran = any_ran || r_.upstream_ran();
      methods_[method.name] = unlearn::UnlearnRunDir::Open(run_ / name).metrics();
    }
    r_.set_upstream_ran(any_ran || inspection_ran_);
    for (const std::string& fp : fps) r_.DependOn(fp);
  }

  // The robustness audit of one method's run; the base's and the reference's attacks are the
  // first method's, reused when it has them with the same settings.
  json Robustness(const fs::path& out, const std::string& first_method) {
    unlearn::RobustnessOptions o = c_.robustness_options;
    o.run = out;
    o.threads = c_.threads;
    const fs::path first = run_ / "unlearn" / first_method / "robustness.json";
    if (out != run_ / "unlearn" / first_method && fs::exists(first)) o.reuse = first;
    const json r = unlearn::RunRobustness(o);
    return {{"relearn_gap", r.value("relearn_gap", json::object())}, {"seconds", r["seconds"]}};
  }

  RunSummary ReportStage() {
    r_.Stage("report", Fingerprint(), {"report.html"}, [&] {
      WriteRunReport(run_, c_);
      return json::object();
    });
    return {run_, run_ / "report.html", r_.stages(), unlearn::AuditMetrics(base_eval_, base_eval_).WithoutDrops(),
            methods_};
  }

 private:
  const PipelineConfig c_;
  const fs::path run_;
  Runner r_;
  const fs::path store_dir_;
  fs::path splits_used_;  // the request's splits, or triage's refined ones
  fs::path retrain_dir_;  // empty without the retrain stage
  const policy::PolicyConfig model_config_;
  const unlearn::AuditOptions audit_;
  bool inspection_ran_ = false;
  policy::EvalReport base_eval_, retrain_eval_;
  std::map<std::string, unlearn::AuditRow> methods_;
};

}  // namespace

RunSummary RunPipeline(const RunOptions& o) {
  PipelineConfig c = LoadPipelineConfig(o.pipeline);
  const fs::path run = o.out.empty() ? fs::path("out") / c.name : o.out;
  fs::create_directories(run);
  WriteFileAtomic(run / "pipeline.yaml", [&] {
    std::ifstream in(o.pipeline);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }());
  spdlog::info("run {} ({}) in {}", c.name, o.pipeline.string(), run.string());
  policy::SetTorchThreads(c.threads);
  PipelineRun p(std::move(c), run, o.force);
  p.IngestStage();
  p.IndexStage();
  p.SplitsStage();
  p.TrainStage();
  p.TriageStage();
  p.RetrainStage();
  p.BaseEvalStage();
  p.UnlearnStages();
  return p.ReportStage();
}

}  // namespace vlaf::pipeline
