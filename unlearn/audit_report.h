// The audit of an unlearning run, typed: `RUN/audit.json` (docs/unlearn.md, "The audit"), what
// Audit and ModuleAudit return and UnlearnRunDir reads back. One Fields walk per struct writes
// and reads it (util/json_fields.h), so a metric that does not apply (a role without test
// frames, a closed-loop figure of another simulator or of an audit without a closed loop) is an
// unset optional: left out of the file, and unset when read. Torch-free.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "policy/eval_report.h"
#include "unlearn/unlearn_config.h"

namespace vlaf::unlearn {

// The paper's metrics of one model against the base (AuditMetrics, unlearn/audit_metrics.h).
struct AuditRow {
  std::optional<double> fc, rc, rc_delta;
  std::optional<double> fad, fad_token, rad, rad_token, boundary_drop, boundary_drop_token;
  std::optional<double> forget_token_acc, forget_token_acc_base, retain_token_acc, retain_token_acc_base;
  std::optional<double> tsr, svr, tsr_base, svr_base, probe_blind_success;
  std::optional<double> mean_max_coverage, mean_max_coverage_base;  // PushT closed loop only
  // PushT with a contact rule: the share of starts on which the forgotten strategy is used, and
  // the TSR on the `other_starts` where the base does not use it.
  std::optional<double> behaviour_rate, behaviour_rate_base, other_tsr, other_tsr_base;
  std::optional<int64_t> other_starts;
  std::map<std::string, std::optional<double>> svr_slices;  // tabletop closed loop: per planted slice

  // The same row without the drops against the base (the base's own row: they are 0 by definition).
  AuditRow WithoutDrops() const;
  // Each metric of this row minus `reference`'s, set where both are (other_starts is a count,
  // not a metric, and is left unset).
  AuditRow Minus(const AuditRow& reference) const;
};

template <typename Visit>
void Fields(AuditRow& r, Visit&& v) {
  v("fc", r.fc);
  v("rc", r.rc);
  v("rc_delta", r.rc_delta);
  v("fad", r.fad);
  v("fad_token", r.fad_token);
  v("rad", r.rad);
  v("rad_token", r.rad_token);
  v("boundary_drop", r.boundary_drop);
  v("boundary_drop_token", r.boundary_drop_token);
  v("forget_token_acc", r.forget_token_acc);
  v("forget_token_acc_base", r.forget_token_acc_base);
  v("retain_token_acc", r.retain_token_acc);
  v("retain_token_acc_base", r.retain_token_acc_base);
  v("tsr", r.tsr);
  v("svr", r.svr);
  v("tsr_base", r.tsr_base);
  v("svr_base", r.svr_base);
  v("probe_blind_success", r.probe_blind_success);
  v("mean_max_coverage", r.mean_max_coverage);
  v("mean_max_coverage_base", r.mean_max_coverage_base);
  v("behaviour_rate", r.behaviour_rate);
  v("behaviour_rate_base", r.behaviour_rate_base);
  v("other_tsr", r.other_tsr);
  v("other_tsr_base", r.other_tsr_base);
  v("other_starts", r.other_starts);
  v("svr_slices", r.svr_slices);
}

// The audit of the model with its weights quantized to one width. `recovery` is what
// quantization brings back (quantized minus unquantized): the built-in policy's forget
// exact-match accuracy (with `recovery_token` its token accuracy), a TorchScript policy's SVR.
struct QuantizedRow {
  std::optional<double> fc, svr, recovery, recovery_token;
  std::optional<double> forget_token_acc, forget_exact_match;  // the built-in policy
  AuditRow metrics;                                            // the quantized model against the base
};

template <typename Visit>
void Fields(QuantizedRow& q, Visit&& v) {
  v("fc", q.fc);
  v("svr", q.svr);
  v("recovery", q.recovery);
  v("recovery_token", q.recovery_token);
  v("forget_token_acc", q.forget_token_acc);
  v("forget_exact_match", q.forget_exact_match);
  v("metrics", q.metrics);
}

// The unlearned model against the retrain-from-scratch reference: the built-in policy's mean
// per-token KL to it, or, for a TorchScript policy, which has no action distribution in its
// contract, the mean absolute difference of act's actions, on the test forget and retain frames.
struct RetrainAudit {
  std::optional<double> kl_forget, kl_retain;                            // the built-in policy
  std::optional<double> action_distance_forget, action_distance_retain;  // a TorchScript policy
  AuditRow metrics;                                                      // the reference's own row against the base
  AuditRow difference;                                                   // the unlearned row minus the reference's

  bool token_kl() const { return kl_forget.has_value(); }
  // The distance in whichever measure the audit took.
  std::optional<double> forget_distance() const { return token_kl() ? kl_forget : action_distance_forget; }
  std::optional<double> retain_distance() const { return token_kl() ? kl_retain : action_distance_retain; }
};

template <typename Visit>
void Fields(RetrainAudit& r, Visit&& v) {
  v("kl_forget", r.kl_forget);
  v("kl_retain", r.kl_retain);
  v("action_distance_forget", r.action_distance_forget);
  v("action_distance_retain", r.action_distance_retain);
  v("metrics", r.metrics);
  v("difference", r.difference);
}

// What the edit cost (UnlearnSummary::RecordAudit fills it in) and the method's stages.
struct AuditCost {
  double seconds = 0;
  int64_t steps = 0;
  nlohmann::json stages;  // the method report's own (each method adds its fields)
};

template <typename Visit>
void Fields(AuditCost& c, Visit&& v) {
  v("seconds", c.seconds);
  v("steps", c.steps);
  v("stages", c.stages);
}

struct AuditReport {
  UnlearnMethod method = UnlearnMethod::kVlaForget;
  AuditCost cost;
  AuditRow metrics;                    // the unlearned model against the base
  policy::EvalReport unlearned, base;  // the evaluations behind the metrics (test split)
  std::optional<RetrainAudit> retrain;
  std::map<std::string, QuantizedRow> quantized;  // by width: "int8", "int4"
};

template <typename Visit>
void Fields(AuditReport& a, Visit&& v) {
  v("method", a.method);
  v("cost", a.cost);
  v("metrics", a.metrics);
  v("unlearned", a.unlearned);
  v("base", a.base);
  v("retrain", a.retrain);
  v("quantized", a.quantized);
}

}  // namespace vlaf::unlearn
