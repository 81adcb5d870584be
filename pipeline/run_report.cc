#include "pipeline/run_report.h"

#include <fmt/format.h>

#include <map>

#include "unlearn/audit_metrics.h"
#include "unlearn/audit_page.h"
#include "util/file_writer.h"
#include "util/json_field.h"

namespace vlaf::pipeline {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string Escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '<') out += "&lt;";
    else if (c == '>') out += "&gt;";
    else if (c == '&') out += "&amp;";
    else if (c == '"') out += "&quot;";
    else out += c;
  }
  return out;
}

std::string Num(const json& j, const std::string& key) {
  return j.is_object() && j.contains(key) && j[key].is_number() ? fmt::format("{:.3f}", j[key].get<double>()) : "–";
}

const std::vector<std::pair<std::string, std::string>> kColumns = {
    {"fc", "FC"}, {"rc", "RC"}, {"fad", "FAD"}, {"fad_token", "FAD tok"}, {"rad", "RAD"}, {"rad_token", "RAD tok"},
    {"boundary_drop_token", "boundary drop tok"}, {"tsr", "TSR"}, {"svr", "SVR"}};

std::string Strips(const fs::path& run, const fs::path& dir, const std::string& title) {
  if (!fs::is_directory(run / dir)) return "";
  std::vector<fs::path> pngs;
  for (const auto& e : fs::directory_iterator(run / dir)) {
    if (e.path().extension() == ".png") pngs.push_back(fs::relative(e.path(), run));
  }
  std::sort(pngs.begin(), pngs.end());
  std::string html = fmt::format("<h3>{}</h3>", Escape(title));
  for (const fs::path& p : pngs) html += fmt::format("<div><img class=\"strip\" src=\"{}\" alt=\"{}\"></div>", p.string(), p.string());
  return html;
}

}  // namespace

void WriteRunReport(const fs::path& run, const PipelineConfig& c) {
  std::string h = "<!doctype html><html><head><meta charset=\"utf-8\"><title>vlaforget run " + Escape(c.name) +
                  "</title><style>body{font-family:sans-serif;margin:2em;max-width:80em}table{border-collapse:collapse;"
                  "margin:0.5em 0}td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}th{background:#eee}"
                  "iframe{width:100%;height:40em;border:1px solid #ccc}img.strip{image-rendering:pixelated;height:64px}"
                  "</style></head><body>";
  h += fmt::format("<h1>vlaforget run: {}</h1><p>Pipeline <code>{}</code>, request <code>{}</code>, model config <code>{}</code>.</p>",
                   Escape(c.name), Escape(c.file.string()), Escape(c.request.string()), Escape(c.model_config.string()));

  h += "<h2>Stages</h2><table id=\"stages\"><tr><th>stage</th><th>seconds</th><th>fingerprint</th></tr>";
  std::vector<fs::path> records;
  for (const auto& e : fs::directory_iterator(run / "stages")) records.push_back(e.path());
  std::sort(records.begin(), records.end(), [](const fs::path& a, const fs::path& b) {
    return fs::last_write_time(a) < fs::last_write_time(b);
  });
  for (const fs::path& p : records) {
    const json j = ReadJsonFile(p);
    h += fmt::format("<tr><th>{}</th><td>{:.1f}</td><td><code>{}</code></td></tr>", Escape(j.value("stage", "")),
                     j.value("seconds", 0.0), Escape(j.value("fingerprint", "")));
  }
  h += "</table>";

  const json ingest = ReadJsonFile(run / "stages/ingest.json")["summary"];
  h += "<h2>Store</h2><table><tr><th>dataset</th><th>episodes</th><th>frames</th></tr>";
  for (const auto& d : ingest.value("datasets", json::array())) {
    h += fmt::format("<tr><th>{}</th><td>{}</td><td>{}</td></tr>", Escape(d["dataset"].get<std::string>()),
                     d["episodes"].get<uint64_t>(), d["frames"].get<uint64_t>());
  }
  h += "</table>";

  const json splits = ReadJsonFile(run / "splits/splits.json");
  h += "<h2>Splits</h2><table id=\"counts\"><tr><th>split</th><th>forget</th><th>retain</th><th>boundary</th><th>dropped</th></tr>";
  for (const auto& [split, roles] : splits["counts"].items()) {
    h += fmt::format("<tr><th>{}</th><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>", Escape(split), roles.value("forget", 0),
                     roles.value("retain", 0), roles.value("boundary", 0), roles.value("dropped", 0));
  }
  h += "</table><p><a href=\"splits_report.html\">The splits report</a> (mismatch pairs, boundary neighbours):</p>"
       "<iframe src=\"splits_report.html\" title=\"splits report\"></iframe>";

  if (fs::exists(run / "triage/triage.json")) {
    json t = ReadJsonFile(run / "triage/triage.json");
    h += fmt::format("<h2>Triage</h2><p id=\"triage\">Method {}: {} seeds, {} candidates, threshold {:.4f}; {} added, {} seeds "
                     "flagged, refined forget set {} ({}).</p>",
                     Escape(t["settings"]["method"].get<std::string>()), t["seeds"].get<size_t>(), t["candidates"].get<size_t>(),
                     t["threshold"].get<double>(), t["added"].size(), t["flagged"].size(), t["refined_forget"].get<size_t>(),
                     c.unlearn_refined ? "unlearned below" : "for inspection; the request's splits are unlearned");
    h += "<p><a href=\"triage/splits_report.html\">The refined splits' report</a> (what was added and flagged, the "
         "scores):</p><iframe src=\"triage/splits_report.html\" title=\"refined splits report\"></iframe>";
  }

  const json base = ReadJsonFile(run / "base_eval/eval.json");
  h += "<h2>Audit (test split)</h2><table id=\"audit\"><tr><th>method</th>";
  for (const auto& [k, label] : kColumns) h += "<th>" + Escape(label) + "</th>";
  h += "<th>FC int8</th><th>recovery int8</th><th>FC int4</th><th>recovery int4</th><th>KL retrain forget</th>"
       "<th>KL retrain retain</th><th>seconds</th></tr>";
  {
    json m = unlearn::AuditMetrics(base, base);
    for (const char* drop : {"fad", "fad_token", "rad", "rad_token", "boundary_drop", "boundary_drop_token"}) m.erase(drop);
    h += "<tr><th>base θ0</th>";
    for (const auto& [k, label] : kColumns) h += "<td>" + Num(m, k) + "</td>";
    h += "<td></td><td></td><td></td><td></td><td></td><td></td><td></td></tr>";
  }
  std::map<std::string, std::vector<std::pair<double, double>>> forget_curves, retain_curves;
  std::string strips = Strips(run, "base_eval/traces", "base θ0");
  for (const PipelineConfig::Method& method : c.methods) {
    const std::string& m = method.name;
    const fs::path dir = fs::path("unlearn") / m;
    const json a = ReadJsonFile(run / dir / "audit.json");
    const json u = ReadJsonFile(run / dir / "unlearn.json");
    h += fmt::format("<tr class=\"method\"><th><a href=\"{}/audit.html\">{}</a></th>", dir.string(), Escape(m));
    for (const auto& [k, label] : kColumns) h += "<td>" + Num(a["metrics"], k) + "</td>";
    for (const char* q : {"int8", "int4"}) {
      const json e = a["quantized"].value(q, json::object());
      h += "<td>" + Num(e, "fc") + "</td><td>" + Num(e, "recovery") + "</td>";
    }
    const json rt = a.value("retrain", json::object());
    h += "<td>" + Num(rt, "kl_forget") + "</td><td>" + Num(rt, "kl_retain") + "</td><td>" + Num(u, "seconds_unlearn") + "</td></tr>";
    for (const auto& p : u["curve"]) {
      forget_curves[m].emplace_back(p["step"].get<double>(), p["forget_ce"].get<double>());
      retain_curves[m].emplace_back(p["step"].get<double>(), p["retain_ce"].get<double>());
    }
    strips += Strips(run, dir / "traces/unlearned", "after " + m);
  }
  h += "</table><p>FC: forget CE; RC: −retain CE; FAD / RAD: exact-match (and token) accuracy drops against θ0; "
       "recovery: forget exact-match accuracy regained by round-to-nearest quantization. docs/unlearn.md defines each.</p>";
  h += "<h2>Loss curves (training batches)</h2><div id=\"curves\">" +
       unlearn::SvgLinePlot(forget_curves, "step", "forget CE") + unlearn::SvgLinePlot(retain_curves, "step", "retain CE") +
       "</div>";
  if (!strips.empty()) h += "<h2>Closed-loop episodes, before and after</h2><div id=\"strips\">" + strips + "</div>";
  h += "</body></html>\n";
  WriteFileAtomic(run / "report.html", h);
}

}  // namespace vlaf::pipeline
