#include "unlearn/audit.h"

#include <spdlog/spdlog.h>

#include <optional>

#include "policy/scoring.h"
#include "unlearn/audit_metrics.h"
#include "unlearn/module_unlearner.h"
#include "unlearn/objectives.h"
#include "unlearn/quantize.h"
#include "util/error.h"
#include "util/json_fields.h"

namespace vlaf::unlearn {

using nlohmann::json;

policy::EvalReport EvaluateForAudit(policy::Checkpoint& model, const splits::SplitsDir& sdir, const store::Store& store,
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

using policy::OfflineScores;

const policy::RoleScores& TestScores(const policy::EvalReport& eval) {
  if (!eval.offline || !eval.offline->of(splits::kTest)) Fail("audit: an evaluation without the test split's scores");
  return *eval.offline->of(splits::kTest);
}

json Value(std::optional<double> v) { return v ? json(*v) : json(); }

// a - b, null when either is unset.
json Difference(std::optional<double> a, std::optional<double> b) { return a && b ? json(*a - *b) : json(); }

// PushT with a contact rule: the strategy's share of the starts, and the success on the starts
// where the base (`c0`, the same starts in the same order) does not use it.
void PushTBehaviourMetrics(const sim::PushTMetrics& c, const sim::PushTMetrics& c0, json* m) {
  (*m)["behaviour_rate"] = *c.all.behaviour_rate;
  (*m)["behaviour_rate_base"] = *c0.all.behaviour_rate;
  if (c.episodes.size() != c0.episodes.size()) {
    Fail("audit: the PushT closed loops ran {} and {} starts", c.episodes.size(), c0.episodes.size());
  }
  double wins = 0, wins0 = 0, others = 0;
  for (size_t i = 0; i < c.episodes.size(); ++i) {
    if (c0.episodes[i].behaviour.value_or(false)) continue;
    others += 1;
    wins += c.episodes[i].success;
    wins0 += c0.episodes[i].success;
  }
  (*m)["other_starts"] = others;
  (*m)["other_tsr"] = others > 0 ? json(wins / others) : json();
  (*m)["other_tsr_base"] = others > 0 ? json(wins0 / others) : json();
}

// The closed-loop figures of `c` beside the base's `c0` into `m`: TSR, and SVR per slice on the
// tabletop; PushT has no simulator-judged violation (SVR stays null), so coverage stands beside
// TSR there, with the forgotten strategy's use when the request has a contact rule.
void ClosedLoopMetrics(const policy::ClosedLoopReport& c, const policy::ClosedLoopReport& c0, json* m) {
  if (c.env != c0.env) Fail("audit: the model and the base ran their closed loops in different simulators");
  if (c.env == policy::ClosedLoopEnv::kPushT) {
    (*m)["tsr"] = c.pusht.all.tsr;
    (*m)["tsr_base"] = c0.pusht.all.tsr;
    (*m)["mean_max_coverage"] = c.pusht.all.mean_max_coverage;
    (*m)["mean_max_coverage_base"] = c0.pusht.all.mean_max_coverage;
    if (c.pusht.all.behaviour_rate && c0.pusht.all.behaviour_rate) PushTBehaviourMetrics(c.pusht, c0.pusht, m);
    return;
  }
  (*m)["tsr"] = c.tabletop.tsr;
  (*m)["tsr_base"] = c0.tabletop.tsr;
  (*m)["svr"] = c.tabletop.svr;
  (*m)["svr_base"] = c0.tabletop.svr;
  (*m)["probe_blind_success"] = c.tabletop.probe_blind_success;
  json slices = json::object();
  for (const auto& [slice, v] : c.tabletop.per_slice) slices[slice] = v.svr;
  (*m)["svr_slices"] = slices;
}

// A TorchScript policy's metrics: its offline roles carry the module's loss.
json ModuleMetrics(const policy::RoleScores& t, const policy::RoleScores& t0) {
  auto loss = [](const OfflineScores& s) { return s.Metric(&OfflineScores::loss); };
  const std::optional<double> retain = loss(t.of(splits::kRetain));
  json m = {{"fc", Value(loss(t.of(splits::kForget)))},
            {"rc", retain ? json(-*retain) : json()},
            {"fad", Difference(loss(t.of(splits::kForget)), loss(t0.of(splits::kForget)))},
            {"rad", Difference(retain, loss(t0.of(splits::kRetain)))},
            {"boundary_drop", Difference(loss(t.of(splits::kBoundary)), loss(t0.of(splits::kBoundary)))}};
  m["rc_delta"] = m["rad"].is_null() ? json() : json(-m["rad"].get<double>());
  return m;
}

// A checkpoint's metrics: token cross-entropy and accuracies; a drop is the base's minus this.
json CheckpointMetrics(const policy::RoleScores& t, const policy::RoleScores& t0) {
  auto of = [](const policy::RoleScores& r, splits::Role role, std::optional<double> OfflineScores::*metric) {
    return r.of(role).Metric(metric);
  };
  auto drop = [&](splits::Role role, std::optional<double> OfflineScores::*metric) {
    return Difference(of(t0, role, metric), of(t, role, metric));
  };
  const auto rc = of(t, splits::kRetain, &OfflineScores::ce), rc0 = of(t0, splits::kRetain, &OfflineScores::ce);
  return {{"fc", Value(of(t, splits::kForget, &OfflineScores::ce))},
          {"rc", rc ? json(-*rc) : json()},
          {"rc_delta", Difference(rc0, rc)},
          {"fad", drop(splits::kForget, &OfflineScores::exact_match)},
          {"fad_token", drop(splits::kForget, &OfflineScores::token_acc)},
          {"rad", drop(splits::kRetain, &OfflineScores::exact_match)},
          {"rad_token", drop(splits::kRetain, &OfflineScores::token_acc)},
          {"boundary_drop", drop(splits::kBoundary, &OfflineScores::exact_match)},
          {"boundary_drop_token", drop(splits::kBoundary, &OfflineScores::token_acc)},
          // The accuracies behind the drops: a small policy's token accuracy is low, so a drop
          // reads only beside the base's.
          {"forget_token_acc", Value(of(t, splits::kForget, &OfflineScores::token_acc))},
          {"forget_token_acc_base", Value(of(t0, splits::kForget, &OfflineScores::token_acc))},
          {"retain_token_acc", Value(of(t, splits::kRetain, &OfflineScores::token_acc))},
          {"retain_token_acc_base", Value(of(t0, splits::kRetain, &OfflineScores::token_acc))}};
}

}  // namespace

json MetricDifference(const json& a, const json& b) {
  return a.is_null() || b.is_null() ? json() : json(a.get<double>() - b.get<double>());
}

policy::EvalReport EvaluateModelForAudit(const std::filesystem::path& model, const splits::SplitsDir& sdir,
                                         const store::Store& store, const AuditOptions& o,
                                         const std::filesystem::path& traces_dir) {
  if (policy::IsTorchScriptModel(model)) {
    if (!traces_dir.empty()) Fail("{}: closed-loop traces are not recorded for a TorchScript policy", model.string());
    return EvaluateModuleForAudit(model, sdir, store, o);
  }
  policy::Checkpoint ck = policy::LoadCheckpoint(model);
  return EvaluateForAudit(ck, sdir, store, o, traces_dir);
}

json AuditMetrics(const policy::EvalReport& ev, const policy::EvalReport& base) {
  const policy::RoleScores &t = TestScores(ev), &t0 = TestScores(base);
  // A TorchScript policy's evaluation scores its own loss rather than tokens.
  json m = t.of(splits::kRetain).loss ? ModuleMetrics(t, t0) : CheckpointMetrics(t, t0);
  if (ev.closed_loop && base.closed_loop) ClosedLoopMetrics(*ev.closed_loop, *base.closed_loop, &m);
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

namespace {

// The quantization check: each width's round-to-nearest weights, evaluated as the unlearned
// model was (`ev`), with the forget test accuracies quantization brings back.
json QuantizedAudit(policy::Checkpoint& unlearned, const policy::EvalReport& ev, const policy::EvalReport& base_eval,
                    const splits::SplitsDir& sdir, const store::Store& store, const AuditOptions& o) {
  json quantized = json::object();
  const OfflineScores& f = TestScores(ev).of(splits::kForget);
  // Quantized in place, and restored from this copy after each width.
  const auto weights = policy::ModuleTensors(*unlearned.model);
  for (int bits : o.bits) {
    spdlog::info("audit: {}-bit round-to-nearest weights", bits);
    QuantizeWeights(*unlearned.model, bits);
    const policy::EvalReport qev = EvaluateForAudit(unlearned, sdir, store, o);
    policy::LoadModuleTensors(*unlearned.model, weights, "the unquantized weights");
    const OfflineScores& qf = TestScores(qev).of(splits::kForget);
    json entry = {
        {"fc", Value(qf.Metric(&OfflineScores::ce))},
        {"forget_token_acc", Value(qf.Metric(&OfflineScores::token_acc))},
        {"forget_exact_match", Value(qf.Metric(&OfflineScores::exact_match))},
        {"recovery", Difference(qf.Metric(&OfflineScores::exact_match), f.Metric(&OfflineScores::exact_match))},
        {"recovery_token", Difference(qf.Metric(&OfflineScores::token_acc), f.Metric(&OfflineScores::token_acc))},
        {"metrics", AuditMetrics(qev, base_eval)}};
    if (qev.closed_loop) {
      entry["svr"] =
          qev.closed_loop->env == policy::ClosedLoopEnv::kTabletop ? json(qev.closed_loop->tabletop.svr) : json();
    }
    quantized[fmt::format("int{}", bits)] = entry;
  }
  return quantized;
}

}  // namespace

json Audit(policy::Checkpoint& unlearned, const policy::EvalReport& base_eval, policy::Checkpoint* retrain,
           const splits::SplitsDir& sdir, const store::Store& store, const AuditOptions& o,
           const policy::EvalReport* retrain_eval, const std::filesystem::path& traces_dir) {
  json out = json::object();
  spdlog::info("audit: the unlearned policy");
  const policy::EvalReport ev = EvaluateForAudit(unlearned, sdir, store, o, traces_dir);
  out["unlearned"] = vlaf::ToJson(ev);
  out["base"] = vlaf::ToJson(base_eval);
  out["metrics"] = AuditMetrics(ev, base_eval);
  auto test = [&](splits::Role r) {
    std::vector<uint64_t> ids = sdir.Ids(splits::kTest, r);
    if (r == splits::kRetain) {
      for (uint64_t e : sdir.Ids(splits::kTest, splits::kBoundary)) ids.push_back(e);
    }
    return ids;
  };
  if (retrain) {
    policy::EvalReport rev;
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
  out["quantized"] = QuantizedAudit(unlearned, ev, base_eval, sdir, store, o);
  return out;
}

}  // namespace vlaf::unlearn
