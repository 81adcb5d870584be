#include "unlearn/run_dir.h"

#include "unlearn/run_info.h"
#include "util/error.h"
#include "util/json_field.h"
#include "util/json_fields.h"

namespace vlaf::unlearn {

namespace fs = std::filesystem;
using nlohmann::json;

UnlearnRunDir UnlearnRunDir::Open(const fs::path& dir) {
  UnlearnRunDir d;
  d.dir_ = dir;
  const RunInfo info = RunInfo::Read(dir);
  const std::string info_origin = (dir / "unlearn.json").string();
  d.method_ = info.method;
  d.steps_ = info.steps;
  d.config_file_ = info.config_file;
  d.seed_ = JsonField<uint64_t>(info.config, "seed", info_origin + ": config");
  d.seconds_unlearn_ = info.seconds_unlearn;
  d.base_model_ = info.base_model;
  d.splits_ = info.splits;
  d.retrain_model_ = info.retrain;
  for (const json& p : info.curve) {
    const std::string origin = info_origin + ": curve";
    // A TorchScript policy's run records its own loss where the built-in policy's records CE.
    const bool ce = p.contains("forget_ce");
    d.curve_.push_back({JsonField<std::string>(p, "stage", origin), JsonField<int64_t>(p, "step", origin),
                        JsonField<double>(p, ce ? "forget_ce" : "forget_loss", origin),
                        JsonField<double>(p, ce ? "retain_ce" : "retain_loss", origin)});
  }
  const fs::path audit_file = dir / "audit.json";
  if (fs::exists(audit_file)) d.audit_ = ReadJsonFileAs<AuditReport>(audit_file);
  return d;
}

const AuditReport& UnlearnRunDir::audit() const {
  if (!audit_) Fail("{}: the run has no audit (audit.json)", dir_.string());
  return *audit_;
}

const std::map<std::string, QuantizedRow>& UnlearnRunDir::quantized() const {
  static const std::map<std::string, QuantizedRow> kNone;
  return audit_ ? audit_->quantized : kNone;
}

const std::optional<RetrainAudit>& UnlearnRunDir::retrain() const {
  static const std::optional<RetrainAudit> kNone;
  return audit_ ? audit_->retrain : kNone;
}

}  // namespace vlaf::unlearn
