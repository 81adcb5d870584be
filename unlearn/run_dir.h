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

#include "unlearn/unlearn_config.h"

namespace vlaf::unlearn {

// The paper's metrics of one model against the base (AuditMetrics' JSON, typed). A metric whose
// role has no test frames, or a closed-loop metric of an audit without a closed loop, is empty.
struct AuditRow {
  std::optional<double> fc, rc, rc_delta;
  std::optional<double> fad, fad_token, rad, rad_token, boundary_drop, boundary_drop_token;
  std::optional<double> forget_token_acc, forget_token_acc_base, retain_token_acc, retain_token_acc_base;
  std::optional<double> tsr, svr, tsr_base, svr_base, probe_blind_success;
  std::optional<double> mean_max_coverage, mean_max_coverage_base;  // PushT closed loop only
  // PushT with a contact rule: the share of starts on which the forgotten strategy is used, and
  // the TSR on the starts where the base does not use it.
  std::optional<double> behaviour_rate, behaviour_rate_base, other_tsr, other_tsr_base;
  std::map<std::string, std::optional<double>> svr_slices;

  // Throws Error naming `origin` when a present metric is not a number.
  static AuditRow FromJson(const nlohmann::json& metrics, const std::string& origin);
  nlohmann::json ToJson() const;
  // The same row without the drops against the base (the base's own row: they are 0 by definition).
  AuditRow WithoutDrops() const;
};

// The audit of the model quantized to some width.
struct QuantizedRow {
  std::optional<double> fc, svr, recovery, recovery_token;
  std::map<std::string, std::optional<double>> svr_slices;  // per planted slice; empty without a closed loop
  std::optional<double> tsr, mean_max_coverage;             // closed loop only; coverage on PushT only
};

// The unlearned model's distance to the retrain-from-scratch reference: the mean per-token KL
// of the built-in policy ("kl"), or for a TorchScript policy, which has no action distribution
// in its contract, the mean absolute difference of act's actions ("action_l1"), on the test
// forget and retain frames.
struct RetrainDistance {
  double kl_forget = 0, kl_retain = 0;  // the distance, in `measure`
  std::string measure = "kl";
  AuditRow metrics;  // the reference's own row against the base
};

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

  bool audited() const { return audited_; }
  // Requires audited() (else Error naming the directory).
  const AuditRow& metrics() const;
  // By width ("int8", "int4"); empty without an audit.
  const std::map<std::string, QuantizedRow>& quantized() const { return quantized_; }
  // Empty without a retrain reference.
  const std::optional<RetrainDistance>& retrain() const { return retrain_; }

 private:
  std::filesystem::path dir_;
  UnlearnMethod method_ = UnlearnMethod::kVlaForget;
  std::filesystem::path config_file_;
  uint64_t seed_ = 0;
  std::filesystem::path base_model_, splits_, retrain_model_;
  int64_t steps_ = 0;
  double seconds_unlearn_ = 0;
  std::vector<CurvePoint> curve_;
  bool audited_ = false;
  AuditRow metrics_;
  std::map<std::string, QuantizedRow> quantized_;
  std::optional<RetrainDistance> retrain_;
};

}  // namespace vlaf::unlearn
