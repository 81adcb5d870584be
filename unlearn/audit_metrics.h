// The paper's unlearning metrics from evaluation JSONs (torch-free: the pipeline's report reads
// them without LibTorch; unlearn/audit.h makes the evaluations).
#pragma once

#include <filesystem>

#include <nlohmann/json.hpp>

#include "splits/splits.h"
#include "store/store.h"
#include "unlearn/unlearn.h"

namespace vlaf::unlearn {

// The paper's metrics from two EvaluateModelForAudit JSONs (the model's and the base's). Of a
// TorchScript policy's evaluations (their offline roles carry the module's `loss`, not `ce`):
// fc the forget loss, rc minus the retain loss, fad / rad / boundary_drop the loss rises against
// the base, and the closed loop's as for a checkpoint (docs/byo-policy.md).
nlohmann::json AuditMetrics(const nlohmann::json& eval, const nlohmann::json& base_eval);

// a - b of two metrics, null when either is null (a metric of a role without test frames).
nlohmann::json MetricDifference(const nlohmann::json& a, const nlohmann::json& b);

// The audit's evaluation of `model`, loaded here: a checkpoint directory (EvaluateForAudit,
// unlearn/audit.h), or a TorchScript policy with the adapter.yaml beside it (its own loss per
// test role and the closed loop; `traces_dir` does not apply and must be empty). Throws Error
// naming the model when it does not load.
nlohmann::json EvaluateModelForAudit(const std::filesystem::path& model, const splits::SplitsDir& splits,
                                     const store::Store& store, const AuditOptions& options,
                                     const std::filesystem::path& traces_dir = {});

}  // namespace vlaf::unlearn
