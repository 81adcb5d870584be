#include <spdlog/spdlog.h>

#include <chrono>

#include "policy/checkpoint.h"
#include "policy/policy.h"
#include "policy/scoring.h"
#include "splits/splits.h"
#include "unlearn/audit.h"
#include "unlearn/audit_page.h"
#include "unlearn/forget_frames.h"
#include "unlearn/lora_adapters.h"
#include "unlearn/module_unlearner.h"
#include "unlearn/run_info.h"
#include "unlearn/unlearn.h"
#include "unlearn/unlearner.h"
#include "util/atomic_dir.h"
#include "util/error.h"
#include "util/file_writer.h"
#include "util/json_field.h"
#include "util/seconds.h"

namespace vlaf::unlearn {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::vector<policy::FrameExample> TrainFrames(const splits::SplitsDir& sdir, const store::Store& store,
                                              splits::Role role, const std::set<uint32_t>& datasets) {
  return policy::EpisodeFrames(store, sdir.Ids(splits::kTrain, role), datasets);
}

}  // namespace

UnlearnConfig RunConfig(const UnlearnOptions& o) {
  UnlearnConfig cfg = LoadUnlearnConfig(o.config);
  if (o.method) {
    cfg.method = *o.method;
    cfg.name = NameOf(*o.method);
  }
  if (o.seed >= 0) cfg.seed = static_cast<uint64_t>(o.seed);
  if (o.forget_frames) cfg.forget_frames = *o.forget_frames;
  if (o.threads > 0) cfg.threads = o.threads;
  CheckUnlearnConfig(cfg, o.config.string() + " (with the command line's overrides)");
  return cfg;
}

RunInfo NewRunInfo(const UnlearnConfig& cfg, const UnlearnOptions& o) {
  RunInfo info;
  info.method = cfg.method;
  info.config = ToJson(cfg);
  info.config_file = o.config.string();
  info.base_model = fs::weakly_canonical(o.model).string();
  info.splits = fs::weakly_canonical(o.splits).string();
  return info;
}

UnlearnSummary RunUnlearn(const UnlearnOptions& o) {
  if (policy::IsTorchScriptModel(o.model)) return RunModuleUnlearn(o);
  const auto start = std::chrono::steady_clock::now();
  const UnlearnConfig cfg = RunConfig(o);
  if (cfg.replace_rollouts > 0) {
    Fail(
        "{}: replace_rollouts (mode replacement) is built for TorchScript policies on PushT, not the built-in "
        "checkpoint {}",
        o.config.string(), o.model.string());
  }
  policy::SetTorchThreads(cfg.threads);
  const splits::SplitsDir sdir = splits::SplitsDir::Open(o.splits);
  if (!sdir.held().empty()) {
    Fail(
        "{}: held back from unlearning: {} (inspect the triage report; rerun triage with --accept-expansion to use "
        "them anyway)",
        o.splits.string(), sdir.held());
  }
  auto store = sdir.OpenStore(o.store);
  policy::Checkpoint ck = policy::LoadCheckpoint(o.model);
  policy::Checkpoint base = policy::CloneCheckpoint(ck);  // θ0, frozen: the reference of the edit and its audit
  const std::set<uint32_t> datasets = policy::DatasetsOf(ck, *store);

  AtomicDir out(o.out);
  std::unique_ptr<policy::Checkpoint> retrain;
  fs::path retrain_dir = o.retrain;
  if (o.train_retrain) {
    spdlog::info("unlearn: training the retrain reference (the base recipe without the forget set)");
    TrainRetrain(o.model, o.splits, out.path() / "retrain", cfg.threads);
    retrain_dir = out.path() / "retrain";
  }
  if (!retrain_dir.empty()) retrain = std::make_unique<policy::Checkpoint>(policy::LoadCheckpoint(retrain_dir));

  // Seeded here, after any retrain training, so a run is the same with or without one.
  torch::manual_seed(cfg.seed);
  RunContext run(cfg, *store, ck, base.model, ForgetFrames(sdir, *store, datasets, cfg),
                 TrainFrames(sdir, *store, splits::kRetain, datasets),
                 TrainFrames(sdir, *store, splits::kBoundary, datasets));
  spdlog::info("unlearn: method {}, budget {} steps, batch {}", NameOf(cfg.method), TotalSteps(cfg), cfg.batch_size);
  const auto edit_start = std::chrono::steady_clock::now();
  SetUpBehaviourProbe(run, sdir);  // part of the method's cost: it runs θ0 in closed loop
  json report = cfg.method == UnlearnMethod::kVlaForget ? RunVlaForget(run)
                : cfg.method == UnlearnMethod::kSsd     ? RunSsd(run)
                                                        : RunFineTuneBaseline(run);
  const double edit_seconds = SecondsSince(edit_start);
  const bool adapters = cfg.method == UnlearnMethod::kVlaForget;
  if (adapters) SaveAdapters(ck.model, out.path() / "adapters.safetensors");
  const int merged = MergeAdapters(ck.model);
  ck.info["unlearned"] = {
      {"method", NameOf(cfg.method)}, {"base", fs::weakly_canonical(o.model).string()}, {"steps", run.step}};
  policy::SaveCheckpoint(ck, out.path() / "model");

  RunInfo info = NewRunInfo(cfg, o);
  // Where the reference stays once OUT is committed (a trained one is in OUT/retrain).
  info.retrain = o.train_retrain       ? fs::weakly_canonical(o.out / "retrain").string()
                 : retrain_dir.empty() ? ""
                                       : fs::weakly_canonical(retrain_dir).string();
  info.adapters = adapters;
  info.merged_layers = merged;
  info.frames = {run.forget.size(), run.retain.size(), run.boundary.size()};
  info.base_probe.forget_token_acc = run.base_forget.token_acc;
  info.base_probe.forget_ce = run.base_forget.ce;
  info.base_probe.retain_token_acc = run.base_retain.token_acc;
  info.base_probe.retain_ce = run.base_retain.ce;
  info.base_loop = {std::nullopt,   run.loop_forget.size(), run.loop_clean.size(),
                    run.loop_slice, run.base_loop_svr,      run.base_loop_tsr};
  info.SetEdit(run.step, edit_seconds, report, run.curve, run.probes);
  UnlearnSummary summary{cfg.method, run.step, edit_seconds, o.out.string()};
  if (o.audit) {
    policy::EvalReport base_eval;
    if (o.base_eval) {
      base_eval = *o.base_eval;
    } else {
      spdlog::info("audit: the base policy");
      base_eval = EvaluateForAudit(base, sdir, *store, o.audit_options,
                                   o.audit_options.traces > 0 ? out.path() / "traces/base" : fs::path());
    }
    const AuditReport audit =
        summary.RecordAudit(Audit(ck, base_eval, retrain.get(), sdir, *store, o.audit_options, o.retrain_eval,
                                  o.audit_options.traces > 0 ? out.path() / "traces/unlearned" : fs::path()),
                            report["stages"], out.path() / "audit.json");
    WriteAuditPage(out.path() / "audit.html", info, audit);
  }
  info.seconds = SecondsSince(start);
  info.Write(out.path());
  out.Commit();
  return summary;
}

policy::TrainRecord TrainRetrain(const fs::path& model, const fs::path& splits, const fs::path& out, int threads,
                                 int epochs, int select_episodes) {
  policy::TrainOptions t;
  t.splits = splits;
  t.out = out;
  t.config = model / "config.yaml";
  t.tokenizer = model / "tokenizer.model";
  t.exclude_forget = true;
  t.threads = threads;
  t.epochs = epochs;
  t.select_episodes = select_episodes;
  return policy::TrainPolicy(t);
}

void MergeRun(const fs::path& run, const fs::path& out) {
  const RunInfo info = RunInfo::Read(run);
  if (!info.adapters) {
    Fail("{}: the run ({} method) edited the weights directly and has no adapters; its model/ is the result",
         run.string(), NameOf(info.method));
  }
  policy::Checkpoint ck = policy::LoadCheckpoint(info.base_model);
  LoadAdapters(ck.model, run / "adapters.safetensors");
  MergeAdapters(ck.model);
  ck.model->eval();
  ck.info["unlearned"] = {{"method", NameOf(info.method)}, {"base", info.base_model}, {"steps", info.steps}};
  policy::SaveCheckpoint(ck, out);
}

}  // namespace vlaf::unlearn
