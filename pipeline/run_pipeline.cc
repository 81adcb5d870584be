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
#include "unlearn/run_dir.h"
#include "unlearn/unlearn.h"
#include "unlearn/unlearn_config.h"
#include "util/atomic_dir.h"
#include "util/error.h"
#include "util/file_writer.h"
#include "util/hash.h"
#include "util/json_field.h"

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
    const bool forced = std::find(force_.begin(), force_.end(), name) != force_.end() ||
                        (name.rfind("unlearn/", 0) == 0 &&
                         std::find(force_.begin(), force_.end(), "unlearn") != force_.end());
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
    record = {name, hex, outputs, std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(),
              summary};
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
  json sources = json::array();
  for (const Source& s : c.sources) {
    if (s.kind != "synth") continue;
    sim::TabletopOptions opt = s.path.empty() ? sim::TabletopOptions{} : sim::LoadTabletopOptions(s.path);
    opt.episodes = s.episodes;
    opt.seed = s.seed;
    sim::GenerateTabletop(run / "tabletop", opt);
  }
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
    } else {
      src.rlds.dir = s.kind == "synth" ? run / "tabletop/tabletop/1.0.0" : s.path;
    }
    job.sources.push_back(std::move(src));
  }
  for (const ingest::IngestSummary& sum : ingest::IngestSources(job)) {
    sources.push_back({{"dataset", sum.dataset}, {"episodes", sum.episodes}, {"frames", sum.frames}});
  }
  return {{"datasets", sources}};
}

unlearn::AuditOptions AuditOf(const PipelineConfig& c) {
  unlearn::AuditOptions a;
  a.closed_loop = c.closed_loop;
  a.max_episodes = c.max_episodes;
  a.probes = c.probes;
  a.bits = c.bits;
  a.traces = c.traces;
  return a;
}

json AuditJson(const unlearn::AuditOptions& a) {
  return {{"closed_loop", a.closed_loop}, {"max_episodes", a.max_episodes}, {"probes", a.probes},
          {"bits", a.bits}, {"traces", a.traces}};
}

}  // namespace

json RunSummary::ToJson() const {
  json stage_list = json::array();
  for (const StageRun& s : stages) stage_list.push_back({{"stage", s.stage}, {"status", s.status}, {"seconds", s.seconds}});
  json method_rows = json::object();
  for (const auto& [m, row] : methods) method_rows[m] = row.ToJson();
  return {{"run", run.string()}, {"report", report.string()}, {"stages", stage_list}, {"methods", method_rows},
          {"base", base.ToJson()}};
}

RunSummary RunPipeline(const RunOptions& o) {
  const PipelineConfig c = LoadPipelineConfig(o.pipeline);
  const fs::path run = o.out.empty() ? fs::path("out") / c.name : o.out;
  fs::create_directories(run);
  WriteFileAtomic(run / "pipeline.yaml", [&] {
    std::ifstream in(o.pipeline);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }());
  spdlog::info("run {} ({}) in {}", c.name, o.pipeline.string(), run.string());
  Runner r(run, o.force);
  policy::SetTorchThreads(c.threads);

  Fingerprint ingest_fp;
  for (const Source& s : c.sources) {
    ingest_fp.Add(s.kind).Add(json{{"episodes", s.episodes}, {"seed", s.seed}, {"name", s.name},
                                   {"cameras", s.cameras}, {"instruction", s.instruction}});
    if (!s.path.empty()) ingest_fp.AddPath(s.path);
  }
  const bool synth = std::any_of(c.sources.begin(), c.sources.end(), [](const Source& s) { return s.kind == "synth"; });
  std::vector<std::string> ingest_out = {"store"};
  if (synth) ingest_out.push_back("tabletop");
  r.DependOn(r.Stage("ingest", ingest_fp, ingest_out, [&] { return Ingest(c, run); }));

  const fs::path store_dir = run / "store";
  const std::string index_out = index::IndexDirFor(store_dir).filename().string();
  r.DependOn(r.Stage("index", Fingerprint().Add(json(index::EmbedOptions{}.visual_dim)).Add(json(index::EmbedOptions{}.instruction_dim)),
                     {index_out}, [&] {
                       auto store = store::Store::Open(store_dir);
                       index::EmbedStore(*store, index::IndexDirFor(store_dir), {});
                       const auto built = index::BuildIndexes(index::IndexDirFor(store_dir), "");
                       return json{{"indexes", built.size()}};
                     }));

  r.DependOn(r.Stage("splits", Fingerprint().AddPath(c.request), {"splits", "splits_report.html"}, [&] {
    auto store = store::Store::Open(store_dir);
    const splits::Request request = splits::LoadRequest(c.request);
    splits::WriteSplits(*store, request, splits::MakeSplits(*store, request, {}), run / "splits");
    const splits::SplitsDir made = splits::SplitsDir::Open(run / "splits");
    splits::WriteReport(made, *store, run / "splits_report.html", {});
    return splits::SplitStats(made, *store);
  }));

  const policy::PolicyConfig model_config = policy::LoadPolicyConfig(c.model_config);
  const json model_cfg = policy::ToJson(model_config);
  const json train_settings = {{"config", model_cfg}, {"epochs", c.epochs}, {"max_steps", c.max_steps},
                               {"datasets", c.train_datasets}, {"threads", c.threads}};
  // A stage counts as finished only while all its outputs exist: model_epochs/ only with snapshots.
  const std::vector<std::string> train_out =
      c.snapshots ? std::vector<std::string>{"model", "model_epochs"} : std::vector<std::string>{"model"};
  const std::string train_fp = r.Stage("train", Fingerprint().Add(train_settings).Add(c.model_shipped.string()),
                                         train_out, [&] {
    if (UseShipped(c.model_shipped, run / "splits", run / "model")) return json{{"shipped", c.model_shipped.string()}};
    policy::TrainOptions t;
    t.splits = run / "splits";
    t.out = run / "model";
    t.config = c.model_config;
    t.epochs = c.epochs;
    t.max_steps = c.max_steps;
    t.datasets = c.train_datasets;
    t.threads = c.threads;
    if (c.snapshots) t.snapshots = run / "model_epochs";
    return policy::TrainPolicy(t);
  });
  r.DependOn(train_fp);

  fs::path splits_used = run / "splits";
  // A triage for inspection feeds only the report: when it runs, the stages between it and the
  // report need not.
  bool inspection_ran = false;
  if (!c.triage_method.empty()) {
    const bool ran_before_triage = r.upstream_ran();
    const std::string triage_fp =
        r.Stage("triage", Fingerprint().Add(c.triage_method).AddPath(c.request)
                              .Add(json{c.triage_max_growth, c.triage_min_auc, c.triage_accept_expansion}), {"triage"}, [&] {
          triage::TriageOptions t;
          t.model = run / "model";
          t.splits = run / "splits";
          t.request = c.request;
          t.out = run / "triage";
          t.method = c.triage_method;
          t.max_growth = c.triage_max_growth;
          t.min_auc = c.triage_min_auc;
          t.accept_expansion = c.triage_accept_expansion;
          json s = triage::RunTriage(t);
          s.erase("episodes");
          auto store = store::Store::Open(store_dir);
          splits::WriteReport(splits::SplitsDir::Open(t.out / "splits"), *store, t.out / "splits_report.html", {});
          return s;
        });
    if (c.unlearn_refined) {
      r.DependOn(triage_fp);
      splits_used = run / "triage/splits";
    } else {
      inspection_ran = r.upstream_ran() && !ran_before_triage;
      r.set_upstream_ran(ran_before_triage);
    }
  }

  fs::path retrain_dir;
  if (c.retrain) {
    // The reference keeps its epoch by the pipeline's model config's rule, which may be newer than
    // a shipped base's.
    const int select = model_config.select_episodes;
    r.DependOn(r.Stage("retrain", Fingerprint().Add(splits_used.string()).Add(c.retrain_shipped.string()).Add(std::to_string(select)), {"retrain"}, [&] {
      if (splits_used == run / "splits" && UseShipped(c.retrain_shipped, splits_used, run / "retrain")) {
        return json{{"shipped", c.retrain_shipped.string()}};
      }
      return unlearn::TrainRetrain(run / "model", splits_used, run / "retrain", c.threads, 0, select);
    }));
    retrain_dir = run / "retrain";
  }

  const unlearn::AuditOptions audit = AuditOf(c);
  r.DependOn(r.Stage("base_eval", Fingerprint().Add(AuditJson(audit)).Add(splits_used.string()), {"base_eval"}, [&] {
    const splits::SplitsDir sdir = splits::SplitsDir::Open(splits_used);
    auto store = sdir.OpenStore();
    AtomicDir out(run / "base_eval");
    const json ev = unlearn::EvaluateCheckpointForAudit(run / "model", sdir, *store, audit,
                                                        audit.traces > 0 ? out.path() / "traces" : fs::path());
    WriteFileAtomic(out.path() / "eval.json", ev.dump(2) + "\n");
    if (!retrain_dir.empty()) {
      WriteFileAtomic(out.path() / "retrain_eval.json",
                      unlearn::EvaluateCheckpointForAudit(retrain_dir, sdir, *store, audit).dump(2) + "\n");
    }
    out.Commit();
    return unlearn::AuditMetrics(ev, ev);
  }));
  const json base_eval = ReadJsonFile(run / "base_eval/eval.json");
  const json retrain_eval = retrain_dir.empty() ? json() : ReadJsonFile(run / "base_eval/retrain_eval.json");

  // The methods are independent of each other: each depends on the stages before them only.
  std::map<std::string, unlearn::AuditRow> methods;
  const bool ran_before = r.upstream_ran();
  bool any_ran = ran_before;
  std::vector<std::string> method_fps;
  for (const PipelineConfig::Method& method : c.methods) {
    const std::string& m = method.name;
    const fs::path& config = method.config;
    const json resolved = unlearn::ToJson(unlearn::LoadUnlearnConfig(config));
    const std::string name = "unlearn/" + m;
    r.set_upstream_ran(ran_before);
    method_fps.push_back(r.Stage(name, Fingerprint().Add(resolved).Add(retrain_dir.string()), {name}, [&] {
      unlearn::UnlearnOptions u;
      u.model = run / "model";
      u.splits = splits_used;
      u.config = config;
      u.out = run / name;
      u.retrain = retrain_dir;
      u.audit_options = audit;
      u.base_eval = &base_eval;
      if (!retrain_dir.empty()) u.retrain_eval = &retrain_eval;
      u.threads = c.threads;
      const json s = unlearn::RunUnlearn(u);
      return json{{"metrics", s["metrics"]}, {"steps", s["steps"]}, {"seconds", s["seconds"]}};
    }));
    any_ran = any_ran || r.upstream_ran();
    methods[m] = unlearn::UnlearnRunDir::Open(run / name).metrics();
  }
  r.set_upstream_ran(any_ran || inspection_ran);
  for (const std::string& fp : method_fps) r.DependOn(fp);
  r.Stage("report", Fingerprint(), {"report.html"}, [&] {
    WriteRunReport(run, c);
    return json::object();
  });
  return {run, run / "report.html", r.stages(),
          unlearn::AuditRow::FromJson(unlearn::AuditMetrics(base_eval, base_eval), "the base's metrics").WithoutDrops(),
          methods};
}

}  // namespace vlaf::pipeline
