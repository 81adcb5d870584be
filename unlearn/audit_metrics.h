// The paper's unlearning metrics from evaluation reports (torch-free: the pipeline's report reads
// them without LibTorch; unlearn/audit.h makes the evaluations).
#pragma once

#include <filesystem>

#include "policy/eval_report.h"
#include "splits/splits.h"
#include "store/store.h"
#include "unlearn/audit_report.h"
#include "unlearn/unlearn.h"

namespace vlaf::unlearn {

// The paper's metrics from two EvaluateModelForAudit reports (the model's and the base's). A
// metric that does not apply (a role without test frames, a closed loop either lacks) is unset.
// Of a TorchScript policy's evaluations (their offline roles carry the module's `loss`, not
// `ce`): fc the forget loss, rc minus the retain loss, fad / rad / boundary_drop the loss rises
// against the base, and the closed loop's as for a checkpoint (docs/byo-policy.md). Throws Error
// when either lacks the test split's offline scores, or when their closed loops ran in different
// simulators.
AuditRow AuditMetrics(const policy::EvalReport& eval, const policy::EvalReport& base_eval);

// The audit's evaluation of `model`, loaded here: a checkpoint directory (EvaluateForAudit,
// unlearn/audit.h), or a TorchScript policy with the adapter.yaml beside it (its own loss per
// test role and the closed loop; `traces_dir` does not apply and must be empty). Throws Error
// naming the model when it does not load.
policy::EvalReport EvaluateModelForAudit(const std::filesystem::path& model, const splits::SplitsDir& splits,
                                         const store::Store& store, const AuditOptions& options,
                                         const std::filesystem::path& traces_dir = {});

}  // namespace vlaf::unlearn
