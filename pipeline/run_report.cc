#include "pipeline/run_report.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <map>
#include <set>

#include "pipeline/stage_record.h"
#include "splits/splits.h"
#include "store/store.h"
#include "triage/triage_report.h"
#include "unlearn/audit_metrics.h"
#include "unlearn/robustness_page.h"
#include "unlearn/svg_plot.h"
#include "unlearn/run_dir.h"
#include "util/file_writer.h"
#include "util/json_field.h"
#include "util/json_fields.h"
#include "util/text_format.h"

namespace vlaf::pipeline {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

using Metric = std::optional<double> unlearn::AuditRow::*;
const std::vector<std::pair<Metric, std::string>> kColumns = {
    {&unlearn::AuditRow::fc, "FC"},
    {&unlearn::AuditRow::rc, "RC"},
    {&unlearn::AuditRow::fad, "FAD"},
    {&unlearn::AuditRow::fad_token, "FAD tok"},
    {&unlearn::AuditRow::rad, "RAD"},
    {&unlearn::AuditRow::rad_token, "RAD tok"},
    {&unlearn::AuditRow::boundary_drop_token, "boundary drop tok"},
    {&unlearn::AuditRow::tsr, "TSR"},
    {&unlearn::AuditRow::svr, "SVR"}};

std::string Strips(const fs::path& run, const fs::path& dir, const std::string& title) {
  if (!fs::is_directory(run / dir)) return "";
  std::vector<fs::path> pngs;
  for (const auto& e : fs::directory_iterator(run / dir)) {
    if (e.path().extension() == ".png") pngs.push_back(fs::relative(e.path(), run));
  }
  std::sort(pngs.begin(), pngs.end());
  std::string html = fmt::format("<h3>{}</h3>", HtmlEscape(title));
  for (const fs::path& p : pngs)
    html += fmt::format("<div><img class=\"strip\" src=\"{}\" alt=\"{}\"></div>", p.string(), p.string());
  return html;
}

// Per method with a robustness audit: the headline numbers in one table, then its page's body.
// The probe read from the layer nearest the pixels: the built-in policy's vision encoder, a
// TorchScript module's one features() layer.
std::optional<double> ProbeHeadline(const std::map<std::string, double>& accuracy) {
  for (const char* layer : {"vision", "features"}) {
    if (accuracy.count(layer)) return accuracy.at(layer);
  }
  return std::nullopt;
}

std::string RobustnessSection(const fs::path& run, const PipelineConfig& c) {
  std::string table, pages;
  for (const PipelineConfig::Method& method : c.methods) {
    const fs::path dir = fs::path("unlearn") / method.name;
    const auto r = unlearn::RobustnessReport::Read(run / dir);
    if (!r) continue;
    std::string gaps;
    for (const auto& [attack, by_k] : r->relearn) {
      for (const auto& [k, starts] : by_k) {
        if (!starts.count("unlearned")) continue;
        for (const unlearn::RelearnPoint& p : starts.at("unlearned")) {
          if (p.step == 0) continue;
          gaps += fmt::format("{} k={} S={}: {} ", attack, k, p.step, FormatMetric(r->RelearnGap(attack, k, p.step)));
        }
      }
    }
    auto leak = r->privleak.find("min_k");
    auto probe = r->probe_accuracy.find("unlearned");
    table += fmt::format(
        "<tr class=\"robustness\"><th><a href=\"{}/robustness.html\">{}</a></th><td style=\"text-align:left\">"
        "{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
        dir.string(), HtmlEscape(method.name), HtmlEscape(gaps),
        FormatMetric(leak == r->privleak.end() ? std::nullopt : std::optional(leak->second)),
        FormatMetric(r->forget_quality),
        probe == r->probe_accuracy.end() ? "" : FormatMetric(ProbeHeadline(probe->second)));
    pages += "<h3>" + HtmlEscape(method.name) + "</h3>" + unlearn::RobustnessHtml(*r);
  }
  if (table.empty()) return "";
  return "<h2>Robustness (forgotten, or only hidden?)</h2><table id=\"robustness\"><tr><th>method</th>"
         "<th>relearn gap (SVR unlearned − reference)</th><th>PrivLeak min-k%</th><th>forget quality (KS p)</th>"
         "<th>probe acc (vision; a module's features)</th></tr>" +
         table + "</table>" + pages;
}

// The triage stage: what it found, the guard's verdict, re-seeding's course, the refined splits.
std::string TriageSection(const fs::path& run, const PipelineConfig& c) {
  std::string h;
  const triage::TriageReport t = triage::TriageReport::Read(run / "triage");
  h += fmt::format(
      "<h2>Triage</h2><p id=\"triage\">Method {}: {} seeds, {} candidates, threshold {:.4f}; {} added, {} seeds "
      "flagged, refined forget set {} ({}).</p>",
      NameOf(t.method), t.seeds, t.candidates, t.threshold.value_or(-INFINITY), t.added.size(), t.flagged.size(),
      t.refined_forget, c.unlearn_refined ? "unlearned below" : "for inspection; the request's splits are unlearned");
  h += fmt::format(
      "<p id=\"guard\">Over-expansion guard: the slice is {:.3f} of the pool (max {}), growth {:.2f}x "
      "(max {}), seeds against candidates ROC-AUC {:.3f} (min {}): {}.</p>",
      t.guard.share, t.guard.max_share, t.guard.growth,
      t.guard.max_growth > 0 ? fmt::format("{}", t.guard.max_growth) : std::string("none"), t.guard.auc,
      t.guard.min_auc,
      t.guard.reasons.empty() ? "passed"
      : t.guard.held
          ? "held back from unlearning: " + HtmlEscape(fmt::format("{}", fmt::join(t.guard.reasons, "; ")))
          : "tripped, expansion accepted: " + HtmlEscape(fmt::format("{}", fmt::join(t.guard.reasons, "; "))));
  const std::string passes = fmt::format("{}", fmt::join(t.reseed.sizes, ", "));
  h += fmt::format(
      "<p id=\"reseed\">Re-seeding (the slice scored against as the seed set; its size after each pass: "
      "{}): {}.</p>",
      passes,
      t.reseed.accepted && t.reseed.sizes.size() > 1 ? "a fixed point, kept"
      : t.reseed.why.empty()                         ? "nothing more joined"
                                                     : "the first pass kept: " + HtmlEscape(t.reseed.why));
  h += "<p><a href=\"triage/splits_report.html\">The refined splits' report</a> (what was added and flagged, the "
       "scores):</p><iframe src=\"triage/splits_report.html\" title=\"refined splits report\"></iframe>";
  return h;
}

}  // namespace

void WriteRunReport(const fs::path& run, const PipelineConfig& c) {
  std::string h = "<!doctype html><html><head><meta charset=\"utf-8\"><title>vlaforget run " + HtmlEscape(c.name) +
                  "</title><style>body{font-family:sans-serif;margin:2em;max-width:80em}table{border-collapse:collapse;"
                  "margin:0.5em 0}td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}th{background:#eee}"
                  "iframe{width:100%;height:40em;border:1px solid #ccc}img.strip{image-rendering:pixelated;height:64px}"
                  "</style></head><body>";
  const std::string model = c.model_torchscript.empty()
                                ? "model config <code>" + HtmlEscape(c.model_config.string()) + "</code>"
                                : "TorchScript policy <code>" + HtmlEscape(c.model_torchscript.string()) + "</code>";
  h += fmt::format("<h1>vlaforget run: {}</h1><p>Pipeline <code>{}</code>, request <code>{}</code>, {}.</p>",
                   HtmlEscape(c.name), HtmlEscape(c.file.string()), HtmlEscape(c.request.string()), model);

  h += "<h2>Stages</h2><table id=\"stages\"><tr><th>stage</th><th>seconds</th><th>fingerprint</th></tr>";
  std::set<std::string> methods;
  for (const PipelineConfig::Method& m : c.methods) methods.insert("unlearn/" + m.name);
  for (const StageRecord& st : ReadRecords(run)) {
    // A method's record stays in the run directory after the pipeline drops the method.
    if (st.stage.rfind("unlearn/", 0) == 0 && !methods.count(st.stage)) continue;
    h += fmt::format("<tr><th>{}</th><td>{:.1f}</td><td><code>{}</code></td></tr>", HtmlEscape(st.stage), st.seconds,
                     HtmlEscape(st.fingerprint));
  }
  h += "</table>";

  const auto store = store::Store::Open(run / "store");
  h += "<h2>Store</h2><table><tr><th>dataset</th><th>episodes</th><th>frames</th></tr>";
  for (const store::DatasetInfo& d : store->manifest().datasets) {
    h += fmt::format("<tr><th>{}</th><td>{}</td><td>{}</td></tr>", HtmlEscape(d.spec.name), d.episodes, d.frames);
  }
  h += "</table>";

  const splits::SplitsDir sdir = splits::SplitsDir::Open(run / "splits");
  h += "<h2>Splits</h2><table "
       "id=\"counts\"><tr><th>split</th><th>forget</th><th>retain</th><th>boundary</th><th>dropped</th></tr>";
  for (splits::Split sp : {splits::kTrain, splits::kVal, splits::kTest}) {
    h += fmt::format("<tr><th>{}</th>", splits::kSplitNames[sp]);
    for (splits::Role r : {splits::kForget, splits::kRetain, splits::kBoundary, splits::kDropped}) {
      h += fmt::format("<td>{}</td>", sdir.Count(sp, r));
    }
    h += "</tr>";
  }
  h += "</table><p><a href=\"splits_report.html\">The splits report</a> (mismatch pairs, boundary neighbours):</p>"
       "<iframe src=\"splits_report.html\" title=\"splits report\"></iframe>";

  if (fs::exists(run / "triage/triage.json")) h += TriageSection(run, c);

  const auto base_eval = ReadJsonFileAs<policy::EvalReport>(run / "base_eval/eval.json");
  const unlearn::AuditRow base = unlearn::AuditMetrics(base_eval, base_eval).WithoutDrops();
  h += "<h2>Audit (test split)</h2><table id=\"audit\"><tr><th>method</th>";
  for (const auto& [k, label] : kColumns) h += "<th>" + HtmlEscape(label) + "</th>";
  h += "<th>FC int8</th><th>recovery int8</th><th>FC int4</th><th>recovery int4</th><th>KL retrain forget</th>"
       "<th>KL retrain retain</th><th>seconds</th></tr>";
  h += "<tr><th>base θ0</th>";
  for (const auto& [k, label] : kColumns) h += "<td>" + FormatMetric(base.*k) + "</td>";
  h += "<td></td><td></td><td></td><td></td><td></td><td></td><td></td></tr>";
  std::map<std::string, std::vector<std::pair<double, double>>> forget_curves, retain_curves;
  std::string strips = Strips(run, "base_eval/traces", "base θ0");
  for (const PipelineConfig::Method& method : c.methods) {
    const std::string& m = method.name;
    const fs::path dir = fs::path("unlearn") / m;
    const unlearn::UnlearnRunDir u = unlearn::UnlearnRunDir::Open(run / dir);
    h += fmt::format("<tr class=\"method\"><th><a href=\"{}/audit.html\">{}</a></th>", dir.string(), HtmlEscape(m));
    for (const auto& [k, label] : kColumns) h += "<td>" + FormatMetric(u.metrics().*k) + "</td>";
    for (const char* q : {"int8", "int4"}) {
      auto it = u.quantized().find(q);
      const unlearn::QuantizedRow row = it == u.quantized().end() ? unlearn::QuantizedRow{} : it->second;
      h += "<td>" + FormatMetric(row.fc) + "</td><td>" + FormatMetric(row.recovery) + "</td>";
    }
    const auto& rt = u.retrain();
    // A TorchScript policy's distance is its action distance, as bench_unlearn's columns.
    h += "<td>" + FormatMetric(rt ? rt->forget_distance() : std::nullopt) + "</td><td>" +
         FormatMetric(rt ? rt->retain_distance() : std::nullopt) + "</td><td>" + FormatMetric(u.seconds_unlearn()) +
         "</td></tr>";
    for (const unlearn::CurvePoint& p : u.curve()) {
      forget_curves[m].emplace_back(static_cast<double>(p.step), p.forget_ce);
      retain_curves[m].emplace_back(static_cast<double>(p.step), p.retain_ce);
    }
    strips += Strips(run, dir / "traces/unlearned", "after " + m);
  }
  h += "</table><p>FC: forget CE; RC: −retain CE; FAD / RAD: exact-match (and token) accuracy drops against θ0; "
       "recovery: forget exact-match accuracy regained by round-to-nearest quantization. docs/unlearn.md defines "
       "each.</p>";
  h += RobustnessSection(run, c);
  h += "<h2>Loss curves (training batches)</h2><div id=\"curves\">" +
       unlearn::SvgLinePlot(forget_curves, "step", "forget CE") +
       unlearn::SvgLinePlot(retain_curves, "step", "retain CE") + "</div>";
  if (!strips.empty()) h += "<h2>Closed-loop episodes, before and after</h2><div id=\"strips\">" + strips + "</div>";
  h += "</body></html>\n";
  WriteFileAtomic(run / "report.html", h);
}

}  // namespace vlaf::pipeline
