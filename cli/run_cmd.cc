// vlaf run
#include <fmt/format.h>

#include <algorithm>
#include <iostream>
#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "pipeline/pipeline.h"
#include "util/text_format.h"

namespace vlaf::cli {

namespace {

std::string Num(const std::optional<double>& v) { return fmt::format("{:>8}", FormatMetric(v)); }

void PrintRow(const std::string& name, size_t width, const unlearn::AuditRow& m) {
  fmt::print("{:<{}} {} {} {} {} {} {} {}\n", name, width, Num(m.fc), Num(m.rc), Num(m.fad), Num(m.fad_token),
             Num(m.rad_token), Num(m.tsr), Num(m.svr));
}

}  // namespace

void AddRunCommands(CLI::App& app) {
  auto o = std::make_shared<pipeline::RunOptions>();
  auto json_out = std::make_shared<bool>(false);
  CLI::App* r = app.add_subcommand("run", "Run a whole pipeline (ingest to audit report), skipping unchanged stages");
  r->add_option("PIPELINE", o->pipeline, "Pipeline file (configs/pipelines/NAME.yaml)")
      ->required()
      ->check(CLI::ExistingFile);
  r->add_option("--out", o->out, "Run directory (default: out/NAME)");
  r->add_option("--force", o->force,
                "Redo this stage and what follows even if unchanged (repeatable; 'unlearn' for all methods)");
  r->add_flag("--json", *json_out, "Print the run summary as JSON on stdout");
  r->callback([o, json_out] {
    const pipeline::RunSummary s = pipeline::RunPipeline(*o);
    if (*json_out) {
      std::cout << s.ToJson().dump(2) << "\n";
      return;
    }
    const size_t ran = static_cast<size_t>(std::count_if(
        s.stages.begin(), s.stages.end(), [](const pipeline::StageRun& st) { return st.status == "ran"; }));
    fmt::print("{}: {} of {} stages ran, the rest were unchanged\nreport: {}\n\n", s.run.string(), ran, s.stages.size(),
               s.report.string());
    size_t width = 18;  // the method column fits the longest config name
    for (const auto& [m, metrics] : s.methods) width = std::max(width, m.size());
    fmt::print("{:<{}} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}\n", "method", width, "FC", "RC", "FAD", "FAD tok",
               "RAD tok", "TSR", "SVR");
    PrintRow("base", width, s.base);
    for (const auto& [m, metrics] : s.methods) PrintRow(m, width, metrics);
  });
}

}  // namespace vlaf::cli
