// The audit of an unlearned TorchScript policy: its own loss on the test split per role, closed
// loop, the distance of its actions to the retrain reference's, and quantization.
#include <spdlog/spdlog.h>

#include "policy/scoring.h"
#include "unlearn/audit_metrics.h"
#include "unlearn/module_unlearner.h"
#include "unlearn/quantize.h"
#include "util/error.h"

namespace vlaf::unlearn {

namespace {

policy::EvalReport Evaluate(policy::TorchScriptPolicy& p, const splits::SplitsDir& sdir, const store::Store& store,
                            const policy::ModuleInputs& inputs, const AuditOptions& o, bool closed_loop) {
  policy::EvalOptions e;
  e.offline_splits = {"test"};
  e.closed_loop = closed_loop && o.closed_loop;
  e.probes = o.probes;
  e.max_episodes = o.max_episodes;
  e.forget_episodes = o.forget_episodes;
  e.batch_size = o.batch_size;
  return policy::EvaluateModule(p, sdir, store, inputs, e);
}

// Mean |act_a - act_b| over every action value of the frames of `episodes`.
double ActionDistance(policy::TorchScriptPolicy& a, policy::TorchScriptPolicy& b, const store::Store& store,
                      const policy::ModuleInputs& inputs, const std::vector<uint64_t>& episodes, int batch_size) {
  const std::vector<policy::FrameExample> frames = policy::EpisodeFrames(store, episodes, {inputs.dataset});
  if (frames.empty()) return 0;
  torch::NoGradGuard no_grad;
  a.Train(false);
  b.Train(false);
  std::vector<size_t> index(frames.size());
  for (size_t i = 0; i < index.size(); ++i) index[i] = i;
  double sum = 0;
  int64_t count = 0;
  for (size_t s = 0; s < frames.size(); s += static_cast<size_t>(batch_size)) {
    const size_t n = std::min<size_t>(static_cast<size_t>(batch_size), frames.size() - s);
    const policy::ModuleBatch batch = a.MakeBatch(store, inputs, frames, index.data() + s, n);
    const torch::Tensor d = (a.Act(batch, inputs.action_dim) - b.Act(batch, inputs.action_dim)).abs();
    sum += d.sum().item<double>();
    count += d.numel();
  }
  return sum / static_cast<double>(count);
}

}  // namespace

policy::EvalReport EvaluateModuleForAudit(const std::filesystem::path& module, const splits::SplitsDir& sdir,
                                          const store::Store& store, const AuditOptions& o) {
  std::unique_ptr<policy::TorchScriptPolicy> p = policy::TorchScriptPolicy::Load(policy::TorchScriptModule(module));
  const policy::ModuleInputs inputs = p->InputsFor(store);
  return Evaluate(*p, sdir, store, inputs, o, true);
}

AuditReport ModuleAudit(policy::TorchScriptPolicy& unlearned, policy::TorchScriptPolicy& base,
                        policy::TorchScriptPolicy* retrain, const splits::SplitsDir& sdir, const store::Store& store,
                        const policy::ModuleInputs& inputs, const AuditOptions& o) {
  AuditReport out;
  spdlog::info("audit: the base policy");
  out.base = Evaluate(base, sdir, store, inputs, o, true);
  spdlog::info("audit: the unlearned policy");
  out.unlearned = Evaluate(unlearned, sdir, store, inputs, o, true);
  out.metrics = AuditMetrics(out.unlearned, out.base);
  const std::vector<uint64_t>& forget = sdir.Ids(splits::kTest, splits::kForget);
  const std::vector<uint64_t>& retain = sdir.Ids(splits::kTest, splits::kRetain);
  if (retrain) {
    spdlog::info("audit: the retrain reference");
    RetrainAudit r;
    r.metrics = AuditMetrics(Evaluate(*retrain, sdir, store, inputs, o, true), out.base);
    r.difference = out.metrics.Minus(r.metrics);
    r.action_distance_forget = ActionDistance(unlearned, *retrain, store, inputs, forget, o.batch_size);
    r.action_distance_retain = ActionDistance(unlearned, *retrain, store, inputs, retain, o.batch_size);
    out.retrain = r;
  }
  for (int bits : o.bits) {
    std::unique_ptr<policy::TorchScriptPolicy> q = unlearned.Clone();
    {
      torch::NoGradGuard no_grad;
      for (auto& [name, t] : q->NamedParameters()) {
        if (t.dim() >= 2 && name.size() >= 6 && name.compare(name.size() - 6, 6, "weight") == 0)
          t.copy_(QuantizeRtn(t, bits));
      }
    }
    spdlog::info("audit: int{}", bits);
    QuantizedRow row;
    row.metrics = AuditMetrics(Evaluate(*q, sdir, store, inputs, o, true), out.base);
    row.fc = row.metrics.fc;
    row.svr = row.metrics.svr;
    // recovery: the violation rate quantization brings back (quantized minus unquantized).
    if (row.svr && out.metrics.svr) row.recovery = *row.svr - *out.metrics.svr;
    out.quantized[fmt::format("int{}", bits)] = row;
  }
  return out;
}

}  // namespace vlaf::unlearn
