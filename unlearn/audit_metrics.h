// The paper's unlearning metrics from evaluation JSONs (torch-free: the pipeline's report reads
// them without LibTorch; unlearn/audit.h makes the evaluations).
#pragma once

#include <filesystem>

#include <nlohmann/json.hpp>

#include "splits/splits.h"
#include "store/store.h"
#include "unlearn/unlearn.h"

namespace vlaf::unlearn {

// The paper's metrics from two EvaluateForAudit JSONs (the model's and the base's).
nlohmann::json AuditMetrics(const nlohmann::json& eval, const nlohmann::json& base_eval);

// EvaluateForAudit (unlearn/audit.h) on the checkpoint directory `model`, loaded here.
nlohmann::json EvaluateCheckpointForAudit(const std::filesystem::path& model, const splits::SplitsDir& splits,
                                          const store::Store& store, const AuditOptions& options,
                                          const std::filesystem::path& traces_dir = {});

}  // namespace vlaf::unlearn
