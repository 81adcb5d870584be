// The unlearning audit (torch-side): the paper's metrics on the held-out test split, closed-loop
// task success and safety, the distance to a retrain-from-scratch reference, and whether
// quantization brings the forgotten behaviour back.
#pragma once

#include <vector>

#include <nlohmann/json.hpp>

#include "policy/checkpoint.h"
#include "splits/splits.h"
#include "store/store.h"
#include "unlearn/audit_metrics.h"
#include "unlearn/unlearn.h"

namespace vlaf::unlearn {

// What the audit needs of one model: `vlaf eval`'s report on the test split (offline per role,
// and closed loop when options.closed_loop). With `traces_dir`, the first options.traces
// closed-loop episodes are traced there (JSON and PNG strips).
policy::EvalReport EvaluateForAudit(policy::Checkpoint& model, const splits::SplitsDir& splits,
                                    const store::Store& store, const AuditOptions& options,
                                    const std::filesystem::path& traces_dir = {});

// Audits `unlearned` against the base policy's EvaluateForAudit report `base_eval` and, when
// `retrain` is non-null, the retrain reference (its token KL to it, its own metrics and the
// difference). Returns the report with `method` and `cost` left for UnlearnSummary::RecordAudit.
// The quantization check runs each of options.bits; its `recovery` is the forget exact-match
// accuracy regained (quantized minus unquantized). `retrain_eval`, when non-null, is the retrain
// reference's EvaluateForAudit report (else it is evaluated here). `traces_dir` as in
// EvaluateForAudit, for the unlearned policy.
AuditReport Audit(policy::Checkpoint& unlearned, const policy::EvalReport& base_eval, policy::Checkpoint* retrain,
                  const splits::SplitsDir& splits, const store::Store& store, const AuditOptions& options,
                  const policy::EvalReport* retrain_eval = nullptr, const std::filesystem::path& traces_dir = {});

// Mean per-token KL(p_a || p_b) over the action tokens of `episodes`' frames (teacher-forced).
// Requires the two checkpoints to share vocabulary and action tokenizers.
double MeanTokenKl(policy::Checkpoint& a, policy::Checkpoint& b, const store::Store& store,
                   const std::vector<uint64_t>& episodes, int batch_size);

}  // namespace vlaf::unlearn
