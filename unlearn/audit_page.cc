#include "unlearn/audit_page.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "unlearn/svg_plot.h"
#include "util/file_writer.h"
#include "util/json_fields.h"
#include "util/text_format.h"

namespace vlaf::unlearn {

using nlohmann::json;

namespace {

std::string Cell(const json& v) {
  if (v.is_number_float()) return fmt::format("{:.4f}", v.get<double>());
  if (v.is_string()) return HtmlEscape(v.get<std::string>());
  return HtmlEscape(v.dump());
}

}  // namespace

void WriteAuditPage(const std::filesystem::path& path, const RunInfo& run, const AuditReport& audit) {
  std::string html =
      "<!doctype html><html><head><meta charset=\"utf-8\"><title>vlaforget audit</title><style>"
      "body{font-family:sans-serif;margin:2em;max-width:60em}table{border-collapse:collapse}"
      "td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}th{background:#eee}</style></head><body>";
  html += fmt::format(
      "<h1>Unlearning audit: {}</h1><p>Base policy <code>{}</code>, splits <code>{}</code>, {} steps, {:.1f} s.</p>",
      HtmlEscape(NameOf(run.method)), HtmlEscape(run.base_model), HtmlEscape(run.splits), run.steps,
      run.seconds_unlearn);
  html += "<h2>Metrics (test split)</h2><table id=\"metrics\"><tr><th>metric</th><th>unlearned</th>";
  // One column per model, each row a metric the unlearned model has (by the rows' own JSON: the
  // per-slice SVRs are an object and stay out of this table).
  std::vector<json> columns = {vlaf::ToJson(audit.metrics)};
  if (audit.retrain) {
    html += "<th>retrain</th>";
    columns.push_back(vlaf::ToJson(audit.retrain->metrics));
  }
  for (const auto& [bits, q] : audit.quantized) {
    html += fmt::format("<th>{}</th>", HtmlEscape(bits));
    columns.push_back(vlaf::ToJson(q.metrics));
  }
  html += "</tr>";
  for (const auto& [key, value] : columns[0].items()) {
    if (!value.is_number()) continue;
    html += fmt::format("<tr><th>{}</th>", HtmlEscape(key));
    for (const json& c : columns) html += "<td>" + (c.contains(key) ? Cell(c[key]) : "") + "</td>";
    html += "</tr>";
  }
  html += "</table>";
  if (audit.retrain && audit.retrain->token_kl()) {
    html += fmt::format("<p>KL(unlearned || retrain) per action token: forget {:.4f}, retain {:.4f}.</p>",
                        *audit.retrain->kl_forget, *audit.retrain->kl_retain);
  }
  html += "<h2>Stages</h2><table><tr><th>stage</th><th>steps</th><th>seconds</th><th>layers</th></tr>";
  for (const auto& s : run.report.value("stages", json::array())) {
    std::string layers;
    for (const auto& l : s.value("selected", json::array()))
      layers += fmt::format("{} ({:.3g}) ", l["unit"].get<std::string>(), l["score"].get<double>());
    for (const auto& l : s.value("expanded", json::array()))
      layers += fmt::format("+{} ", l["unit"].get<std::string>());
    html += fmt::format("<tr><th>{}</th><td>{}</td><td>{:.1f}</td><td style=\"text-align:left\">{}</td></tr>",
                        HtmlEscape(s.value("stage", "")), s.value("steps", 0), s.value("seconds", 0.0),
                        HtmlEscape(s.contains("skipped") ? s["skipped"].get<std::string>() : layers));
  }
  html += "</table><h2>Loss over steps (training batches)</h2>";
  std::map<std::string, std::vector<std::pair<double, double>>> series;
  for (const auto& p : run.curve) {
    series["forget CE"].emplace_back(p["step"].get<double>(), p["forget_ce"].get<double>());
    series["retain CE"].emplace_back(p["step"].get<double>(), p["retain_ce"].get<double>());
  }
  html += SvgLinePlot(series, "step", "cross-entropy (nats)") + "</body></html>\n";
  WriteFileAtomic(path, html);
}

}  // namespace vlaf::unlearn
