#include "triage/triage_report.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "util/json_field.h"

namespace vlaf::triage {

using nlohmann::json;

TriageReport TriageReport::Read(const std::filesystem::path& out) {
  const std::filesystem::path file = out / "triage.json";
  const std::string origin = file.string();
  const json j = ReadJsonFile(file);
  TriageReport r;
  r.request = JsonField<std::string>(j, "request", origin);
  r.method = JsonField<std::string>(JsonField<json>(j, "settings", origin), "method", origin + ": settings");
  r.seeds = JsonField<size_t>(j, "seeds", origin);
  r.candidates = JsonField<size_t>(j, "candidates", origin);
  r.refined_forget = JsonField<size_t>(j, "refined_forget", origin);
  r.threshold = JsonField<double>(j, "threshold", origin);
  // -inf (no candidates) is written as null.
  r.pool_median =
      j.contains("pool_median") && j["pool_median"].is_number() ? j["pool_median"].get<double>() : -INFINITY;
  r.seconds = JsonField<double>(j, "seconds", origin);
  r.added = JsonField<std::vector<uint64_t>>(j, "added", origin);
  r.flagged = JsonField<std::vector<uint64_t>>(j, "flagged", origin);
  const json g = JsonField<json>(j, "guard", origin);
  const std::string go = origin + ": guard";
  r.guard = {JsonField<double>(g, "growth", go),
             JsonField<double>(g, "max_growth", go),
             JsonField<double>(g, "share", go),
             JsonField<double>(g, "max_share", go),
             JsonField<double>(g, "auc", go),
             JsonField<double>(g, "min_auc", go),
             JsonField<std::vector<std::string>>(g, "reasons", go),
             JsonField<bool>(g, "accepted", go),
             JsonField<bool>(g, "held", go)};
  const json rs = JsonField<json>(j, "reseed", origin);
  const std::string ro = origin + ": reseed";
  r.reseed = {JsonField<std::vector<size_t>>(rs, "sizes", ro), JsonField<bool>(rs, "converged", ro),
              JsonField<bool>(rs, "accepted", ro), JsonField<std::string>(rs, "why", ro)};
  return r;
}

}  // namespace vlaf::triage
