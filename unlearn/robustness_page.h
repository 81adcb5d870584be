// The robustness audit as HTML (torch-free): its tables and the relearning curves, for
// RUN/robustness.html and for the pipeline's report.
#pragma once

#include <filesystem>
#include <string>

#include "unlearn/robustness.h"

namespace vlaf::unlearn {

// An HTML fragment: the relearn gaps, the membership AUCs and the probes as tables, and one SVG
// plot of forget SVR over the attack's steps per attack and k, a line per start. Thread-safe.
std::string RobustnessHtml(const RobustnessReport& report);

// RobustnessHtml as a self-contained page, written atomically.
void WriteRobustnessPage(const std::filesystem::path& path, const RobustnessReport& report);

}  // namespace vlaf::unlearn
