// VLA-Forget on a TorchScript policy: the stages of vla_forget.cc in the adapter's stage map
// (θ_V, θ_P, θ_L by parameter name), LoRA on each stage's selected weights (module_lora.h),
// PCGrad over the retain and forget gradients of the module's own loss ℓ:
//   retain  λ_retain mean ℓ(D_r ∪ D_m) + λ_feat ||features_θ - features_θ0||² (when exported)
//   forget  mean min(ℓ(D_f), forget_ce_max), ascended with weight λ_f; with mode replacement
//           (mode_replacement.h) plus λ_replace ℓ(R), descended, on θ0's own rollouts
// The token-level mismatch KL has no counterpart on a loss-only module and is left out. Units
// are the modules owning each stage's weights; their scores are vla_forget.cc's (φ for vision
// and projector, significance for the backbone). The module runs in eval mode throughout (batch
// norm keeps its statistics, dropout is off), as a LoRA fine-tune of a trained policy does.
#include <spdlog/spdlog.h>

#include <chrono>

#include "unlearn/layer_selection.h"
#include "unlearn/module_lora.h"
#include "unlearn/module_unlearner.h"
#include "unlearn/pcgrad.h"
#include "util/error.h"
#include "util/seconds.h"

namespace vlaf::unlearn {

using nlohmann::json;
using torch::Tensor;

namespace {

// The stage's weights of two or more dimensions, by name, and their owning modules (units).
struct StageWeights {
  std::vector<std::string> names, units;
  std::vector<Tensor> params;
};

StageWeights WeightsOf(ModuleRun& run, const std::string& stage) {
  const int s = static_cast<int>(std::find(policy::kStageNames.begin(), policy::kStageNames.end(), stage) -
                                 policy::kStageNames.begin());
  const std::vector<std::string> names = run.model.StageParameters(s);
  StageWeights w;
  for (auto& [name, t] : run.model.NamedParameters()) {
    if (t.dim() < 2 || std::find(names.begin(), names.end(), name) == names.end()) continue;
    w.names.push_back(name);
    w.units.push_back(name.substr(0, name.rfind('.')));
    w.params.push_back(t);
  }
  return w;
}

Tensor KeepLoss(ModuleRun& run, const ModuleStepBatches& b, Tensor* features) {
  Tensor l = run.model.Loss(b.retain);
  if (b.boundary.n > 0) l = torch::cat({l, run.model.Loss(b.boundary)});
  if (features && run.config.lambda_feat > 0 && run.model.has_features()) {
    Tensor f = run.model.Features(b.retain), f0;
    {
      torch::NoGradGuard no_grad;
      f0 = run.base.Features(b.retain);
    }
    *features = (f - f0).pow(2).mean();
  }
  return l.mean();
}

std::vector<LayerScore> RankStage(ModuleRun& run, const StageWeights& w, const std::string& stage, int index) {
  std::map<std::string, Tensor> weights, gf, gr;
  for (size_t i = 0; i < w.names.size(); ++i) weights[w.names[i]] = w.params[i].detach();
  for (const Tensor& p : w.params) p.set_requires_grad(true);
  const int nb = run.config.selection_batches;
  auto accumulate = [&](std::map<std::string, Tensor>& into, const Tensor& loss) {
    const auto g = torch::autograd::grad({loss}, w.params, {}, false, false, true);
    for (size_t i = 0; i < w.params.size(); ++i) {
      if (!g[i].defined()) continue;
      Tensor& slot = into[w.names[i]];
      slot = slot.defined() ? slot + g[i] / nb : g[i] / nb;
    }
  };
  for (int b = 0; b < nb; ++b) {
    const ModuleStepBatches batch = SampleModuleStep(run, kSelectionKey + static_cast<uint64_t>(index) * 1000 + b);
    accumulate(gf, run.model.Loss(batch.forget).mean());
    accumulate(gr, run.model.Loss(batch.retain).mean());
  }
  for (const Tensor& p : w.params) p.set_requires_grad(false);
  std::vector<std::string> units = w.units;
  std::sort(units.begin(), units.end());
  units.erase(std::unique(units.begin(), units.end()), units.end());
  const auto scores = ScoreUnits(units, weights, gf, gr, run.config.alpha_ratio, stage == "backbone");
  return SelectUnits(scores, static_cast<int>(scores.size()), 0);
}

void Step(ModuleRun& run, const std::string& stage, const std::vector<Tensor>& params, ModuleLora& lora,
          torch::optim::AdamW& optimizer) {
  const UnlearnConfig& c = run.config;
  lora.Apply();
  const ModuleStepBatches b = SampleModuleStep(run, static_cast<uint64_t>(run.step));
  Tensor feat;
  const Tensor keep = KeepLoss(run, b, &feat);
  Tensor retain;
  if (c.retain_term) retain = c.lambda_retain * keep;
  if (feat.defined()) retain = retain.defined() ? retain + c.lambda_feat * feat : c.lambda_feat * feat;
  const Tensor lf = run.model.Loss(b.forget);
  Tensor forget;
  if (c.lambda_f > 0) forget = -c.lambda_f * lf.clamp_max(c.forget_ce_max).mean();
  Tensor replaced;
  if (b.replace.n > 0) {
    replaced = run.model.Loss(b.replace).mean();
    forget = forget.defined() ? forget + c.lambda_replace * replaced : c.lambda_replace * replaced;
  }
  CombinedStep({retain, forget}, params, c.pcgrad, c.clip, run.rng, optimizer);
  json row = {{"step", run.step},
              {"stage", stage},
              {"forget_loss", lf.mean().item<double>()},
              {"retain_loss", keep.item<double>()}};
  if (replaced.defined()) row["replace_loss"] = replaced.item<double>();
  run.curve.push_back(std::move(row));
  ++run.step;
}

// Trains one stage until its criteria hold or its budget (with extensions) is spent, with
// vla_forget.cc's behavioural checks, backtracking and extension. Returns the last verdict.
ProbeResult TrainStage(ModuleRun& run, const std::string& stage, std::vector<Tensor>& params, ModuleLora& lora,
                       std::vector<Tensor>& passed, std::string& rolled_back, json& report) {
  const UnlearnConfig& c = run.config;
  const bool behaviour = c.closed_loop_episodes > 0;
  double lr = c.lr;
  auto optimizer =
      std::make_unique<torch::optim::AdamW>(params, torch::optim::AdamWOptions(lr).weight_decay(c.weight_decay));
  int steps = 0, budget = StageSteps(c, stage), retries = 0, extensions = 0, taken = 0;
  json backtracked = json::array(), extended = json::array();
  ProbeResult last;
  while (steps < budget) {
    Step(run, stage, params, lora, *optimizer);
    ++steps, ++taken;
    if (steps % c.eval_every != 0 && steps != budget) continue;
    lora.Apply();
    last = ModuleProbe(run, stage);
    if (c.svr_forget) last.forget_ok = true;
    // A module's loss can rise past the retain line while its closed loop still does the task (an
    // L1 regression's loss is not its success rate), and can stay under it while the loop fails;
    // so the closed loop is asked at every probe where the offline retain line is crossed too, and
    // a failure backtracks to the last probe passed, eval_every steps back, not a stage back.
    const bool check = behaviour && (last.done() || !last.retain_ok || steps == budget);
    if (c.svr_forget && !check) last.forget_ok = false;
    if (check) {
      const ProbeResult b = ModuleProbeBehaviour(run, stage);
      if (!b.retain_ok) {
        lora.Restore(passed);
        last = {};
        if (retries < c.backtrack) {
          ++retries;
          lr /= 2;
          optimizer = std::make_unique<torch::optim::AdamW>(
              params, torch::optim::AdamWOptions(lr).weight_decay(c.weight_decay));
          backtracked.push_back({{"step", run.step}, {"lr", lr}});
          steps = 0;
          budget = StageSteps(c, stage);
          continue;
        }
        rolled_back = fmt::format("clean closed-loop TSR fell more than {} at step {}: back to the last check passed",
                                  c.tsr_drop, run.step);
        spdlog::info("unlearn stage {}: {}", stage, rolled_back);
        break;
      }
      passed = lora.Snapshot();
      last.forget_ok = c.svr_forget ? b.forget_ok : last.forget_ok && b.forget_ok;
      if (!last.forget_ok && steps == budget && extensions < c.extend) {
        ++extensions;
        budget += StageSteps(c, stage);
        extended.push_back({{"step", run.step}, {"budget", budget}});
        spdlog::info("unlearn stage {}: forgetting insufficient at step {} with the task intact: {} more steps", stage,
                     run.step, StageSteps(c, stage));
      }
    }
    if (c.early_stop && last.done()) break;
  }
  if (c.backtrack > 0) report["backtracked"] = backtracked;
  if (c.extend > 0) report["extended"] = extended;
  report["steps"] = taken;
  return last;
}

}  // namespace

json RunModuleVlaForget(ModuleRun& run, const std::filesystem::path& adapters) {
  const UnlearnConfig& c = run.config;
  if (c.joint) Fail("unlearn: joint: true is not built for TorchScript policies (the stages run in turn)");
  torch::manual_seed(static_cast<uint64_t>(c.seed));
  for (auto& [name, t] : run.model.NamedParameters()) t.set_requires_grad(false);
  ModuleLora lora(run.model.module(), c.lora_rank, c.lora_alpha);
  std::vector<Tensor> passed = lora.Snapshot();
  // A stage whose closed loop failed past its backtracks keeps its last passed check, and the
  // next stage goes on from there: on the example policy the vision stage's edits that remove
  // the spurious grasps also break clean grasps (docs/results), which the projector and backbone
  // stages need not. (The built-in policy's run stops at its first roll-back.)
  std::string rolled_back;
  json stages = json::array();
  bool criteria_met = false;
  for (size_t si = 0; si < c.stages.size(); ++si) {
    const std::string& stage = c.stages[si];
    const auto start = std::chrono::steady_clock::now();
    json report = {{"stage", stage}, {"budget", StageSteps(c, stage)}};
    rolled_back.clear();
    if (criteria_met && c.early_stop) {
      report["skipped"] = "the stopping criteria already hold";
      stages.push_back(report);
      continue;
    }
    lora.Merge();  // the ranking reads the current weights, as plain tensors of the module
    const StageWeights w = WeightsOf(run, stage);
    if (w.params.empty()) {
      report["skipped"] = "the stage has no weight of two or more dimensions";
      stages.push_back(report);
      continue;
    }
    const std::vector<LayerScore> ranked = RankStage(run, w, stage, static_cast<int>(si));
    const std::vector<LayerScore> chosen = SelectUnits(ranked, StageTopK(c, stage), StageTau(c, stage));
    std::vector<Tensor> params;
    for (const LayerScore& s : chosen) {
      for (size_t i = 0; i < w.units.size(); ++i) {
        if (w.units[i] != s.unit) continue;
        for (Tensor& t : lora.Attach(w.names[i])) params.push_back(t);
      }
    }
    for (Tensor& t : params) t.set_requires_grad(true);
    std::vector<std::string> names;
    for (const LayerScore& s : chosen) names.push_back(s.unit);
    spdlog::info("unlearn stage {}: adapters on {}", stage, fmt::join(names, ", "));
    const ProbeResult last = TrainStage(run, stage, params, lora, passed, rolled_back, report);
    criteria_met = last.done();
    for (Tensor& t : params) t.set_requires_grad(false);
    report["selected"] = ToJson(chosen);
    report["scores"] = ToJson(ranked);
    report["criteria_met"] = last.done();
    if (!rolled_back.empty()) report["rolled_back"] = rolled_back;
    report["seconds"] = SecondsSince(start);
    stages.push_back(report);
  }
  lora.Merge();
  if (!lora.empty()) lora.Save(adapters);
  json out = {{"stages", stages},
              {"adapters", lora.empty() ? "" : "adapters.safetensors"},
              {"lora", "W0 + (alpha/r) B A set on the scripted module"}};
  if (run.replacement.n > 0) {
    out["replacement"] = {{"starts", run.replacement.starts},
                          {"rollouts", run.replacement.rollouts},
                          {"kept", run.replacement.kept},
                          {"steps", run.replacement.n}};
  }
  return out;
}

}  // namespace vlaf::unlearn
