// The audit as one self-contained HTML page: the metrics table, the layers each stage chose,
// and the forget / retain cross-entropy over the steps as an SVG plot.
#pragma once

#include <filesystem>

#include "unlearn/audit_report.h"
#include "unlearn/run_info.h"

namespace vlaf::unlearn {

// `run` is the run's record (unlearn.json), `audit` audit.json's content. Written atomically.
void WriteAuditPage(const std::filesystem::path& path, const RunInfo& run, const AuditReport& audit);

}  // namespace vlaf::unlearn
