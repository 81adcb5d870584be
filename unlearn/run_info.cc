#include "unlearn/run_info.h"

#include "util/file_writer.h"
#include "util/json_field.h"
#include "util/json_fields.h"

namespace vlaf::unlearn {

RunInfo RunInfo::Read(const std::filesystem::path& run) {
  const std::filesystem::path file = run / "unlearn.json";
  RunInfo r;
  vlaf::FromJson(ReadJsonFile(file), file.string(), &r);
  return r;
}

void RunInfo::SetEdit(int64_t edit_steps, double edit_seconds, nlohmann::json method_report, nlohmann::json loss_curve,
                      nlohmann::json checks) {
  steps = edit_steps;
  seconds_unlearn = edit_seconds;
  report = std::move(method_report);
  curve = std::move(loss_curve);
  probes = std::move(checks);
}

void RunInfo::Write(const std::filesystem::path& dir) const {
  WriteFileAtomic(dir / "unlearn.json", vlaf::ToJson(*this).dump(2) + "\n");
}

}  // namespace vlaf::unlearn
