// The baselines on a TorchScript policy, every parameter edited, on its per-example loss ℓ:
// GA ascends ℓ on D_f (each example's ℓ clamped at forget_ce_max, as the token CE is); GradDiff
// adds λ_retain ℓ on D_r; NPO takes log p(y|x) = -ℓ (the contract's loss is a negative
// log-likelihood where the policy has one); SalUn masks by the forget gradient's saliency and
// descends ℓ on D_f frames relabelled with the actions of random D_r frames (continuous actions
// have no random token to draw); SSD dampens by the squared gradients of ℓ.
#include <spdlog/spdlog.h>

#include <chrono>

#include "unlearn/module_unlearner.h"
#include "unlearn/weight_edits.h"
#include "util/error.h"
#include "util/seconds.h"

namespace vlaf::unlearn {

using nlohmann::json;
using torch::Tensor;

namespace {

std::vector<Tensor> Params(ModuleRun& run) {
  std::vector<Tensor> out;
  for (auto& [name, t] : run.model.NamedParameters()) out.push_back(t);
  return out;
}

// Mean over `batches` batches of each parameter's gradient (squared when `square`) of the mean
// loss on D_f, or on D_f ∪ D_r ∪ D_m in proportion.
std::vector<Tensor> MeanGradients(ModuleRun& run, const std::vector<Tensor>& params, bool forget, bool square,
                                  int batches) {
  std::vector<Tensor> sum(params.size());
  for (size_t i = 0; i < params.size(); ++i) sum[i] = torch::zeros_like(params[i]);
  const size_t total = run.forget.size() + run.retain.size() + run.boundary.size();
  std::mt19937_64 rng(run.config.seed * 31 + (forget ? 1 : 2));
  for (int b = 0; b < batches; ++b) {
    const ModuleStepBatches batch =
        SampleModuleStep(run, kEstimateKey + (forget ? 0 : 100000) + static_cast<uint64_t>(b));
    const policy::ModuleBatch* pick = &batch.forget;
    if (!forget) {
      const size_t r = rng() % total;
      pick = r < run.forget.size()                       ? &batch.forget
             : r < run.forget.size() + run.retain.size() ? &batch.retain
                                                         : &batch.boundary;
    }
    const auto g = torch::autograd::grad({run.model.Loss(*pick).mean()}, params, {}, false, false, true);
    for (size_t i = 0; i < params.size(); ++i) {
      if (g[i].defined()) sum[i] += square ? g[i].pow(2) : g[i];
    }
  }
  for (Tensor& s : sum) s /= batches;
  return sum;
}

// The forget batch with each frame's actions replaced by those of a frame of the retain batch.
policy::ModuleBatch Relabelled(const ModuleRun& run, const ModuleStepBatches& b) {
  policy::ModuleBatch out = b.forget;
  const std::string& key = run.model.adapter().action_key;
  const Tensor from = b.retain.tensors.at(key);
  std::mt19937_64 relabel(run.config.seed * 104729 + static_cast<uint64_t>(run.step));
  std::vector<int64_t> pick(b.forget.n);
  for (int64_t& i : pick) i = static_cast<int64_t>(relabel() % b.retain.n);
  out.tensors.insert_or_assign(key, from.index_select(0, torch::tensor(pick)));
  return out;
}

}  // namespace

json RunModuleFineTune(ModuleRun& run) {
  const UnlearnConfig& c = run.config;
  const UnlearnMethod m = c.method;
  if (m != UnlearnMethod::kGa && m != UnlearnMethod::kGradDiff && m != UnlearnMethod::kNpo &&
      m != UnlearnMethod::kSalun)
    Fail("unlearn: {} is not a fine-tuning baseline", NameOf(m));
  const auto start = std::chrono::steady_clock::now();
  std::vector<Tensor> params = Params(run);
  for (Tensor& p : params) p.set_requires_grad(true);
  json report = json::object();
  std::vector<Tensor> mask;
  if (m == UnlearnMethod::kSalun) {
    mask = SaliencyMask(MeanGradients(run, params, true, false, c.selection_batches), c.salun_sparsity);
    int64_t kept = 0, weights = 0;
    for (const Tensor& t : mask) kept += t.sum().item<int64_t>(), weights += t.numel();
    report["mask"] = {{"kept", kept}, {"weights", weights}};
  }
  torch::optim::AdamW optimizer(params, torch::optim::AdamWOptions(c.lr).weight_decay(c.weight_decay));
  const int budget = TotalSteps(c);
  int steps = 0;
  ProbeResult last;
  while (steps < budget) {
    const ModuleStepBatches b = SampleModuleStep(run, static_cast<uint64_t>(run.step));
    const Tensor lf = run.model.Loss(b.forget), lr = run.model.Loss(b.retain);
    Tensor loss;
    if (m == UnlearnMethod::kGa || m == UnlearnMethod::kGradDiff) {
      loss = -lf.clamp_max(c.forget_ce_max).mean();
    } else if (m == UnlearnMethod::kNpo) {
      Tensor lf0;
      {
        torch::NoGradGuard no_grad;
        lf0 = run.base.Loss(b.forget);
      }
      loss = -(2.0 / c.npo_beta) * torch::nn::functional::logsigmoid(-c.npo_beta * (lf0 - lf)).mean();
    } else {
      loss = run.model.Loss(Relabelled(run, b)).mean();
    }
    if (m != UnlearnMethod::kGa) loss = loss + c.lambda_retain * lr.mean();
    for (Tensor& p : params) p.mutable_grad() = Tensor();
    loss.backward();
    for (size_t i = 0; i < mask.size(); ++i) {
      if (params[i].grad().defined()) params[i].mutable_grad().mul_(mask[i]);
    }
    torch::nn::utils::clip_grad_norm_(params, c.clip);
    optimizer.step();
    run.curve.push_back({{"step", run.step},
                         {"stage", NameOf(m)},
                         {"forget_loss", lf.mean().item<double>()},
                         {"retain_loss", lr.mean().item<double>()}});
    ++run.step;
    ++steps;
    if (steps % c.eval_every != 0 && steps != budget) continue;
    last = ModuleProbe(run, NameOf(m));
    if (c.early_stop && last.done()) break;
  }
  for (Tensor& p : params) p.set_requires_grad(false);
  report["stages"] = json::array({{{"stage", NameOf(m)},
                                   {"budget", budget},
                                   {"steps", steps},
                                   {"criteria_met", last.done()},
                                   {"seconds", SecondsSince(start)}}});
  return report;
}

json RunModuleSsd(ModuleRun& run) {
  const UnlearnConfig& c = run.config;
  const auto start = std::chrono::steady_clock::now();
  std::vector<Tensor> params = Params(run);
  for (Tensor& p : params) p.set_requires_grad(true);
  const std::vector<Tensor> forget = MeanGradients(run, params, true, true, c.ssd_batches);
  const std::vector<Tensor> full = MeanGradients(run, params, false, true, c.ssd_batches);
  for (Tensor& p : params) p.set_requires_grad(false);
  const int64_t dampened = SsdDampen(params, forget, full, c.ssd_lambda, c.ssd_alpha);
  int64_t total = 0;
  for (const Tensor& p : params) total += p.numel();
  ModuleProbe(run, "ssd");
  spdlog::info("unlearn ssd: dampened {} of {} weights", dampened, total);
  return {{"stages", json::array({{{"stage", "ssd"}, {"steps", 0}, {"seconds", SecondsSince(start)}}})},
          {"dampened", dampened},
          {"weights", total}};
}

}  // namespace vlaf::unlearn
