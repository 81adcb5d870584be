// vlaf store info | verify
#include <fmt/format.h>

#include <algorithm>
#include <spdlog/spdlog.h>

#include <iostream>
#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "store/store.h"
#include "util/error.h"

namespace vlaf::cli {
namespace {

using nlohmann::json;

json InfoJson(const store::Store& s) {
  const store::Manifest& m = s.manifest();
  json cameras = json::array();
  for (const auto& c : m.schema.cameras) {
    cameras.push_back(
        {{"name", c.name}, {"height", c.height}, {"width", c.width}, {"channels", c.channels}, {"codec", c.codec}});
  }
  json datasets = json::array();
  for (const auto& d : m.datasets) datasets.push_back(d.spec.name);
  json per_dataset = json::array();
  for (const auto& d : m.datasets) {
    per_dataset.push_back(
        {{"name", d.spec.name},
         {"source_format", d.spec.source_format},
         {"source_version", d.spec.source_version},
         {"source_path", d.spec.source_path},
         {"fps", d.spec.fps},
         {"episodes", d.episodes},
         {"frames", d.frames},
         {"action_dim", d.spec.action_names.size()},
         {"state_dim", d.spec.state_names.size()},
         {"stats", {{"action", store::StatsToJson(d.action_stats)}, {"state", store::StatsToJson(d.state_stats)}}}});
  }
  return {{"path", s.dir().string()},
          {"content_hash", fmt::format("{:016x}", m.content_hash)},
          {"episodes", s.num_episodes()},
          {"frames", s.num_frames()},
          {"datasets", datasets},
          {"action_dim", s.action_dim()},
          {"state_dim", s.state_dim()},
          {"action_names", m.schema.action_names},
          {"state_names", m.schema.state_names},
          {"cameras", cameras},
          {"image_bytes", m.image_bytes},
          {"image_parts", m.image_parts},
          {"strings", m.num_strings},
          {"stats", {{"action", store::StatsToJson(m.action_stats)}, {"state", store::StatsToJson(m.state_stats)}}},
          {"per_dataset", per_dataset}};
}

void PrintStats(const char* what, const std::vector<std::string>& names, const store::DimStats& st) {
  if (names.empty()) return;
  fmt::print("{} statistics:\n  {:<22} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}\n", what, "dim", "min", "q01", "mean",
             "std", "q99", "max");
  for (size_t i = 0; i < names.size(); ++i) {
    fmt::print("  {:<22} {:>10.4g} {:>10.4g} {:>10.4g} {:>10.4g} {:>10.4g} {:>10.4g}\n", names[i], st.min[i], st.q01[i],
               st.mean[i], st.std[i], st.q99[i], st.max[i]);
  }
}

void PrintInfo(const store::Store& s) {
  const store::Manifest& m = s.manifest();
  fmt::print("store {}  (content hash {:016x})\n", s.dir().string(), m.content_hash);
  const auto referenced = std::count_if(m.image_parts.begin(), m.image_parts.end(),
                                        [](const std::string& p) { return std::filesystem::path(p).is_absolute(); });
  fmt::print(
      "{} episodes, {} frames, {} strings, {:.1f} MiB image blob in {} part{}{}\n", s.num_episodes(), s.num_frames(),
      m.num_strings, static_cast<double>(m.image_bytes) / (1 << 20), m.image_parts.size(),
      m.image_parts.size() == 1 ? "" : "s",
      referenced ? fmt::format(" ({} source file{} read in place)", referenced, referenced == 1 ? "" : "s") : "");
  for (const auto& d : m.datasets) {
    fmt::print("dataset {}: {} {} from {}, {} episodes, {} frames, {} fps\n", d.spec.name, d.spec.source_format,
               d.spec.source_version, d.spec.source_path, d.episodes, d.frames, d.spec.fps);
  }
  for (const auto& c : m.schema.cameras) {
    fmt::print("camera {}: {}x{}x{} {}\n", c.name, c.height, c.width, c.channels, c.codec);
  }
  // Statistics across datasets with different units mean little; show each dataset's own.
  if (m.datasets.size() == 1) {
    PrintStats("action", m.schema.action_names, m.action_stats);
    PrintStats("state", m.schema.state_names, m.state_stats);
    return;
  }
  for (const auto& d : m.datasets) {
    PrintStats((d.spec.name + " action").c_str(), d.spec.action_names, d.action_stats);
    PrintStats((d.spec.name + " state").c_str(), d.spec.state_names, d.state_stats);
  }
}

}  // namespace

void AddStoreCommands(CLI::App& app) {
  CLI::App* store = app.add_subcommand("store", "Inspect and check a store");
  store->require_subcommand(1);

  struct InfoOptions {
    std::string dir;
    bool json = false;
  };
  auto info_opts = std::make_shared<InfoOptions>();
  CLI::App* info = store->add_subcommand("info", "Print a store's schema, counts and statistics");
  info->add_option("STORE", info_opts->dir, "Store directory")->required();
  info->add_flag("--json", info_opts->json, "Machine-readable JSON on stdout");
  info->callback([info_opts] {
    auto s = store::Store::Open(info_opts->dir);
    if (info_opts->json) {
      std::cout << InfoJson(*s).dump(2) << "\n";
    } else {
      PrintInfo(*s);
    }
  });

  auto verify_opts = std::make_shared<InfoOptions>();
  CLI::App* verify =
      store->add_subcommand("verify", "Recompute the xxHash64 of every file; exit 1 naming each file that differs");
  verify->add_option("STORE", verify_opts->dir, "Store directory")->required();
  verify->add_flag("--json", verify_opts->json, "Machine-readable JSON on stdout");
  verify->callback([verify_opts] {
    std::vector<std::string> problems = store::Verify(verify_opts->dir);
    if (verify_opts->json) {
      std::cout << json{{"path", verify_opts->dir}, {"ok", problems.empty()}, {"problems", problems}}.dump(2) << "\n";
    } else if (problems.empty()) {
      fmt::print("{}: OK\n", verify_opts->dir);
    }
    if (!problems.empty()) {
      for (const auto& p : problems) spdlog::error("{}", p);
      Fail("{}: verification failed ({} problem{})", verify_opts->dir, problems.size(),
           problems.size() == 1 ? "" : "s");
    }
  });
}

}  // namespace vlaf::cli
