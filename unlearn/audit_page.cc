#include "unlearn/audit_page.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "util/file_writer.h"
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

std::string SvgLinePlot(const std::map<std::string, std::vector<std::pair<double, double>>>& series,
                        const std::string& x_label, const std::string& y_label) {
  static const char* colors[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2"};
  const double w = 640, h = 320, left = 60, right = 150, top = 20, bottom = 40;
  double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
  for (const auto& [name, pts] : series) {
    for (const auto& [x, y] : pts) {
      if (!std::isfinite(y)) continue;
      x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
    }
  }
  if (!std::isfinite(x0)) x0 = 0, x1 = 1, y0 = 0, y1 = 1;
  if (x1 == x0) x1 = x0 + 1;
  if (y1 == y0) y1 = y0 + 1;
  auto px = [&](double x) { return left + (x - x0) / (x1 - x0) * (w - left - right); };
  auto py = [&](double y) { return h - bottom - (y - y0) / (y1 - y0) * (h - top - bottom); };
  std::string svg = fmt::format("<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"{}\" font-size=\"11\">", w, h);
  svg += fmt::format("<line x1=\"{0}\" y1=\"{1}\" x2=\"{2}\" y2=\"{1}\" stroke=\"#444\"/>", left, h - bottom, w - right);
  svg += fmt::format("<line x1=\"{0}\" y1=\"{1}\" x2=\"{0}\" y2=\"{2}\" stroke=\"#444\"/>", left, top, h - bottom);
  for (int i = 0; i <= 4; ++i) {
    const double y = y0 + (y1 - y0) * i / 4, x = x0 + (x1 - x0) * i / 4;
    svg += fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{:.3g}</text>", left - 4, py(y) + 4, y);
    svg += fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{:.4g}</text>", px(x), h - bottom + 14, x);
  }
  svg += fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>", (left + w - right) / 2, h - 6, HtmlEscape(x_label));
  svg += fmt::format("<text x=\"12\" y=\"{}\" transform=\"rotate(-90 12 {})\" text-anchor=\"middle\">{}</text>",
                     (top + h - bottom) / 2, (top + h - bottom) / 2, HtmlEscape(y_label));
  int k = 0;
  for (const auto& [name, pts] : series) {
    const char* color = colors[k % 7];
    std::string d;
    for (const auto& [x, y] : pts) {
      if (std::isfinite(y)) d += fmt::format("{:.1f},{:.1f} ", px(x), py(y));
    }
    svg += fmt::format("<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"1.5\" points=\"{}\"/>", color, d);
    svg += fmt::format("<rect x=\"{}\" y=\"{}\" width=\"12\" height=\"3\" fill=\"{}\"/><text x=\"{}\" y=\"{}\">{}</text>",
                       w - right + 10, top + 14 * k + 4, color, w - right + 26, top + 14 * k + 9, HtmlEscape(name));
    ++k;
  }
  return svg + "</svg>";
}

void WriteAuditPage(const std::filesystem::path& path, const json& run, const json& audit) {
  std::string html = "<!doctype html><html><head><meta charset=\"utf-8\"><title>vlaforget audit</title><style>"
                     "body{font-family:sans-serif;margin:2em;max-width:60em}table{border-collapse:collapse}"
                     "td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}th{background:#eee}</style></head><body>";
  html += fmt::format("<h1>Unlearning audit: {}</h1><p>Base policy <code>{}</code>, splits <code>{}</code>, {} steps, {:.1f} s.</p>",
                      HtmlEscape(run.value("method", "")), HtmlEscape(run.value("base_model", "")), HtmlEscape(run.value("splits", "")),
                      run.value("steps", 0), run.value("seconds_unlearn", 0.0));
  html += "<h2>Metrics (test split)</h2><table id=\"metrics\"><tr><th>metric</th><th>unlearned</th>";
  const bool has_retrain = audit.contains("retrain");
  if (has_retrain) html += "<th>retrain</th>";
  for (const auto& [bits, q] : audit["quantized"].items()) html += fmt::format("<th>{}</th>", HtmlEscape(bits));
  html += "</tr>";
  for (const auto& [key, value] : audit["metrics"].items()) {
    if (!value.is_number()) continue;
    html += fmt::format("<tr><th>{}</th><td>{}</td>", HtmlEscape(key), Cell(value));
    if (has_retrain) html += "<td>" + (audit["retrain"]["metrics"].contains(key) ? Cell(audit["retrain"]["metrics"][key]) : "") + "</td>";
    for (const auto& [bits, q] : audit["quantized"].items()) html += "<td>" + (q["metrics"].contains(key) ? Cell(q["metrics"][key]) : "") + "</td>";
    html += "</tr>";
  }
  html += "</table>";
  if (has_retrain) {
    html += fmt::format("<p>KL(unlearned || retrain) per action token: forget {:.4f}, retain {:.4f}.</p>",
                        audit["retrain"]["kl_forget"].get<double>(), audit["retrain"]["kl_retain"].get<double>());
  }
  html += "<h2>Stages</h2><table><tr><th>stage</th><th>steps</th><th>seconds</th><th>layers</th></tr>";
  for (const auto& s : run["report"]["stages"]) {
    std::string layers;
    for (const auto& l : s.value("selected", json::array())) layers += fmt::format("{} ({:.3g}) ", l["unit"].get<std::string>(), l["score"].get<double>());
    for (const auto& l : s.value("expanded", json::array())) layers += fmt::format("+{} ", l["unit"].get<std::string>());
    html += fmt::format("<tr><th>{}</th><td>{}</td><td>{:.1f}</td><td style=\"text-align:left\">{}</td></tr>",
                        HtmlEscape(s.value("stage", "")), s.value("steps", 0), s.value("seconds", 0.0),
                        HtmlEscape(s.contains("skipped") ? s["skipped"].get<std::string>() : layers));
  }
  html += "</table><h2>Loss over steps (training batches)</h2>";
  std::map<std::string, std::vector<std::pair<double, double>>> series;
  for (const auto& p : run["curve"]) {
    series["forget CE"].emplace_back(p["step"].get<double>(), p["forget_ce"].get<double>());
    series["retain CE"].emplace_back(p["step"].get<double>(), p["retain_ce"].get<double>());
  }
  html += SvgLinePlot(series, "step", "cross-entropy (nats)") + "</body></html>\n";
  WriteFileAtomic(path, html);
}

}  // namespace vlaf::unlearn
