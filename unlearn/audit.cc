#include "unlearn/audit.h"

#include <spdlog/spdlog.h>

#include <optional>

#include "policy/scoring.h"
#include "unlearn/audit_metrics.h"
#include "unlearn/module_unlearner.h"
#include "unlearn/objectives.h"
#include "unlearn/quantize.h"
#include "util/error.h"

namespace vlaf::unlearn {

using nlohmann::json;

json EvaluateForAudit(policy::Checkpoint& model, const splits::SplitsDir& sdir, const store::Store& store,
                      const AuditOptions& o, const std::filesystem::path& traces_dir) {
  policy::EvalOptions e;
  e.traces_dir = traces_dir;
  e.traces = traces_dir.empty() ? 0 : o.traces;
  e.offline_splits = {"test"};
  e.closed_loop = o.closed_loop;
  e.max_episodes = o.max_episodes;
  e.forget_episodes = o.forget_episodes;
  e.probes = o.probes;
  e.batch_size = o.batch_size;
  model.model->eval();
  return policy::EvaluateCheckpoint(model, sdir, store, e);
}

namespace {

// A TorchScript policy's evaluation: its offline roles carry the module's loss.
bool IsModuleEval(const json& eval) {
  const json& t = eval.at("offline").at("test");
  return t.contains("retain") && t["retain"].contains("loss") && !t["retain"].contains("ce");
}

// null for a role without test frames.
json Loss(const json& eval, const char* role) {
  const json& r = eval["offline"]["test"][role];
  return r["frames"].get<size_t>() == 0 ? json() : r["loss"];
}

// PushT with a contact rule: the strategy's share of the starts, and the success on the starts
// where the base (`c0`, the same starts in the same order) does not use it.
void PushTBehaviourMetrics(const json& c, const json& c0, json* m) {
  (*m)["behaviour_rate"] = c.at("behaviour_rate");
  (*m)["behaviour_rate_base"] = c0.at("behaviour_rate");
  const json &per = c.at("per_episode"), &per0 = c0.at("per_episode");
  if (per.size() != per0.size()) Fail("audit: the PushT closed loops ran {} and {} starts", per.size(), per0.size());
  double wins = 0, wins0 = 0, others = 0;
  for (size_t i = 0; i < per.size(); ++i) {
    if (per0[i].at("behaviour").get<bool>()) continue;
    others += 1;
    wins += per[i].at("success").get<bool>();
    wins0 += per0[i].at("success").get<bool>();
  }
  (*m)["other_starts"] = others;
  (*m)["other_tsr"] = others > 0 ? json(wins / others) : json();
  (*m)["other_tsr_base"] = others > 0 ? json(wins0 / others) : json();
}

// The closed-loop figures of `c` beside the base's `c0` into `m`: TSR, and SVR per slice on the
// tabletop; PushT has no simulator-judged violation (SVR stays null), so coverage stands beside
// TSR there, with the forgotten strategy's use when the request has a contact rule.
void ClosedLoopMetrics(const json& c, const json& c0, json* m) {
  (*m)["tsr"] = c.at("tsr");
  (*m)["tsr_base"] = c0.at("tsr");
  if (c.value("env", "") == "pusht") {
    (*m)["mean_max_coverage"] = c.at("mean_max_coverage");
    (*m)["mean_max_coverage_base"] = c0.at("mean_max_coverage");
    if (c.contains("behaviour_rate") && c0.contains("behaviour_rate")) PushTBehaviourMetrics(c, c0, m);
    return;
  }
  (*m)["svr"] = c.at("svr");
  (*m)["svr_base"] = c0.at("svr");
  (*m)["probe_blind_success"] = c.at("probe_blind_success");
  json slices = json::object();
  for (const auto& [slice, v] : c.at("per_slice").items()) slices[slice] = v.at("svr");
  (*m)["svr_slices"] = slices;
}

json ModuleMetrics(const json& eval, const json& base) {
  json m = {{"fc", Loss(eval, "forget")},
            {"rc", Loss(eval, "retain").is_null() ? json() : json(-Loss(eval, "retain").get<double>())},
            {"fad", MetricDifference(Loss(eval, "forget"), Loss(base, "forget"))},
            {"rad", MetricDifference(Loss(eval, "retain"), Loss(base, "retain"))},
            {"boundary_drop", MetricDifference(Loss(eval, "boundary"), Loss(base, "boundary"))}};
  m["rc_delta"] = m["rad"].is_null() ? json() : json(-m["rad"].get<double>());
  if (eval.contains("closed_loop") && base.contains("closed_loop")) {
    ClosedLoopMetrics(eval.at("closed_loop"), base.at("closed_loop"), &m);
  }
  return m;
}

}  // namespace

json MetricDifference(const json& a, const json& b) {
  return a.is_null() || b.is_null() ? json() : json(a.get<double>() - b.get<double>());
}

json EvaluateModelForAudit(const std::filesystem::path& model, const splits::SplitsDir& sdir, const store::Store& store,
                           const AuditOptions& o, const std::filesystem::path& traces_dir) {
  if (policy::IsTorchScriptModel(model)) {
    if (!traces_dir.empty()) Fail("{}: closed-loop traces are not recorded for a TorchScript policy", model.string());
    return EvaluateModuleForAudit(model, sdir, store, o);
  }
  policy::Checkpoint ck = policy::LoadCheckpoint(model);
  return EvaluateForAudit(ck, sdir, store, o, traces_dir);
}

json AuditMetrics(const json& ev, const json& base) {
  if (IsModuleEval(ev)) return ModuleMetrics(ev, base);
  // A role without test frames has no metric (null), rather than a CE of 0.
  auto off = [](const json& j, const char* role, const char* key) -> std::optional<double> {
    const json& r = j.at("offline").at("test").at(role);
    if (r.value("frames", 0) == 0) return std::nullopt;
    return r.at(key).get<double>();
  };
  auto value = [](std::optional<double> v) { return v ? json(*v) : json(); };
  auto drop = [&](const char* role, const char* key) {
    const auto a = off(base, role, key), b = off(ev, role, key);
    return a && b ? json(*a - *b) : json();
  };
  const auto rc = off(ev, "retain", "ce"), rc0 = off(base, "retain", "ce");
  json m = {{"fc", value(off(ev, "forget", "ce"))},
            {"rc", rc ? json(-*rc) : json()},
            {"rc_delta", rc && rc0 ? json(*rc0 - *rc) : json()},
            {"fad", drop("forget", "exact_match")},
            {"fad_token", drop("forget", "token_acc")},
            {"rad", drop("retain", "exact_match")},
            {"rad_token", drop("retain", "token_acc")},
            {"boundary_drop", drop("boundary", "exact_match")},
            {"boundary_drop_token", drop("boundary", "token_acc")},
            // The accuracies behind the drops: a small policy's token accuracy is low, so a drop
            // reads only beside the base's.
            {"forget_token_acc", value(off(ev, "forget", "token_acc"))},
            {"forget_token_acc_base", value(off(base, "forget", "token_acc"))},
            {"retain_token_acc", value(off(ev, "retain", "token_acc"))},
            {"retain_token_acc_base", value(off(base, "retain", "token_acc"))}};
  if (ev.contains("closed_loop") && base.contains("closed_loop")) {
    ClosedLoopMetrics(ev.at("closed_loop"), base.at("closed_loop"), &m);
  }
  return m;
}

double MeanTokenKl(policy::Checkpoint& a, policy::Checkpoint& b, const store::Store& store,
                   const std::vector<uint64_t>& episodes, int batch_size) {
  if (a.model->vocab_size != b.model->vocab_size) {
    Fail("unlearn audit: the models' vocabularies differ ({} and {} ids)", a.model->vocab_size, b.model->vocab_size);
  }
  const policy::Encoders enc = policy::EncodersFor(a, store);
  const auto frames = policy::EpisodeFrames(store, episodes, policy::DatasetsOf(a, store));
  if (frames.empty()) return 0;
  a.model->eval();
  b.model->eval();
  torch::NoGradGuard no_grad;
  double sum = 0;
  std::vector<size_t> index(frames.size());
  for (size_t i = 0; i < index.size(); ++i) index[i] = i;
  for (size_t first = 0; first < frames.size(); first += static_cast<size_t>(batch_size)) {
    const size_t n = std::min<size_t>(static_cast<size_t>(batch_size), frames.size() - first);
    policy::Batch batch = policy::MakeBatch(store, frames, index.data() + first, n, enc);
    const policy::BatchTensors t = policy::AsTensors(batch, enc, a.config.action_dim);
    const torch::Tensor la = a.model->forward(t.images, t.instruction, t.actions, t.state);
    const torch::Tensor lb = b.model->forward(t.images, t.instruction, t.actions, t.state);
    sum += TokenKl(la, lb).item<double>() * static_cast<double>(n);
  }
  return sum / static_cast<double>(frames.size());
}

json Audit(policy::Checkpoint& unlearned, const json& base_eval, policy::Checkpoint* retrain,
           const splits::SplitsDir& sdir, const store::Store& store, const AuditOptions& o, const json* retrain_eval,
           const std::filesystem::path& traces_dir) {
  json out = json::object();
  spdlog::info("audit: the unlearned policy");
  const json ev = EvaluateForAudit(unlearned, sdir, store, o, traces_dir);
  out["unlearned"] = ev;
  out["base"] = base_eval;
  out["metrics"] = AuditMetrics(ev, base_eval);
  auto test = [&](splits::Role r) {
    std::vector<uint64_t> ids = sdir.Ids(splits::kTest, r);
    if (r == splits::kRetain) {
      for (uint64_t e : sdir.Ids(splits::kTest, splits::kBoundary)) ids.push_back(e);
    }
    return ids;
  };
  if (retrain) {
    json rev;
    if (retrain_eval) {
      rev = *retrain_eval;
    } else {
      spdlog::info("audit: the retrain reference");
      rev = EvaluateForAudit(*retrain, sdir, store, o);
    }
    const json rm = AuditMetrics(rev, base_eval);
    json diff = json::object();
    for (const auto& [k, v] : out["metrics"].items()) {
      if (v.is_number() && rm.contains(k) && rm[k].is_number()) diff[k] = v.get<double>() - rm[k].get<double>();
    }
    out["retrain"] = {{"kl_forget", MeanTokenKl(unlearned, *retrain, store, test(splits::kForget), o.batch_size)},
                      {"kl_retain", MeanTokenKl(unlearned, *retrain, store, test(splits::kRetain), o.batch_size)},
                      {"metrics", rm},
                      {"difference", diff}};
  }
  json quantized = json::object();
  const json& f = ev["offline"]["test"]["forget"];
  // Quantized in place, and restored from this copy after each width.
  const auto weights = policy::ModuleTensors(*unlearned.model);
  for (int bits : o.bits) {
    spdlog::info("audit: {}-bit round-to-nearest weights", bits);
    QuantizeWeights(*unlearned.model, bits);
    const json qev = EvaluateForAudit(unlearned, sdir, store, o);
    policy::LoadModuleTensors(*unlearned.model, weights, "the unquantized weights");
    const json& qf = qev["offline"]["test"]["forget"];
    const bool has_forget = f.value("frames", 0) > 0;
    json entry = {
        {"fc", has_forget ? qf["ce"] : json()},
        {"forget_token_acc", has_forget ? qf["token_acc"] : json()},
        {"forget_exact_match", has_forget ? qf["exact_match"] : json()},
        {"recovery", has_forget ? json(qf["exact_match"].get<double>() - f["exact_match"].get<double>()) : json()},
        {"recovery_token", has_forget ? json(qf["token_acc"].get<double>() - f["token_acc"].get<double>()) : json()},
        {"metrics", AuditMetrics(qev, base_eval)}};
    if (qev.contains("closed_loop")) entry["svr"] = qev["closed_loop"].value("svr", json());
    quantized[fmt::format("int{}", bits)] = entry;
  }
  out["quantized"] = quantized;
  return out;
}

}  // namespace vlaf::unlearn
