// vlaf ingest rlds
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <iostream>
#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "ingest/ingest.h"
#include "store/store.h"

namespace vlaf::cli {
namespace {

struct RldsArgs {
  std::vector<std::string> dirs;
  std::string out;
  std::string split;
  std::string config;
  bool no_verify_crc = false;
  bool append = false;
  bool json = false;
};

void RunRlds(const RldsArgs& a) {
  std::unique_ptr<store::Store> base;
  if (a.append && std::filesystem::exists(a.out)) base = store::Store::Open(a.out);
  store::StoreWriter writer(a.out, base.get());
  nlohmann::json report = nlohmann::json::array();
  for (const auto& dir : a.dirs) {
    ingest::RldsOptions opt;
    opt.dir = dir;
    opt.split = a.split;
    opt.config = a.config;
    opt.config_dir = ingest::DefaultConfigDir();
    opt.verify_crc = !a.no_verify_crc;
    ingest::IngestSummary s = ingest::IngestRlds(opt, &writer);
    spdlog::info("{}: {} episodes, {} frames, {:.1f} MiB of images (config {})", s.dataset,
                 s.episodes, s.frames, static_cast<double>(s.image_bytes) / (1 << 20),
                 s.config.string());
    report.push_back({{"dataset", s.dataset}, {"source", dir}, {"config", s.config.string()},
                      {"episodes", s.episodes}, {"frames", s.frames},
                      {"image_bytes", s.image_bytes}, {"files", s.files.size()}});
  }
  writer.Commit();
  auto store = store::Store::Open(a.out);
  if (a.json) {
    std::cout << nlohmann::json{{"store", a.out},
                                {"content_hash", fmt::format("{:016x}",
                                                             store->manifest().content_hash)},
                                {"episodes", store->num_episodes()},
                                {"frames", store->num_frames()},
                                {"ingested", report}}.dump(2)
              << "\n";
  } else {
    fmt::print("{}: {} episodes, {} frames in {} dataset(s)\n", a.out, store->num_episodes(),
               store->num_frames(), store->manifest().datasets.size());
  }
}

}  // namespace

void AddIngestCommands(CLI::App& app) {
  CLI::App* ingest = app.add_subcommand("ingest", "Read demonstrations into a store");
  ingest->require_subcommand(1);

  auto a = std::make_shared<RldsArgs>();
  CLI::App* rlds = ingest->add_subcommand(
      "rlds", "Open X-Embodiment / TFDS RLDS dataset directories (TFRecord shards)");
  rlds->add_option("DIR", a->dirs,
                   "TFDS version directories (with dataset_info.json); each becomes a dataset")
      ->required()
      ->check(CLI::ExistingDirectory);
  rlds->add_option("--out", a->out, "Store directory to write (replaced atomically)")
      ->required();
  rlds->add_option("--split", a->split, "Only this split (default: all splits)");
  rlds->add_option("--config", a->config,
                   "Dataset config YAML (default: configs/datasets/ entry matching the name)")
      ->check(CLI::ExistingFile);
  rlds->add_flag("--no-verify-crc", a->no_verify_crc, "Skip the TFRecord CRC-32C checks");
  rlds->add_flag("--append", a->append,
                 "Keep the datasets already in --out and add these to them");
  rlds->add_flag("--json", a->json, "Machine-readable summary on stdout");
  rlds->callback([a] { RunRlds(*a); });
}

}  // namespace vlaf::cli
