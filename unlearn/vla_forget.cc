// The staged VLA-Forget unlearner (Algorithm 1 of the paper): vision, then projector, then
// backbone, each stage putting LoRA adapters on the layers it selects and training only those
// with the PCGrad combination of the retain, forget and mismatch gradients.
#include <spdlog/spdlog.h>

#include <chrono>
#include <memory>

#include "unlearn/layer_selection.h"
#include "unlearn/lora_adapters.h"
#include "unlearn/objectives.h"
#include "unlearn/pcgrad.h"
#include "unlearn/sharpness.h"
#include "unlearn/unlearner.h"
#include "util/error.h"
#include "util/seconds.h"

namespace vlaf::unlearn {

using nlohmann::json;
using torch::Tensor;

namespace {

std::vector<std::string> CandidateUnits(const policy::PolicyConfig& c, const std::string& stage, bool action_head) {
  std::vector<std::string> units;
  if (stage == "vision") {
    for (int i = 0; i < c.vision_depth; ++i) units.push_back(fmt::format("vision.blocks.{}", i));
  } else if (stage == "projector") {
    for (int i = 1; i <= c.projector_layers; ++i) units.push_back(fmt::format("projector.fc{}", i));
  } else {
    for (int i = 0; i < c.depth; ++i) units.push_back(fmt::format("backbone.layers.{}", i));
    if (action_head) units.push_back("backbone.lm_head");
  }
  return units;
}

// The gradients of the forget loss (CE on D_f) and of the retain loss (equation 1 on D_r) with
// respect to the base weights under `units`, averaged over selection_batches batches.
void SelectionGradients(RunContext& run, const std::vector<std::string>& units, int stage_index,
                        std::map<std::string, Tensor>& weights, std::map<std::string, Tensor>& forget_grads,
                        std::map<std::string, Tensor>& retain_grads) {
  std::vector<std::string> names;
  std::vector<Tensor> params;
  for (auto& p : run.model.model->named_parameters()) {
    for (const std::string& u : units) {
      if (p.key().rfind(u + ".", 0) == 0) {
        names.push_back(p.key());
        params.push_back(p.value());
        weights[p.key()] = p.value().detach();
        break;
      }
    }
  }
  for (Tensor& p : params) p.set_requires_grad(true);
  const int nb = run.config.selection_batches;
  const int a = run.model.config.action_dim;
  auto accumulate = [&](std::map<std::string, Tensor>& into, const Tensor& loss) {
    const auto g = torch::autograd::grad({loss}, params, {}, false, false, true);
    for (size_t i = 0; i < params.size(); ++i) {
      if (!g[i].defined()) continue;
      Tensor& slot = into[names[i]];
      slot = slot.defined() ? slot + g[i] / nb : g[i] / nb;
    }
  };
  for (int b = 0; b < nb; ++b) {
    StepBatches batch = SampleStep(run, kSelectionKey + static_cast<uint64_t>(stage_index) * 1000 + b);
    const policy::BatchTensors tf = policy::AsTensors(batch.forget, run.enc, a);
    const policy::BatchTensors tr = policy::AsTensors(batch.retain, run.enc, a);
    accumulate(forget_grads, ActionCrossEntropy(Forward(run.model.model, tf, nullptr, false), tf.actions));
    const Tensor base_r = Forward(run.base, tr, nullptr, true);
    accumulate(retain_grads,
               RetainLoss(Forward(run.model.model, tr, nullptr, false), base_r, tr.actions, run.config.beta_kl));
  }
  for (Tensor& p : params) p.set_requires_grad(false);
}

// Scores a stage's candidates; all of them, best first.
std::vector<LayerScore> RankStage(RunContext& run, const std::string& stage, int stage_index) {
  const std::vector<std::string> units = CandidateUnits(run.model.config, stage, run.config.action_head);
  std::map<std::string, Tensor> weights, gf, gr;
  SelectionGradients(run, units, stage_index, weights, gf, gr);
  const auto scores = ScoreUnits(units, weights, gf, gr, run.config.alpha_ratio, stage == "backbone");
  return SelectUnits(scores, static_cast<int>(scores.size()), 0);
}

std::vector<LayerScore> Pick(const UnlearnConfig& c, const std::string& stage, const std::vector<LayerScore>& ranked) {
  return SelectUnits(ranked, StageTopK(c, stage), StageTau(c, stage));
}

// One optimiser step on `params`: the three objectives' gradients (the forget side's at θ + ε
// with sam_rho), PCGrad (or their sum), clipping, AdamW. Appends the step's batch losses to
// run.curve.
void Step(RunContext& run, const std::string& stage, const std::vector<Tensor>& params,
          torch::optim::AdamW& optimizer) {
  const UnlearnConfig& c = run.config;
  const int a = run.model.config.action_dim;
  StepBatches b = SampleStep(run, static_cast<uint64_t>(run.step));
  const policy::BatchTensors keep = RetainSide(b, run.enc, a);
  const policy::BatchTensors tf = policy::AsTensors(b.forget, run.enc, a);
  const int64_t nr = static_cast<int64_t>(b.retain.n);
  const bool feat = c.lambda_feat > 0;

  policy::ModelFeatures f, f0;
  const Tensor base_keep = Forward(run.base, keep, feat ? &f0 : nullptr, true);
  const Tensor logits_keep = Forward(run.model.model, keep, feat ? &f : nullptr, false);
  const Tensor retain_targets = keep.actions.narrow(0, 0, nr);
  Tensor retain;
  if (c.retain_term) {
    retain = c.lambda_retain *
             RetainLoss(logits_keep.narrow(0, 0, nr), base_keep.narrow(0, 0, nr), retain_targets, c.beta_kl);
  }
  if (feat) {
    const Tensor lf = c.lambda_feat * FeatureLoss(f, f0, c.gamma_feat);
    retain = retain.defined() ? retain + lf : lf;
  }
  const Tensor base_f = Forward(run.base, tf, nullptr, true);
  std::vector<Tensor> tasks;
  if (retain.defined()) tasks.push_back(ObjectiveGradient(retain, params));
  // The forget side's objectives, ascent on the forget CE and the mismatch KL, on logits of D_f.
  auto forget_side = [&](const Tensor& logits) {
    if (c.lambda_f > 0)
      tasks.push_back(ObjectiveGradient(-c.lambda_f * GuardedForgetLoss(logits, tf.actions, c.forget_ce_max), params));
    if (c.lambda_m > 0)
      tasks.push_back(ObjectiveGradient(-c.lambda_m * TokenKl(logits, base_f, c.mismatch_kl_max), params));
  };
  Tensor logits_f;
  double shifted_ce = 0;  // the forget CE at θ + ε
  if (c.sam_rho > 0) {
    // Their gradients where a relearning step of norm sam_rho would put θ (sharpness.h).
    const RelearnShift shift(run.model.model, c.sam_rho, [&] {
      logits_f = Forward(run.model.model, tf, nullptr, false);
      return c.lambda_f * GuardedForgetLoss(logits_f, tf.actions, c.forget_ce_max) +
             c.lambda_m * TokenKl(logits_f, base_f, c.mismatch_kl_max);
    });
    const Tensor shifted = Forward(run.model.model, tf, nullptr, false);
    forget_side(shifted);
    shifted_ce = ActionCrossEntropy(shifted.detach(), tf.actions).item<double>();
    logits_f = logits_f.detach();
  } else {
    logits_f = Forward(run.model.model, tf, nullptr, false);
    forget_side(logits_f);
  }
  CombinedGradientStep(tasks, params, c.pcgrad, c.clip, run.rng, optimizer);
  torch::NoGradGuard no_grad;
  run.curve.push_back({{"step", run.step},
                       {"stage", stage},
                       {"forget_ce", ActionCrossEntropy(logits_f, tf.actions).item<double>()},
                       {"retain_ce", ActionCrossEntropy(logits_keep.narrow(0, 0, nr), retain_targets).item<double>()},
                       {"mismatch_kl", TokenKl(logits_f, base_f).item<double>()}});
  if (c.sam_rho > 0) run.curve.back()["forget_ce_shifted"] = shifted_ce;
  ++run.step;
}

// A stage's adapters: what its units' scores selected, attached to θ.
struct StageAdapters {
  std::vector<Tensor> params;        // the trainable adapter tensors
  std::vector<LayerScore> selected;  // the units they sit on
  std::vector<LayerScore> waiting;   // backbone blocks to expand into, best first
  json scores = json::object();      // every candidate's score, by part
};

// Ranks each part's units on the current weights, attaches LoRA to the top ones (recorded in
// `history`, so a rollback resets them) and returns them.
StageAdapters AttachStage(RunContext& run, const std::string& stage, const std::vector<std::string>& parts, int index,
                          const policy::LoraOptions& lora, LoraHistory& history) {
  StageAdapters a;
  for (const std::string& part : parts) {
    const std::vector<LayerScore> ranked = RankStage(run, part, index);
    a.scores[part] = ToJson(ranked);
    const std::vector<LayerScore> chosen = Pick(run.config, part, ranked);
    for (const LayerScore& s : chosen) {
      const auto added = AttachLora(run.model.model, s.unit, lora);
      history.Attached(added);
      a.params.insert(a.params.end(), added.begin(), added.end());
      a.selected.push_back(s);
    }
    if (part == "backbone") a.waiting.assign(ranked.begin() + static_cast<std::ptrdiff_t>(chosen.size()), ranked.end());
  }
  std::vector<std::string> names;
  for (const LayerScore& s : a.selected) names.push_back(s.unit);
  spdlog::info("unlearn stage {}: adapters on {}", stage, fmt::join(names, ", "));
  return a;
}

// A plan: one stage in order, or the joint stage over every stage's selection made up front.
struct Plan {
  std::string name;
  std::vector<std::string> parts;
  int steps = 0;
};

std::vector<Plan> Plans(const UnlearnConfig& c) {
  std::vector<Plan> plans;
  if (c.joint) {
    Plan p{"joint", c.stages, 0};
    for (const std::string& s : c.stages) p.steps += StageSteps(c, s);
    plans.push_back(p);
  } else {
    for (const std::string& s : c.stages) plans.push_back({s, {s}, StageSteps(c, s)});
  }
  return plans;
}

// What carries from one stage to the next.
struct Carry {
  LoraHistory history;
  std::vector<Tensor> passed;  // θ at the last behavioural check passed: θ0 at first
  std::string rolled_back;     // non-empty: why θ went back and the run ended
};

// Widens S_L by the next most significant backbone block, if one is waiting.
void Expand(RunContext& run, const std::string& stage, StageAdapters& a, torch::optim::AdamW& optimizer,
            LoraHistory& history, const policy::LoraOptions& lora, json& expanded) {
  const LayerScore next = a.waiting.front();
  a.waiting.erase(a.waiting.begin());
  const auto added = AttachLora(run.model.model, next.unit, lora);
  history.Attached(added);
  for (const Tensor& t : added) {
    a.params.push_back(t);
    optimizer.param_groups()[0].params().push_back(t);
  }
  expanded.push_back({{"step", run.step}, {"unit", next.unit}, {"score", next.score}});
  spdlog::info("unlearn stage {}: forgetting insufficient, adding {}", stage, next.unit);
}

// Trains one stage's adapters until its criteria hold or its budget (with any extensions) is
// spent, probing every eval_every steps and, with the behavioural Γ, checking the closed loop.
// Fills the stage's step, expansion, backtrack and extension records into `report`; returns the
// last probe's verdict.
ProbeResult TrainStage(RunContext& run, const Plan& plan, StageAdapters& a, const policy::LoraOptions& lora,
                       Carry& carry, json& report) {
  const UnlearnConfig& c = run.config;
  const bool behaviour = c.closed_loop_episodes > 0;
  double lr = c.lr;
  auto optimizer =
      std::make_unique<torch::optim::AdamW>(a.params, torch::optim::AdamWOptions(lr).weight_decay(c.weight_decay));
  // steps: of this try, within its budget (the stage's, plus any extensions); taken: of every try.
  int steps = 0, budget = plan.steps, retries = 0, extensions = 0, taken = 0;
  json expanded = json::array(), backtracked = json::array(), extended = json::array();
  ProbeResult last;
  while (steps < budget) {
    Step(run, plan.name, a.params, *optimizer);
    ++steps, ++taken;
    if (steps % c.eval_every != 0 && steps != budget) continue;
    last = Probe(run, plan.name);
    // Under svr_forget the closed loop alone says whether θ has forgotten: checked whenever
    // the retain token criterion holds, and not forgotten until a check says so.
    if (c.svr_forget) last.forget_ok = true;
    const bool check = behaviour && (last.done() || steps == budget);
    if (c.svr_forget && !check) last.forget_ok = false;
    if (check) {
      const ProbeResult b = ProbeBehaviour(run, plan.name);
      if (!b.retain_ok) {
        carry.history.Restore(carry.passed);
        last = {};
        if (retries < c.backtrack) {
          ++retries;
          lr /= 2;
          optimizer = std::make_unique<torch::optim::AdamW>(
              a.params, torch::optim::AdamWOptions(lr).weight_decay(c.weight_decay));
          backtracked.push_back({{"step", run.step}, {"lr", lr}});
          spdlog::info(
              "unlearn stage {}: clean closed-loop TSR fell more than {} at step {}: the stage again from the "
              "last check passed, at LR {:g}",
              plan.name, c.tsr_drop, run.step, lr);
          steps = 0;
          budget = plan.steps;
          continue;
        }
        carry.rolled_back = fmt::format(
            "clean closed-loop TSR fell more than {} at step {}: back to the last check passed", c.tsr_drop, run.step);
        spdlog::info("unlearn stage {}: {}", plan.name, carry.rolled_back);
        break;
      }
      carry.passed = carry.history.Snapshot();
      last.forget_ok = c.svr_forget ? b.forget_ok : last.forget_ok && b.forget_ok;
      if (!last.forget_ok && steps == budget && extensions < c.extend) {
        // The stage is still forgetting without breaking the task: stay in it, rather than
        // hand the rest to a later stage.
        ++extensions;
        budget += plan.steps;
        extended.push_back({{"step", run.step}, {"budget", budget}});
        spdlog::info("unlearn stage {}: forgetting insufficient at step {} with the task intact: {} more steps",
                     plan.name, run.step, plan.steps);
      }
    }
    if (c.early_stop && last.done()) break;
    if (!last.forget_ok && !a.waiting.empty() && steps < budget) {
      Expand(run, plan.name, a, *optimizer, carry.history, lora, expanded);
    }
  }
  report["expanded"] = expanded;
  if (c.backtrack > 0) report["backtracked"] = backtracked;
  if (c.extend > 0) report["extended"] = extended;
  report["steps"] = taken;
  return last;
}

}  // namespace

json RunVlaForget(RunContext& run) {
  const UnlearnConfig& c = run.config;
  for (auto& p : run.model.model->parameters()) p.set_requires_grad(false);
  run.model.model->train();
  const policy::LoraOptions lora{c.lora_rank, c.lora_alpha, c.lora_dropout};
  const std::vector<Plan> plans = Plans(c);

  json stages = json::array();
  bool criteria_met = false;
  Carry carry;
  carry.passed = carry.history.Snapshot();
  for (size_t si = 0; si < plans.size(); ++si) {
    const Plan& plan = plans[si];
    const auto start = std::chrono::steady_clock::now();
    json report = {{"stage", plan.name}, {"budget", plan.steps}};
    if ((criteria_met && c.early_stop) || !carry.rolled_back.empty()) {
      report["skipped"] = carry.rolled_back.empty() ? "the stopping criteria already hold" : carry.rolled_back;
      stages.push_back(report);
      continue;
    }
    StageAdapters a = AttachStage(run, plan.name, plan.parts, static_cast<int>(si), lora, carry.history);
    const ProbeResult last = TrainStage(run, plan, a, lora, carry, report);
    criteria_met = last.done();
    for (Tensor& t : a.params) t.set_requires_grad(false);
    report["selected"] = ToJson(a.selected);
    report["scores"] = a.scores;
    report["criteria_met"] = last.done();
    if (!carry.rolled_back.empty()) report["rolled_back"] = carry.rolled_back;
    report["seconds"] = SecondsSince(start);
    stages.push_back(report);
  }
  run.model.model->eval();
  return {{"stages", stages}};
}

}  // namespace vlaf::unlearn
