// The audit as one self-contained HTML page: the metrics table, the layers each stage chose,
// and the forget / retain cross-entropy over the steps as an SVG plot.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

namespace vlaf::unlearn {

// `run` is unlearn.json's content, `audit` audit.json's. Written atomically.
void WriteAuditPage(const std::filesystem::path& path, const nlohmann::json& run, const nlohmann::json& audit);

// An SVG line plot of `series` (name -> [[x, y], ...]) with axes and a legend.
std::string SvgLinePlot(const std::map<std::string, std::vector<std::pair<double, double>>>& series,
                        const std::string& x_label, const std::string& y_label);

}  // namespace vlaf::unlearn
