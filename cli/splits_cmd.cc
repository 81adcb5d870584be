// vlaf splits make | stats | report
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <iostream>
#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "splits/splits.h"
#include "util/error.h"

namespace vlaf::cli {

namespace {

void PrintCounts(const nlohmann::json& counts) {
  fmt::print("{:<6}", "split");
  for (const char* r : splits::kRoleNames) fmt::print(" {:>9}", r);
  fmt::print(" {:>9}\n", "total");
  for (const char* s : {"train", "val", "test", "all"}) {
    fmt::print("{:<6}", s);
    for (const char* r : splits::kRoleNames) fmt::print(" {:>9}", counts[s][r].get<uint64_t>());
    fmt::print(" {:>9}\n", counts[s]["total"].get<uint64_t>());
  }
}

// What the splits commands read off the command line (one set, shared by the three).
struct Args {
  std::string store, request, out, dir, camera, partition_from;
  std::optional<uint64_t> seed;
  bool dedup = false, json = false;
  int top = 10;
  splits::ReportOptions report;
};

void AddMake(CLI::App* cmd, const std::shared_ptr<Args>& a) {
  CLI::App* make = cmd->add_subcommand("make", "Make the splits of a request (writes DIR/)");
  make->add_option("STORE", a->store, "Store directory (embedded with `vlaf index embed`)")
      ->required()
      ->check(CLI::ExistingDirectory);
  make->add_option("--request", a->request, "Request YAML (configs/requests/)")->required()->check(CLI::ExistingFile);
  make->add_option("--out", a->out, "Output directory, replaced atomically")->required();
  make->add_option("--seed", a->seed, "Override the request's seed");
  make->add_flag("--dedup", a->dedup, "Move or drop retain-side copies of forget episodes as the request says");
  make->add_option("--partition-from", a->partition_from,
                   "Keep the train / val / test of these splits of the same store (the ones the "
                   "policy was trained on)")
      ->check(CLI::ExistingDirectory);
  make->add_flag("--json", a->json, "Print splits.json's counts as JSON on stdout");
  make->callback([a] {
    auto store = store::Store::Open(a->store);
    splits::Request request = splits::LoadRequest(a->request);
    if (a->seed) request.seed = *a->seed;
    splits::MakeOptions options;
    options.dedup = a->dedup;
    if (!a->partition_from.empty()) {
      options.partition = splits::SplitsDir::Open(a->partition_from).Partition(*store);
      options.partition_from = a->partition_from;
    }
    const splits::Splits s = splits::MakeSplits(*store, request, options);
    splits::WriteSplits(*store, request, s, a->out);
    for (const auto& w : s.warnings) spdlog::warn("{}", w);
    const auto dir = splits::SplitsDir::Open(a->out);
    if (a->json) {
      const auto& j = dir.info();
      std::cout << nlohmann::json{{"dir", a->out},
                                  {"counts", j["counts"]},
                                  {"selected", j["selected"]},
                                  {"boundary", j["boundary"]},
                                  {"mismatch", j["mismatch"]},
                                  {"leaks", j["leaks"].size()},
                                  {"warnings", j["warnings"]}}
                       .dump(2)
                << "\n";
      return;
    }
    fmt::print("{}: request \"{}\", {} selected, seed {}\n", a->out, request.name, s.selected.size(), request.seed);
    PrintCounts(dir.info()["counts"]);
    fmt::print("{} mismatch pairs, {} boundary members, {} leak(s) ({})\n", s.mismatch.size(),
               s.boundary.members.size(), s.leaks.size(), s.dedup);
  });
}

void AddStats(CLI::App* cmd, const std::shared_ptr<Args>& a) {
  CLI::App* stats = cmd->add_subcommand("stats", "Counts, task balance, instructions per role, boundary size");
  stats->add_option("DIR", a->dir, "Splits directory")->required()->check(CLI::ExistingDirectory);
  stats->add_option("--store", a->store, "The store, if it moved since the splits were made");
  stats->add_option("--top", a->top, "Instructions listed per role")->capture_default_str();
  stats->add_flag("--json", a->json, "Machine-readable output on stdout");
  stats->callback([a] {
    const auto dir = splits::SplitsDir::Open(a->dir);
    auto store = dir.OpenStore(a->store);
    const nlohmann::json st = splits::SplitStats(dir, *store, a->top);
    if (a->json) {
      std::cout << st.dump(2) << "\n";
      return;
    }
    PrintCounts(st["counts"]);
    fmt::print("\ntask balance (share of each split; forget / retain / boundary)\n");
    for (const auto& t : st["tasks"]) {
      fmt::print("  {:<40}", t["task"].get<std::string>());
      for (const char* s : {"train", "val", "test"}) {
        const auto& c = t[s];
        fmt::print("  {} {:5.1f}% ({}/{}/{})", s, 100 * c["share"].get<double>(), c["forget"].get<uint64_t>(),
                   c["retain"].get<uint64_t>(), c["boundary"].get<uint64_t>());
      }
      fmt::print("\n");
    }
    for (const char* r : {"forget", "retain", "boundary"}) {
      const auto& ins = st["instructions"][r];
      fmt::print("\n{} instructions ({} distinct)\n", r, ins["distinct"].get<uint64_t>());
      for (const auto& i : ins["top"]) {
        fmt::print("  {:>5}  {}\n", i["episodes"].get<uint64_t>(), i["instruction"].get<std::string>());
      }
    }
    fmt::print("\nboundary members per channel:");
    for (const auto& [c, n] : st["boundary"]["per_channel"].items()) fmt::print(" {} {}", c, n.get<uint64_t>());
    fmt::print("\nmismatch pairs: {} ({} same instruction); leaks: {}\n", st["mismatch"]["pairs"].get<uint64_t>(),
               st["mismatch"]["same_instruction"].get<uint64_t>(), st["leaks"].get<uint64_t>());
    for (const auto& w : st["warnings"]) fmt::print("warning: {}\n", w.get<std::string>());
  });
}

void AddReport(CLI::App* cmd, const std::shared_ptr<Args>& a) {
  CLI::App* report = cmd->add_subcommand("report", "One self-contained HTML page to inspect the splits");
  report->add_option("DIR", a->dir, "Splits directory")->required()->check(CLI::ExistingDirectory);
  report->add_option("--out", a->out, "HTML file to write")->required();
  report->add_option("--store", a->store, "The store, if it moved since the splits were made");
  report->add_option("--camera", a->camera, "Camera shown (default: each frame's first camera with an image)");
  report->add_option("--thumb", a->report.thumb, "Thumbnail size in pixels")
      ->capture_default_str()
      ->check(CLI::Range(8, 512));
  report->add_option("--frames", a->report.frames, "Frames shown per episode")
      ->capture_default_str()
      ->check(CLI::Range(1, 16));
  report->add_option("--page-size", a->report.page_size, "Mismatch rows per page")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  report->callback([a] {
    const auto dir = splits::SplitsDir::Open(a->dir);
    auto store = dir.OpenStore(a->store);
    if (!a->camera.empty()) {
      const auto& cams = store->manifest().schema.cameras;
      auto it = std::find_if(cams.begin(), cams.end(), [&](const auto& c) { return c.name == a->camera; });
      if (it == cams.end()) Fail("{}: no camera named \"{}\"", store->dir().string(), a->camera);
      a->report.camera = static_cast<int>(it - cams.begin());
    }
    splits::WriteReport(dir, *store, a->out, a->report);
    fmt::print("{}\n", a->out);
  });
}

}  // namespace

void AddSplitsCommands(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand(
      "splits", "Unlearning requests -> forget / retain / boundary sets in train / val / test splits");
  cmd->require_subcommand(1);
  auto a = std::make_shared<Args>();
  AddMake(cmd, a);
  AddStats(cmd, a);
  AddReport(cmd, a);
}

}  // namespace vlaf::cli
