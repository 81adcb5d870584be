#include "unlearn/unlearn_summary.h"

#include "util/file_writer.h"

namespace vlaf::unlearn {

using nlohmann::json;

json UnlearnSummary::RecordAudit(json audit, const json& stages, const std::filesystem::path& file) {
  audit["method"] = NameOf(method);
  audit["cost"] = {{"seconds", seconds}, {"steps", steps}, {"stages", stages}};
  WriteFileAtomic(file, audit.dump(2) + "\n");
  metrics = audit["metrics"];
  quantized = audit["quantized"];
  if (audit.contains("retrain")) {
    const json& r = audit["retrain"];
    // The built-in policy's distance is a token KL; a TorchScript policy's, an action distance.
    if (r.contains("kl_forget")) {
      kl_to_retrain_forget = r["kl_forget"].get<double>();
      kl_to_retrain_retain = r["kl_retain"].get<double>();
    } else {
      action_distance_to_retrain_forget = r["action_distance_forget"].get<double>();
      action_distance_to_retrain_retain = r["action_distance_retain"].get<double>();
    }
  }
  return audit;
}

}  // namespace vlaf::unlearn
