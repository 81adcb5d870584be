// vlaf run
#include <fmt/format.h>

#include <iostream>
#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "pipeline/pipeline.h"

namespace vlaf::cli {

namespace {

std::string Num(const nlohmann::json& j, const char* key) {
  return j.contains(key) && j[key].is_number() ? fmt::format("{:8.3f}", j[key].get<double>()) : fmt::format("{:>8}", "-");
}

}  // namespace

void AddRunCommands(CLI::App& app) {
  auto o = std::make_shared<pipeline::RunOptions>();
  auto json_out = std::make_shared<bool>(false);
  CLI::App* r = app.add_subcommand("run", "Run a whole pipeline (ingest to audit report), skipping unchanged stages");
  r->add_option("PIPELINE", o->pipeline, "Pipeline file (configs/pipelines/NAME.yaml)")->required()->check(CLI::ExistingFile);
  r->add_option("--out", o->out, "Run directory (default: out/NAME)");
  r->add_option("--force", o->force, "Redo this stage and what follows even if unchanged (repeatable; 'unlearn' for all methods)");
  r->add_flag("--json", *json_out, "Print the run summary as JSON on stdout");
  r->callback([o, json_out] {
    const nlohmann::json s = pipeline::RunPipeline(*o);
    if (*json_out) {
      std::cout << s.dump(2) << "\n";
      return;
    }
    size_t ran = 0;
    for (const auto& st : s["stages"]) ran += st["status"] == "ran";
    fmt::print("{}: {} of {} stages ran, the rest were unchanged\nreport: {}\n\n", s["run"].get<std::string>(), ran,
               s["stages"].size(), s["report"].get<std::string>());
    fmt::print("{:<14} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}\n", "method", "FC", "RC", "FAD", "FAD tok", "RAD tok", "TSR",
               "SVR");
    auto row = [](const std::string& name, const nlohmann::json& m) {
      fmt::print("{:<14} {} {} {} {} {} {} {}\n", name, Num(m, "fc"), Num(m, "rc"), Num(m, "fad"), Num(m, "fad_token"),
                 Num(m, "rad_token"), Num(m, "tsr"), Num(m, "svr"));
    };
    nlohmann::json base = s["base"];
    for (const char* drop : {"fad", "fad_token", "rad", "rad_token"}) base.erase(drop);
    if (!s["methods"].empty()) {
      const auto& first = s["methods"].begin().value();
      if (first.contains("tsr_base")) base["tsr"] = first["tsr_base"], base["svr"] = first["svr_base"];
    }
    row("base", base);
    for (const auto& [m, metrics] : s["methods"].items()) row(m, metrics);
  });
}

}  // namespace vlaf::cli
