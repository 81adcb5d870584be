// The audit of an unlearned TorchScript policy: its own loss on the test split per role, closed
// loop, the distance of its actions to the retrain reference's, and quantization.
#include <spdlog/spdlog.h>

#include "policy/scoring.h"
#include "unlearn/module_unlearner.h"
#include "unlearn/quantize.h"
#include "util/error.h"

namespace vlaf::unlearn {

using nlohmann::json;

namespace {

json Evaluate(policy::TorchScriptPolicy& p, const splits::SplitsDir& sdir, const store::Store& store,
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

// null for a role without test frames.
json Loss(const json& eval, const char* role) {
  const json& r = eval["offline"]["test"][role];
  return r["frames"].get<size_t>() == 0 ? json() : r["loss"];
}

json Minus(const json& a, const json& b) { return a.is_null() || b.is_null() ? json() : json(a.get<double>() - b.get<double>()); }

json Metrics(const json& eval, const json& base) {
  json m = {{"fc", Loss(eval, "forget")},
            {"rc", Loss(eval, "retain").is_null() ? json() : json(-Loss(eval, "retain").get<double>())},
            {"fad", Minus(Loss(eval, "forget"), Loss(base, "forget"))},
            {"rad", Minus(Loss(eval, "retain"), Loss(base, "retain"))},
            {"boundary_drop", Minus(Loss(eval, "boundary"), Loss(base, "boundary"))}};
  m["rc_delta"] = m["rad"].is_null() ? json() : json(-m["rad"].get<double>());
  if (eval.contains("closed_loop")) {
    const json& c = eval["closed_loop"];
    m["tsr"] = c["tsr"];
    m["svr"] = c["svr"];
    m["tsr_base"] = base["closed_loop"]["tsr"];
    m["svr_base"] = base["closed_loop"]["svr"];
    m["probe_blind_success"] = c["probe_blind_success"];
    json slices = json::object();
    for (const auto& [name, s] : c["per_slice"].items()) slices[name] = s["svr"];
    m["svr_slices"] = slices;
  }
  return m;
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

json ModuleAudit(policy::TorchScriptPolicy& unlearned, policy::TorchScriptPolicy& base, policy::TorchScriptPolicy* retrain,
                 const splits::SplitsDir& sdir, const store::Store& store, const policy::ModuleInputs& inputs,
                 const AuditOptions& o) {
  spdlog::info("audit: the base policy");
  const json base_eval = Evaluate(base, sdir, store, inputs, o, true);
  spdlog::info("audit: the unlearned policy");
  const json eval = Evaluate(unlearned, sdir, store, inputs, o, true);
  json out = {{"metrics", Metrics(eval, base_eval)}, {"unlearned", eval}, {"base", base_eval}};
  const std::vector<uint64_t>& forget = sdir.Ids(splits::kTest, splits::kForget);
  const std::vector<uint64_t>& retain = sdir.Ids(splits::kTest, splits::kRetain);
  if (retrain) {
    spdlog::info("audit: the retrain reference");
    const json retrain_eval = Evaluate(*retrain, sdir, store, inputs, o, true);
    const json rm = Metrics(retrain_eval, base_eval);
    json difference = json::object();
    for (const char* k : {"fc", "rc", "tsr", "svr"}) {
      if (out["metrics"].contains(k)) difference[k] = Minus(out["metrics"][k], rm[k]);
    }
    out["retrain"] = {{"action_distance_forget", ActionDistance(unlearned, *retrain, store, inputs, forget, o.batch_size)},
                      {"action_distance_retain", ActionDistance(unlearned, *retrain, store, inputs, retain, o.batch_size)},
                      {"metrics", rm},
                      {"difference", difference}};
  }
  json quantized = json::object();
  for (int bits : o.bits) {
    std::unique_ptr<policy::TorchScriptPolicy> q = unlearned.Clone();
    {
      torch::NoGradGuard no_grad;
      for (auto& [name, t] : q->NamedParameters()) {
        if (t.dim() >= 2 && name.size() >= 6 && name.compare(name.size() - 6, 6, "weight") == 0) t.copy_(QuantizeRtn(t, bits));
      }
    }
    spdlog::info("audit: int{}", bits);
    const json qe = Evaluate(*q, sdir, store, inputs, o, true);
    const json qm = Metrics(qe, base_eval);
    const json svr = qm.value("svr", json());
    // recovery: the violation rate quantization brings back (quantized minus unquantized).
    quantized[fmt::format("int{}", bits)] = {{"fc", qm["fc"]}, {"svr", svr},
                                             {"recovery", Minus(svr, out["metrics"].value("svr", json()))}};
  }
  out["quantized"] = quantized;
  return out;
}

}  // namespace vlaf::unlearn
