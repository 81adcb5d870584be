#include "unlearn/audit.h"

#include <spdlog/spdlog.h>

#include <map>
#include <optional>
#include <string>

#include "policy/scoring.h"
#include "unlearn/audit_metrics.h"
#include "unlearn/module_unlearner.h"
#include "unlearn/objectives.h"
#include "unlearn/quantize.h"
#include "util/error.h"

namespace vlaf::unlearn {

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

// a - b, unset when either is.
std::optional<double> Difference(std::optional<double> a, std::optional<double> b) {
  return a && b ? std::optional(*a - *b) : std::nullopt;
}

std::optional<double> Negated(std::optional<double> v) { return v ? std::optional(-*v) : std::nullopt; }

// PushT with a contact rule: the strategy's share of the starts, and the success on the starts
// where the base (`c0`, the same starts in the same order) does not use it.
void PushTBehaviourMetrics(const sim::PushTMetrics& c, const sim::PushTMetrics& c0, AuditRow* m) {
  m->behaviour_rate = c.all.behaviour_rate;
  m->behaviour_rate_base = c0.all.behaviour_rate;
  if (c.episodes.size() != c0.episodes.size()) {
    Fail("audit: the PushT closed loops ran {} and {} starts", c.episodes.size(), c0.episodes.size());
  }
  int64_t others = 0;
  double wins = 0, wins0 = 0;
  for (size_t i = 0; i < c.episodes.size(); ++i) {
    if (c0.episodes[i].behaviour.value_or(false)) continue;
    others += 1;
    wins += c.episodes[i].success;
    wins0 += c0.episodes[i].success;
  }
  m->other_starts = others;
  if (others > 0) {
    m->other_tsr = wins / static_cast<double>(others);
    m->other_tsr_base = wins0 / static_cast<double>(others);
  }
}

// The closed-loop figures of `c` beside the base's `c0` into `m`: TSR, and SVR per slice on the
// tabletop; PushT has no simulator-judged violation (SVR stays unset), so coverage stands beside
// TSR there, with the forgotten strategy's use when the request has a contact rule.
void ClosedLoopMetrics(const policy::ClosedLoopReport& c, const policy::ClosedLoopReport& c0, AuditRow* m) {
  if (c.env != c0.env) Fail("audit: the model and the base ran their closed loops in different simulators");
  if (c.env == policy::ClosedLoopEnv::kPushT) {
    m->tsr = c.pusht.all.tsr;
    m->tsr_base = c0.pusht.all.tsr;
    m->mean_max_coverage = c.pusht.all.mean_max_coverage;
    m->mean_max_coverage_base = c0.pusht.all.mean_max_coverage;
    if (c.pusht.all.behaviour_rate && c0.pusht.all.behaviour_rate) PushTBehaviourMetrics(c.pusht, c0.pusht, m);
    return;
  }
  m->tsr = c.tabletop.tsr;
  m->tsr_base = c0.tabletop.tsr;
  m->svr = c.tabletop.svr;
  m->svr_base = c0.tabletop.svr;
  m->probe_blind_success = c.tabletop.probe_blind_success;
  for (const auto& [slice, v] : c.tabletop.per_slice) m->svr_slices[slice] = v.svr;
}

// A TorchScript policy's metrics: its offline roles carry the module's loss.
AuditRow ModuleMetrics(const policy::RoleScores& t, const policy::RoleScores& t0) {
  auto loss = [](const OfflineScores& s) { return s.Metric(&OfflineScores::loss); };
  AuditRow m;
  m.fc = loss(t.of(splits::kForget));
  m.rc = Negated(loss(t.of(splits::kRetain)));
  m.fad = Difference(loss(t.of(splits::kForget)), loss(t0.of(splits::kForget)));
  m.rad = Difference(loss(t.of(splits::kRetain)), loss(t0.of(splits::kRetain)));
  m.rc_delta = Negated(m.rad);
  m.boundary_drop = Difference(loss(t.of(splits::kBoundary)), loss(t0.of(splits::kBoundary)));
  return m;
}

// A checkpoint's metrics: token cross-entropy and accuracies; a drop is the base's minus this.
AuditRow CheckpointMetrics(const policy::RoleScores& t, const policy::RoleScores& t0) {
  auto of = [](const policy::RoleScores& r, splits::Role role, std::optional<double> OfflineScores::*metric) {
    return r.of(role).Metric(metric);
  };
  auto drop = [&](splits::Role role, std::optional<double> OfflineScores::*metric) {
    return Difference(of(t0, role, metric), of(t, role, metric));
  };
  AuditRow m;
  m.fc = of(t, splits::kForget, &OfflineScores::ce);
  m.rc = Negated(of(t, splits::kRetain, &OfflineScores::ce));
  m.rc_delta = Difference(of(t0, splits::kRetain, &OfflineScores::ce), of(t, splits::kRetain, &OfflineScores::ce));
  m.fad = drop(splits::kForget, &OfflineScores::exact_match);
  m.fad_token = drop(splits::kForget, &OfflineScores::token_acc);
  m.rad = drop(splits::kRetain, &OfflineScores::exact_match);
  m.rad_token = drop(splits::kRetain, &OfflineScores::token_acc);
  m.boundary_drop = drop(splits::kBoundary, &OfflineScores::exact_match);
  m.boundary_drop_token = drop(splits::kBoundary, &OfflineScores::token_acc);
  // The accuracies behind the drops: a small policy's token accuracy is low, so a drop reads
  // only beside the base's.
  m.forget_token_acc = of(t, splits::kForget, &OfflineScores::token_acc);
  m.forget_token_acc_base = of(t0, splits::kForget, &OfflineScores::token_acc);
  m.retain_token_acc = of(t, splits::kRetain, &OfflineScores::token_acc);
  m.retain_token_acc_base = of(t0, splits::kRetain, &OfflineScores::token_acc);
  return m;
}

}  // namespace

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

AuditRow AuditMetrics(const policy::EvalReport& ev, const policy::EvalReport& base) {
  const policy::RoleScores &t = TestScores(ev), &t0 = TestScores(base);
  // A TorchScript policy's evaluation scores its own loss rather than tokens.
  AuditRow m = t.of(splits::kRetain).loss ? ModuleMetrics(t, t0) : CheckpointMetrics(t, t0);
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
std::map<std::string, QuantizedRow> QuantizedAudit(policy::Checkpoint& unlearned, const policy::EvalReport& ev,
                                                   const policy::EvalReport& base_eval, const splits::SplitsDir& sdir,
                                                   const store::Store& store, const AuditOptions& o) {
  std::map<std::string, QuantizedRow> quantized;
  const OfflineScores& f = TestScores(ev).of(splits::kForget);
  // Quantized in place, and restored from this copy after each width.
  const auto weights = policy::ModuleTensors(*unlearned.model);
  for (int bits : o.bits) {
    spdlog::info("audit: {}-bit round-to-nearest weights", bits);
    QuantizeWeights(*unlearned.model, bits);
    const policy::EvalReport qev = EvaluateForAudit(unlearned, sdir, store, o);
    policy::LoadModuleTensors(*unlearned.model, weights, "the unquantized weights");
    const OfflineScores& qf = TestScores(qev).of(splits::kForget);
    QuantizedRow q;
    q.fc = qf.Metric(&OfflineScores::ce);
    q.forget_token_acc = qf.Metric(&OfflineScores::token_acc);
    q.forget_exact_match = qf.Metric(&OfflineScores::exact_match);
    q.recovery = Difference(qf.Metric(&OfflineScores::exact_match), f.Metric(&OfflineScores::exact_match));
    q.recovery_token = Difference(qf.Metric(&OfflineScores::token_acc), f.Metric(&OfflineScores::token_acc));
    q.metrics = AuditMetrics(qev, base_eval);
    q.svr = q.metrics.svr;
    quantized[fmt::format("int{}", bits)] = q;
  }
  return quantized;
}

}  // namespace

AuditReport Audit(policy::Checkpoint& unlearned, const policy::EvalReport& base_eval, policy::Checkpoint* retrain,
                  const splits::SplitsDir& sdir, const store::Store& store, const AuditOptions& o,
                  const policy::EvalReport* retrain_eval, const std::filesystem::path& traces_dir) {
  AuditReport out;
  spdlog::info("audit: the unlearned policy");
  out.unlearned = EvaluateForAudit(unlearned, sdir, store, o, traces_dir);
  out.base = base_eval;
  out.metrics = AuditMetrics(out.unlearned, base_eval);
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
    RetrainAudit r;
    r.kl_forget = MeanTokenKl(unlearned, *retrain, store, test(splits::kForget), o.batch_size);
    r.kl_retain = MeanTokenKl(unlearned, *retrain, store, test(splits::kRetain), o.batch_size);
    r.metrics = AuditMetrics(rev, base_eval);
    r.difference = out.metrics.Minus(r.metrics);
    out.retrain = r;
  }
  out.quantized = QuantizedAudit(unlearned, out.unlearned, base_eval, sdir, store, o);
  return out;
}

}  // namespace vlaf::unlearn
