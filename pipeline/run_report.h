// The run's one HTML page: stages, the store, the splits (with their own report linked and
// framed), triage, the audit table of every method against the base (and the retrain
// reference), loss curves, and closed-loop episode strips before and after unlearning.
#pragma once

#include <filesystem>

#include "pipeline/pipeline_config.h"

namespace vlaf::pipeline {

// Reads what the stages left in `run` and writes run/report.html atomically.
void WriteRunReport(const std::filesystem::path& run, const PipelineConfig& config);

}  // namespace vlaf::pipeline
