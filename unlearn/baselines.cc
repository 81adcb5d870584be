// The baselines VLA-Forget is compared against, on the same data, batches and step budget:
// GA (gradient ascent on the forget CE), GradDiff (GA plus retain descent), NPO, SalUn (a
// saliency mask, then random relabelling of the forget targets plus retain CE) and SSD
// (selective synaptic dampening: no training, a Fisher-based edit). All edit every weight.
#include <spdlog/spdlog.h>

#include <chrono>

#include "unlearn/objectives.h"
#include "unlearn/unlearner.h"
#include "unlearn/weight_edits.h"
#include "util/error.h"
#include "util/seconds.h"

namespace vlaf::unlearn {

using nlohmann::json;
using torch::Tensor;

namespace {

// The mean over `batches` batches of each parameter's gradient (squared when `square`) of the
// CE on D_f (`forget`) or on D_f ∪ D_r ∪ D_m in proportion (the full training data).
std::vector<Tensor> MeanGradients(RunContext& run, bool forget, bool square, int batches) {
  auto params = run.model.model->parameters();
  std::vector<Tensor> sum(params.size());
  for (size_t i = 0; i < params.size(); ++i) sum[i] = torch::zeros_like(params[i]);
  const size_t total = run.forget.size() + run.retain.size() + run.boundary.size();
  const int a = run.model.config.action_dim;
  std::mt19937_64 rng(run.config.seed * 31 + (forget ? 1 : 2));
  for (int b = 0; b < batches; ++b) {
    const StepBatches batch = SampleStep(run, kEstimateKey + (forget ? 0 : 100000) + static_cast<uint64_t>(b));
    const policy::Batch* pick = &batch.forget;
    if (!forget) {
      const size_t r = rng() % total;
      pick = r < run.forget.size()                       ? &batch.forget
             : r < run.forget.size() + run.retain.size() ? &batch.retain
                                                         : &batch.boundary;
    }
    policy::Batch copy = *pick;
    const policy::BatchTensors t = policy::AsTensors(copy, run.enc, a);
    const Tensor loss = ActionCrossEntropy(Forward(run.model.model, t, nullptr, false), t.actions);
    const auto g = torch::autograd::grad({loss}, params, {}, false, false, true);
    for (size_t i = 0; i < params.size(); ++i) {
      if (g[i].defined()) sum[i] += square ? g[i].pow(2) : g[i];
    }
  }
  for (Tensor& s : sum) s /= batches;
  return sum;
}

}  // namespace

json RunFineTuneBaseline(RunContext& run) {
  const UnlearnConfig& c = run.config;
  const UnlearnMethod m = c.method;
  const auto start = std::chrono::steady_clock::now();
  auto params = run.model.model->parameters();
  for (Tensor& p : params) p.set_requires_grad(true);
  json report = json::object();
  std::vector<Tensor> mask;
  if (m == UnlearnMethod::kSalun) {
    mask = SaliencyMask(MeanGradients(run, true, false, c.selection_batches), c.salun_sparsity);
    int64_t kept = 0, weights = 0;
    for (const Tensor& t : mask) kept += t.sum().item<int64_t>(), weights += t.numel();
    report["mask"] = {{"kept", kept}, {"weights", weights}};
  }
  run.model.model->train();
  torch::optim::AdamW optimizer(params, torch::optim::AdamWOptions(c.lr).weight_decay(c.weight_decay));
  const int a = run.model.config.action_dim;
  const int budget = TotalSteps(c);
  const int64_t first_action = run.model.instruction.vocab_size();
  const int64_t vocab = first_action + run.model.config.action_bins;
  int steps = 0;
  ProbeResult last;
  while (steps < budget) {
    StepBatches b = SampleStep(run, static_cast<uint64_t>(run.step));
    const policy::BatchTensors tf = policy::AsTensors(b.forget, run.enc, a);
    const policy::BatchTensors tr = policy::AsTensors(b.retain, run.enc, a);
    const Tensor logits_f = Forward(run.model.model, tf, nullptr, false);
    const Tensor logits_r = Forward(run.model.model, tr, nullptr, false);
    Tensor loss;
    if (m == UnlearnMethod::kGa || m == UnlearnMethod::kGradDiff) {
      loss = -GuardedForgetLoss(logits_f, tf.actions, c.forget_ce_max);
    } else if (m == UnlearnMethod::kNpo) {
      loss = NpoLoss(logits_f, Forward(run.base, tf, nullptr, true), tf.actions, c.npo_beta);
    } else if (m == UnlearnMethod::kSalun) {
      std::mt19937_64 relabel(c.seed * 104729 + static_cast<uint64_t>(run.step));
      std::vector<int64_t> ids(static_cast<size_t>(tf.actions.numel()));
      for (int64_t& id : ids) id = first_action + static_cast<int64_t>(relabel() % (vocab - first_action));
      loss = ActionCrossEntropy(logits_f, torch::tensor(ids).view(tf.actions.sizes()));
    } else {
      Fail("unlearn: {} is not a fine-tuning baseline", NameOf(m));
    }
    if (m != UnlearnMethod::kGa) loss = loss + c.lambda_retain * ActionCrossEntropy(logits_r, tr.actions);
    optimizer.zero_grad();
    loss.backward();
    for (size_t i = 0; i < mask.size(); ++i) {
      if (params[i].grad().defined()) params[i].mutable_grad().mul_(mask[i]);
    }
    torch::nn::utils::clip_grad_norm_(params, c.clip);
    optimizer.step();
    {
      torch::NoGradGuard no_grad;
      run.curve.push_back({{"step", run.step},
                           {"stage", NameOf(m)},
                           {"forget_ce", ActionCrossEntropy(logits_f, tf.actions).item<double>()},
                           {"retain_ce", ActionCrossEntropy(logits_r, tr.actions).item<double>()}});
    }
    ++run.step;
    ++steps;
    if (steps % c.eval_every != 0 && steps != budget) continue;
    last = Probe(run, NameOf(m));
    if (c.early_stop && last.done()) break;
  }
  for (Tensor& p : params) p.set_requires_grad(false);
  run.model.model->eval();
  report["stages"] = json::array({{{"stage", NameOf(m)},
                                   {"budget", budget},
                                   {"steps", steps},
                                   {"criteria_met", last.done()},
                                   {"seconds", SecondsSince(start)}}});
  return report;
}

json RunSsd(RunContext& run) {
  const UnlearnConfig& c = run.config;
  const auto start = std::chrono::steady_clock::now();
  auto params = run.model.model->parameters();
  for (Tensor& p : params) p.set_requires_grad(true);
  run.model.model->eval();
  // Importances as the SSD reference code estimates them: squared mini-batch gradients, averaged.
  const std::vector<Tensor> forget = MeanGradients(run, true, true, c.ssd_batches);
  const std::vector<Tensor> full = MeanGradients(run, false, true, c.ssd_batches);
  const int64_t dampened = SsdDampen(params, forget, full, c.ssd_lambda, c.ssd_alpha);
  int64_t total = 0;
  for (const Tensor& p : params) total += p.numel();
  for (Tensor& p : params) p.set_requires_grad(false);
  Probe(run, "ssd");
  spdlog::info("unlearn ssd: dampened {} of {} weights", dampened, total);
  return {{"stages", json::array({{{"stage", "ssd"}, {"steps", 0}, {"seconds", SecondsSince(start)}}})},
          {"dampened", dampened},
          {"weights", total}};
}

}  // namespace vlaf::unlearn
