#include "unlearn/run_dir.h"

#include "unlearn/run_info.h"
#include "util/error.h"
#include "util/json_field.h"

namespace vlaf::unlearn {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// j[key] as a number, empty when absent or null.
std::optional<double> Number(const json& j, const char* key, const std::string& origin) {
  auto it = j.find(key);
  if (it == j.end() || it->is_null()) return std::nullopt;
  if (!it->is_number()) Fail("{}: \"{}\" is not a number", origin, key);
  return it->get<double>();
}

void Put(json& j, const char* key, const std::optional<double>& v) { j[key] = v ? json(*v) : json(); }

// The fields of AuditRow, once, for reading and writing alike.
template <typename Row, typename Visit>
void Fields(Row& r, Visit&& v) {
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
}

}  // namespace

AuditRow AuditRow::FromJson(const json& m, const std::string& origin) {
  if (!m.is_object()) Fail("{}: the metrics are not a JSON object", origin);
  AuditRow r;
  Fields(r, [&](const char* key, std::optional<double>& field) { field = Number(m, key, origin); });
  if (m.contains("svr_slices")) {
    const json slices = JsonField<json>(m, "svr_slices", origin);
    for (const auto& [slice, v] : slices.items())
      r.svr_slices[slice] = Number(slices, slice.c_str(), origin + ": svr_slices");
  }
  return r;
}

json AuditRow::ToJson() const {
  json j = json::object();
  AuditRow copy = *this;
  Fields(copy, [&](const char* key, std::optional<double>& field) { Put(j, key, field); });
  if (!svr_slices.empty()) {
    json s = json::object();
    for (const auto& [slice, v] : svr_slices) Put(s, slice.c_str(), v);
    j["svr_slices"] = s;
  }
  return j;
}

AuditRow AuditRow::WithoutDrops() const {
  AuditRow r = *this;
  r.fad = r.fad_token = r.rad = r.rad_token = r.boundary_drop = r.boundary_drop_token = std::nullopt;
  return r;
}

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
  if (!fs::exists(audit_file)) return d;
  const std::string origin = audit_file.string();
  const json audit = ReadJsonFile(audit_file);
  d.audited_ = true;
  d.metrics_ = AuditRow::FromJson(JsonField<json>(audit, "metrics", origin), origin + ": metrics");
  const json quantized = JsonField<json>(audit, "quantized", origin);
  for (const auto& [bits, q] : quantized.items()) {
    const std::string o = origin + ": quantized: " + bits;
    QuantizedRow row{
        Number(q, "fc", o), Number(q, "svr", o), Number(q, "recovery", o), Number(q, "recovery_token", o), {}};
    if (q.contains("metrics")) {
      const AuditRow m = AuditRow::FromJson(q["metrics"], o + ": metrics");
      row.svr_slices = m.svr_slices;
      row.tsr = m.tsr;
      row.mean_max_coverage = m.mean_max_coverage;
    }
    d.quantized_[bits] = row;
  }
  if (audit.contains("retrain")) {
    const json& r = audit["retrain"];
    const std::string o = origin + ": retrain";
    const AuditRow rm = AuditRow::FromJson(JsonField<json>(r, "metrics", o), o + ": metrics");
    if (r.contains("action_distance_forget")) {
      d.retrain_ = RetrainDistance{JsonField<double>(r, "action_distance_forget", o),
                                   JsonField<double>(r, "action_distance_retain", o), "action_l1", rm};
    } else {
      d.retrain_ =
          RetrainDistance{JsonField<double>(r, "kl_forget", o), JsonField<double>(r, "kl_retain", o), "kl", rm};
    }
  }
  return d;
}

const AuditRow& UnlearnRunDir::metrics() const {
  if (!audited_) Fail("{}: the run has no audit (audit.json)", dir_.string());
  return metrics_;
}

}  // namespace vlaf::unlearn
