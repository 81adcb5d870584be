// `vlaf eval` of a TorchScript policy: its own loss per split and role, and the closed loop.
#include <spdlog/spdlog.h>

#include "policy/scoring.h"
#include "policy/torchscript_policy.h"
#include "sim/metrics.h"
#include "splits/splits.h"
#include "util/error.h"
#include "util/ordered_parallel.h"

namespace vlaf::policy {

std::vector<float> ExampleLosses(TorchScriptPolicy& policy, const store::Store& store, const ModuleInputs& inputs,
                                 const std::vector<FrameExample>& examples, int batch_size) {
  std::vector<float> out(examples.size());
  if (examples.empty()) return out;
  torch::NoGradGuard no_grad;
  policy.Train(false);
  std::vector<size_t> index(examples.size());
  for (size_t i = 0; i < index.size(); ++i) index[i] = i;
  const size_t batches = (examples.size() + batch_size - 1) / batch_size;
  OrderedParallel<ModuleBatch>(
      batches, 2,
      [&](size_t b) {
        const size_t start = b * batch_size;
        return policy.MakeBatch(store, inputs, examples, index.data() + start,
                                std::min<size_t>(batch_size, examples.size() - start));
      },
      [&](size_t b, ModuleBatch&& batch) {
        const torch::Tensor l = policy.Loss(batch).to(torch::kFloat32).contiguous();
        std::copy(l.data_ptr<float>(), l.data_ptr<float>() + l.numel(), out.begin() + b * batch_size);
      });
  return out;
}

sim::Metrics RunModuleClosedLoop(TorchScriptPolicy& policy, const ModuleInputs& inputs,
                                 const std::vector<sim::EvalEpisode>& episodes, sim::EvalOptions options) {
  policy.Train(false);
  options.max_steps = policy.adapter().horizon;
  const SimPolicyFactory make = TorchScriptSimPolicies(policy, inputs);
  spdlog::info("closed loop: {} episodes and {} probes, {} steps each", episodes.size(), options.probes,
               options.max_steps);
  return sim::EvaluateEpisodes(episodes, options, [&](uint64_t seed) { return make(policy.adapter().dataset, seed); });
}

namespace {

// The module on PushT from PushTTestStarts, for the adapter's horizon (at most gym-pusht's 300).
sim::PushTMetrics RunModulePushT(TorchScriptPolicy& policy, const ModuleInputs& inputs, const splits::SplitsDir& sdir,
                                 const store::Store& store, const EvalOptions& opt) {
  std::string dataset, instruction;
  const std::vector<sim::PushTStart> starts =
      PushTTestStarts(sdir, store, {inputs.dataset}, opt, &instruction, &dataset);
  policy.Train(false);
  sim::PushTEvalOptions so;
  so.instruction = instruction;
  so.behaviour = PushTBehaviourCheck(sdir, store, dataset);
  so.max_steps = std::min(so.max_steps, policy.adapter().horizon);
  so.traces_dir = opt.traces_dir;
  so.traces = opt.traces;
  const SimPolicyFactory make = TorchScriptSimPolicies(policy, inputs);
  spdlog::info("closed loop (PushT): {} episodes, up to {} steps each", starts.size(), so.max_steps);
  return sim::EvaluatePushT(starts, so, [&](uint64_t seed) { return make(dataset, seed); });
}

}  // namespace

EvalReport EvaluateTorchScript(const EvalOptions& opt) {
  auto policy = TorchScriptPolicy::Load(TorchScriptModule(opt.model), opt.adapter);
  const splits::SplitsDir sdir = splits::SplitsDir::Open(opt.splits);
  auto store = sdir.OpenStore(opt.store);
  const ModuleInputs inputs = policy->InputsFor(*store);
  policy->CheckOn(*store, inputs);
  return EvaluateModule(*policy, sdir, *store, inputs, opt);
}

EvalReport EvaluateModule(TorchScriptPolicy& policy, const splits::SplitsDir& sdir, const store::Store& store,
                          const ModuleInputs& inputs, const EvalOptions& opt) {
  return EvaluateWith(
      sdir, store, {inputs.dataset}, opt,
      [&](const std::vector<FrameExample>& frames) {
        const std::vector<float> l = ExampleLosses(policy, store, inputs, frames, opt.batch_size);
        double sum = 0;
        for (float x : l) sum += x;
        OfflineScores o;
        o.frames = l.size();
        o.loss = l.empty() ? 0.0 : sum / static_cast<double>(l.size());
        return o;
      },
      [&](const std::vector<sim::EvalEpisode>& episodes, const std::string&, const sim::EvalOptions& so) {
        return RunModuleClosedLoop(policy, inputs, episodes, so);
      },
      [&] { return RunModulePushT(policy, inputs, sdir, store, opt); });
}

}  // namespace vlaf::policy
