// What RunUnlearn returns and `vlaf unlearn --json` prints: the method, its cost and, when the
// run was audited, the audit's headline figures. Torch-free; its JSON by the Fields walk below
// (util/json_fields.h). The run directory (unlearn/run_dir.h) has the whole record.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "unlearn/audit_report.h"
#include "unlearn/unlearn_config.h"

namespace vlaf::unlearn {

struct UnlearnSummary {
  UnlearnMethod method = UnlearnMethod::kVlaForget;
  int64_t steps = 0;
  double seconds = 0;  // the edit's (not the audit's)
  std::string run;     // the run directory, as given
  // When audited: the metrics against the base and the quantization check.
  std::optional<AuditRow> metrics;
  std::optional<std::map<std::string, QuantizedRow>> quantized;
  // Audited against a retrain reference: the built-in policy's mean token KL to it, or a
  // TorchScript policy's mean absolute action difference, on the test forget and retain frames.
  std::optional<double> kl_to_retrain_forget, kl_to_retrain_retain;
  std::optional<double> action_distance_to_retrain_forget, action_distance_to_retrain_retain;

  // Completes an audit (unlearn/audit.h's Audit or ModuleAudit) with this run's method and cost
  // (and the method report's `stages`), writes it to `file` atomically, copies its headline
  // figures here, and returns it. Throws Error when the file cannot be written.
  AuditReport RecordAudit(AuditReport audit, const nlohmann::json& stages, const std::filesystem::path& file);
};

template <typename Visit>
void Fields(UnlearnSummary& s, Visit&& v) {
  v("method", s.method);
  v("steps", s.steps);
  v("seconds", s.seconds);
  v("run", s.run);
  v("metrics", s.metrics);
  v("quantized", s.quantized);
  v("kl_to_retrain_forget", s.kl_to_retrain_forget);
  v("kl_to_retrain_retain", s.kl_to_retrain_retain);
  v("action_distance_to_retrain_forget", s.action_distance_to_retrain_forget);
  v("action_distance_to_retrain_retain", s.action_distance_to_retrain_retain);
}

}  // namespace vlaf::unlearn
