// The typed reader of an unlearning run directory (`vlaf unlearn --out DIR`: unlearn.json,
// audit.json, model/, adapters): what the pipeline, its report and the CLI read of a run,
// without parsing its JSON by key themselves. Torch-free.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "unlearn/audit_report.h"
#include "unlearn/unlearn_config.h"

namespace vlaf::unlearn {

struct CurvePoint {
  std::string stage;
  int64_t step = 0;
  double forget_ce = 0, retain_ce = 0;  // a TorchScript policy's run: its own loss
};

class UnlearnRunDir {
 public:
  // Reads DIR/unlearn.json and, when present, DIR/audit.json. Throws Error naming the file and
  // field when one is missing or malformed.
  static UnlearnRunDir Open(const std::filesystem::path& dir);

  const std::filesystem::path& dir() const { return dir_; }
  UnlearnMethod method() const { return method_; }
  // The config file the run was started from and the seed it ran with (the file may have
  // changed since; the run's own copy of the config is in unlearn.json).
  const std::filesystem::path& config_file() const { return config_file_; }
  uint64_t seed() const { return seed_; }
  // The base policy θ0 it edited, the splits it unlearned, and the retrain reference it was
  // audited against (empty: none), as recorded.
  const std::filesystem::path& base_model() const { return base_model_; }
  const std::filesystem::path& splits() const { return splits_; }
  const std::filesystem::path& retrain_model() const { return retrain_model_; }
  int64_t steps() const { return steps_; }
  double seconds_unlearn() const { return seconds_unlearn_; }
  // The training batches' forget and retain cross-entropy, step by step.
  const std::vector<CurvePoint>& curve() const { return curve_; }

  bool audited() const { return audit_.has_value(); }
  // Requires audited() (else Error naming the directory): audit.json, typed.
  const AuditReport& audit() const;
  // audit().metrics.
  const AuditRow& metrics() const { return audit().metrics; }
  // By width ("int8", "int4"); empty without an audit.
  const std::map<std::string, QuantizedRow>& quantized() const;
  // Empty without an audit or without a retrain reference.
  const std::optional<RetrainAudit>& retrain() const;

 private:
  std::filesystem::path dir_;
  UnlearnMethod method_ = UnlearnMethod::kVlaForget;
  std::filesystem::path config_file_;
  uint64_t seed_ = 0;
  std::filesystem::path base_model_, splits_, retrain_model_;
  int64_t steps_ = 0;
  double seconds_unlearn_ = 0;
  std::vector<CurvePoint> curve_;
  std::optional<AuditReport> audit_;
};

}  // namespace vlaf::unlearn
