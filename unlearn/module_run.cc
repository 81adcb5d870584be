// RunUnlearn for a TorchScript policy: the same run directory as run.cc's, with the model as
// the module's own files (docs/byo-policy.md): model/module.pt, model/model.safetensors,
// model/adapter.yaml, and adapters.safetensors (VLA-Forget's LoRA, PEFT layout).
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>

#include "policy/policy.h"
#include "unlearn/forget_frames.h"
#include "unlearn/module_unlearner.h"
#include "unlearn/run_info.h"
#include "util/atomic_dir.h"
#include "util/error.h"
#include "util/file_writer.h"
#include "util/seconds.h"

namespace vlaf::unlearn {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::unique_ptr<policy::TorchScriptPolicy> LoadModule(const fs::path& model, const fs::path& adapter) {
  return policy::TorchScriptPolicy::Load(policy::TorchScriptModule(model), adapter);
}

}  // namespace

UnlearnSummary RunModuleUnlearn(const UnlearnOptions& o) {
  const auto start = std::chrono::steady_clock::now();
  const UnlearnConfig cfg = RunConfig(o);
  if (o.train_retrain) {
    Fail("{}: a TorchScript policy's retrain reference is trained by its own script; give it with --retrain",
         o.model.string());
  }
  if (cfg.relearn_check_steps > 0) {
    Fail("{}: relearn_check_steps attacks the built-in policy's recipe, not the TorchScript policy {}",
         o.config.string(), o.model.string());
  }
  if (cfg.membership_check_auc > 0) {
    Fail("{}: membership_check_auc scores the built-in policy's action tokens, not the TorchScript policy {}",
         o.config.string(), o.model.string());
  }
  if (cfg.sam_rho > 0) {
    Fail("{}: sam_rho shifts the built-in policy's weights, not the TorchScript policy {}", o.config.string(),
         o.model.string());
  }
  policy::SetTorchThreads(cfg.threads);
  const splits::SplitsDir sdir = splits::SplitsDir::Open(o.splits);
  if (!sdir.held().empty()) Fail("{}: held back from unlearning: {}", o.splits.string(), sdir.held());
  auto store = sdir.OpenStore(o.store);
  auto base = LoadModule(o.model, o.adapter);
  const policy::ModuleInputs inputs = base->InputsFor(*store);
  base->CheckOn(*store, inputs);
  for (int s = 0; s < 3; ++s) base->StageParameters(s);  // a stage pattern that matches nothing fails here
  std::unique_ptr<policy::TorchScriptPolicy> retrain;
  if (!o.retrain.empty()) {
    retrain = LoadModule(o.retrain, {});
    retrain->CheckOn(*store, inputs);
  }
  auto model = base->Clone();
  const std::set<uint32_t> datasets = {inputs.dataset};
  auto frames = [&](splits::Role r) { return policy::EpisodeFrames(*store, sdir.Ids(splits::kTrain, r), datasets); };

  AtomicDir out(o.out);
  torch::manual_seed(cfg.seed);
  ModuleRun run(cfg, *store, *model, *base, inputs, ForgetFrames(sdir, *store, datasets, cfg), frames(splits::kRetain),
                frames(splits::kBoundary));
  model->Train(false);
  spdlog::info("unlearn: TorchScript policy {}, method {}, budget {} steps, batch {}", o.model.string(),
               NameOf(cfg.method), TotalSteps(cfg), cfg.batch_size);
  const auto edit_start = std::chrono::steady_clock::now();
  SetUpModuleBehaviour(run, sdir);
  SetUpReplacement(run, sdir);
  const json report = cfg.method == UnlearnMethod::kVlaForget
                          ? RunModuleVlaForget(run, out.path() / "adapters.safetensors")
                      : cfg.method == UnlearnMethod::kSsd ? RunModuleSsd(run)
                                                          : RunModuleFineTune(run);
  const double edit_seconds = SecondsSince(edit_start);
  model->Save(out.path() / "model");

  RunInfo info = NewRunInfo(cfg, o);
  info.policy = "torchscript";
  info.retrain = o.retrain.empty() ? "" : fs::weakly_canonical(o.retrain).string();
  info.adapters = fs::exists(out.path() / "adapters.safetensors");
  info.frames = {run.forget.size(), run.retain.size(), run.boundary.size()};
  info.base_probe.forget_loss = run.base_forget_loss;
  info.base_probe.retain_loss = run.base_retain_loss;
  const bool pusht = !run.pusht_starts.empty();
  info.base_loop = {pusht ? "pusht" : "tabletop",
                    pusht ? run.pusht_starts.size() : run.loop_forget.size(),
                    pusht
                        ? static_cast<size_t>(std::count(run.pusht_base_used.begin(), run.pusht_base_used.end(), false))
                        : run.loop_clean.size(),
                    pusht ? "contact" : run.loop_slice,
                    run.base_loop_svr,
                    run.base_loop_tsr};
  info.SetEdit(run.step, edit_seconds, report, run.curve, run.probes);
  UnlearnSummary summary{cfg.method, run.step, edit_seconds, o.out.string()};
  if (o.audit) {
    summary.RecordAudit(ModuleAudit(*model, *base, retrain.get(), sdir, *store, inputs, o.audit_options),
                        report["stages"], out.path() / "audit.json");
  }
  info.seconds = SecondsSince(start);
  info.Write(out.path());
  out.Commit();
  return summary;
}

}  // namespace vlaf::unlearn
