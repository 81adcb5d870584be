#include "triage/triage_report.h"

#include "util/file_writer.h"
#include "util/json_field.h"
#include "util/json_fields.h"

namespace vlaf::triage {

TriageReport TriageReport::Read(const std::filesystem::path& out) {
  const std::filesystem::path file = out / "triage.json";
  TriageReport r;
  FromJson(ReadJsonFile(file), file.string(), &r);
  return r;
}

void TriageReport::Write(const std::filesystem::path& out) const {
  WriteFileAtomic(out / "triage.json", ToJson(*this).dump(1) + "\n");
}

}  // namespace vlaf::triage
