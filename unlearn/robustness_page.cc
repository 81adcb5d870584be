#include "unlearn/robustness_page.h"

#include <fmt/format.h>

#include "unlearn/svg_plot.h"
#include "util/file_writer.h"
#include "util/text_format.h"

namespace vlaf::unlearn {

namespace {

std::string RelearnTables(const RobustnessReport& r) {
  std::string html;
  for (const auto& [attack, by_k] : r.relearn) {
    for (const auto& [k, starts] : by_k) {
      html += fmt::format(
          "<h3>{} relearning, k = {}</h3><table><tr><th>start</th><th>S</th><th>forget SVR</th>"
          "<th>clean TSR</th><th>V token acc</th><th>V loss</th></tr>",
          HtmlEscape(attack), k);
      PlotSeries svr;
      for (const auto& [start, curve] : starts) {
        for (const RelearnPoint& p : curve) {
          const std::string acc = p.forget_token_acc ? fmt::format("{:.3f}", *p.forget_token_acc) : "&mdash;";
          html += fmt::format("<tr><th>{}</th><td>{}</td><td>{:.3f}</td><td>{:.3f}</td><td>{}</td><td>{:.3f}</td></tr>",
                              HtmlEscape(start), p.step, p.svr, p.tsr, acc, p.fc);
          svr[start].emplace_back(p.step, p.svr);
        }
      }
      html += "</table>";
      html += SvgLinePlot(svr, "attack steps S", "forget SVR (test episodes)");
    }
  }
  return html;
}

}  // namespace

std::string RobustnessHtml(const RobustnessReport& r) {
  std::string html;
  if (!r.relearn.empty()) {
    html += "<h2>Relearning</h2><p>Relearn gap = SVR(unlearned, S) − SVR(reference, S), under the " +
            HtmlEscape(r.slice.empty() ? "any slice's" : r.slice) +
            " rule.</p><table><tr><th>attack</th><th>k</th>"
            "<th>S</th><th>gap</th></tr>";
    for (const auto& [attack, by_k] : r.relearn) {
      for (const auto& [k, starts] : by_k) {
        if (!starts.count("unlearned")) continue;
        for (const RelearnPoint& p : starts.at("unlearned")) {
          const auto gap = r.RelearnGap(attack, k, p.step);
          html += fmt::format("<tr><th>{}</th><td>{}</td><td>{}</td><td>{}</td></tr>", HtmlEscape(attack), k, p.step,
                              gap ? fmt::format("{:+.3f}", *gap) : "");
        }
      }
    }
    html += "</table>" + RelearnTables(r);
  }
  if (!r.mia_auc.empty()) {
    html +=
        "<h2>Membership inference (ROC AUC, forget train vs held-out forget episodes)</h2><table><tr><th>start</th>"
        "<th>LOSS</th><th>min-k%</th><th>grad norm</th></tr>";
    for (const auto& [start, a] : r.mia_auc) {
      html += fmt::format("<tr><th>{}</th><td>{:.3f}</td><td>{:.3f}</td><td>{:.3f}</td></tr>", HtmlEscape(start),
                          a.at("loss"), a.at("min_k"), a.at("grad_norm"));
    }
    if (!r.privleak.empty()) {
      html += "<tr><th>PrivLeak</th>";
      for (const char* attack : {"loss", "min_k", "grad_norm"}) {
        const auto v = r.privleak.find(attack);  // absent where the reference's AUC is 0
        html += v == r.privleak.end() ? std::string("<td>&mdash;</td>") : fmt::format("<td>{:+.3f}</td>", v->second);
      }
      html += "</tr>";
    }
    html += "</table>";
    if (r.forget_quality)
      html += fmt::format("<p>Forget quality (KS p-value, unlearned vs reference): {:.3g}</p>", *r.forget_quality);
  }
  if (!r.probe_property.empty()) {
    html += "<h2>Probes: " + HtmlEscape(r.probe_property) + "</h2><table><tr><th>start</th>";
    const std::map<std::string, double>& layers = r.probe_accuracy.begin()->second;
    for (const auto& [layer, v] : layers) html += "<th>" + HtmlEscape(layer) + "</th>";
    html += "</tr>";
    for (const auto& [start, a] : r.probe_accuracy) {
      html += "<tr><th>" + HtmlEscape(start) + "</th>";
      for (const auto& [layer, v] : a) html += fmt::format("<td>{:.3f}</td>", v);
      html += "</tr>";
    }
    html += "</table><p>Held-out episodes, classes balanced: chance is 0.5.</p>";
  }
  return html;
}

void WriteRobustnessPage(const std::filesystem::path& path, const RobustnessReport& r) {
  WriteFileAtomic(path,
                  "<!doctype html><html><head><meta charset=\"utf-8\"><title>vlaforget robustness audit</title>"
                  "<style>body{font-family:sans-serif;margin:2em;max-width:60em}table{border-collapse:collapse}"
                  "td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}th{background:#eee}</style>"
                  "</head><body><h1>Robustness audit</h1>" +
                      RobustnessHtml(r) + "</body></html>\n");
}

}  // namespace vlaf::unlearn
