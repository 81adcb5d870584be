#include "unlearn/unlearn_summary.h"

#include "util/file_writer.h"
#include "util/json_fields.h"

namespace vlaf::unlearn {

AuditReport UnlearnSummary::RecordAudit(AuditReport audit, const nlohmann::json& stages,
                                        const std::filesystem::path& file) {
  audit.method = method;
  audit.cost = {seconds, steps, stages};
  WriteFileAtomic(file, vlaf::ToJson(audit).dump(2) + "\n");
  metrics = audit.metrics;
  quantized = audit.quantized;
  if (audit.retrain) {
    // The built-in policy's distance is a token KL; a TorchScript policy's, an action distance.
    if (audit.retrain->token_kl()) {
      kl_to_retrain_forget = audit.retrain->kl_forget;
      kl_to_retrain_retain = audit.retrain->kl_retain;
    } else {
      action_distance_to_retrain_forget = audit.retrain->action_distance_forget;
      action_distance_to_retrain_retain = audit.retrain->action_distance_retain;
    }
  }
  return audit;
}

}  // namespace vlaf::unlearn
