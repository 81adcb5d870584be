// vlaf ingest rlds | lerobot | zarr
#include <fmt/format.h>

#include <algorithm>
#include <functional>
#include <iostream>
#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "ingest/ingest.h"
#include "store/store.h"
#include "util/mpi_world.h"

namespace vlaf::cli {
namespace {

// Options every ingest subcommand shares.
struct CommonArgs {
  std::vector<std::string> dirs;
  std::string out;
  std::string on_error = "fail";
  int threads = 0;
  bool append = false;
  bool json = false;
};

void AddCommonOptions(CLI::App* cmd, CommonArgs* a, const char* what) {
  cmd->add_option("DIR", a->dirs, what)->required()->check(CLI::ExistingDirectory);
  cmd->add_option("--out", a->out, "Store directory to write (replaced atomically)")->required();
  cmd->add_flag("--append", a->append, "Keep the datasets already in --out and add these");
  cmd->add_option("--on-error", a->on_error,
                  "fail: any bad episode aborts and nothing is committed; skip: bad episodes "
                  "are left out, counted and listed in the manifest")
      ->check(CLI::IsMember({"fail", "skip"}));
  cmd->add_option("--threads", a->threads,
                  "Shards / files decoded in parallel per process (the store is the same for any value); 0: "
                  "this machine's cores over the mpirun ranks on it")
      ->capture_default_str()
      ->check(CLI::Range(0, 256));
  cmd->add_flag("--json", a->json, "Machine-readable summary on stdout");
}

// Ingests every DIR, as `source_of` describes it, as the shared options say; prints the result.
void RunIngest(const CommonArgs& a, const std::function<ingest::Source(const std::string& dir)>& source_of) {
  ingest::IngestJob job;
  for (const auto& dir : a.dirs) job.sources.push_back(source_of(dir));
  job.out = a.out;
  job.append = a.append;
  job.skip_bad_episodes = a.on_error == "skip";
  job.threads = a.threads;
  const std::vector<ingest::IngestSummary> done = ingest::IngestSources(job);
  nlohmann::json report = nlohmann::json::array();
  for (size_t i = 0; i < done.size(); ++i) {
    const ingest::IngestSummary& s = done[i];
    report.push_back({{"dataset", s.dataset},
                      {"source", a.dirs[i]},
                      {"config", s.config.string()},
                      {"episodes", s.episodes},
                      {"frames", s.frames},
                      {"image_bytes", s.image_bytes},
                      {"files", s.files.size()},
                      {"skipped", s.skipped}});
  }
  if (!World::Get().is_root()) return;  // under mpirun, rank 0 speaks for the job
  auto store = store::Store::Open(a.out);
  if (a.json) {
    std::cout << nlohmann::json{{"store", a.out},
                                {"content_hash", fmt::format("{:016x}", store->manifest().content_hash)},
                                {"episodes", store->num_episodes()},
                                {"frames", store->num_frames()},
                                {"ingested", report}}
                     .dump(2)
              << "\n";
  } else {
    fmt::print("{}: {} episodes, {} frames in {} dataset(s)\n", a.out, store->num_episodes(), store->num_frames(),
               store->manifest().datasets.size());
  }
}

struct RldsArgs : CommonArgs {
  std::string split, config, images = "copy";
  bool no_verify_crc = false, require_config = false;
};

void AddRlds(CLI::App* ingest) {
  auto r = std::make_shared<RldsArgs>();
  CLI::App* rlds =
      ingest->add_subcommand("rlds", "Open X-Embodiment / TFDS RLDS dataset directories (TFRecord shards)");
  AddCommonOptions(rlds, r.get(), "TFDS version directories (with dataset_info.json); each becomes a dataset");
  rlds->add_option("--split", r->split, "Only this split (default: all splits)");
  rlds->add_option("--config", r->config, "Dataset config YAML (default: configs/datasets/ entry matching the name)")
      ->check(CLI::ExistingFile);
  rlds->add_flag("--no-verify-crc", r->no_verify_crc, "Skip the TFRecord CRC-32C checks");
  rlds->add_option("--images", r->images,
                   "copy: the store holds the images' bytes; reference: it reads them in place from the shards, "
                   "which must then stay where they are, unchanged (store verify checks them)")
      ->capture_default_str()
      ->check(CLI::IsMember({"copy", "reference"}));
  rlds->add_flag("--require-config", r->require_config,
                 "Refuse a dataset with no config in configs/datasets/ instead of inferring its "
                 "key mapping from features.json (inference is logged; it keeps the gripper as "
                 "the source encodes it)");
  rlds->callback([r] {
    RunIngest(*r, [&](const std::string& dir) {
      ingest::Source s;
      s.format = ingest::Source::Format::kRlds;
      s.rlds.dir = dir;
      s.rlds.split = r->split;
      s.rlds.config = r->config;
      s.rlds.verify_crc = !r->no_verify_crc;
      s.rlds.infer_config = !r->require_config;
      s.rlds.reference_images = r->images == "reference";
      return s;
    });
  });
}

struct LerobotArgs : CommonArgs {
  std::string name, cameras, instruction, video_codec = "png";
  int jpeg_quality = 95;
};

void AddLerobot(CLI::App* ingest) {
  auto l = std::make_shared<LerobotArgs>();
  CLI::App* lerobot =
      ingest->add_subcommand("lerobot", "LeRobot datasets, codebase v2.0 / v2.1 / v3.0 (parquet + mp4)");
  AddCommonOptions(lerobot, l.get(), "LeRobot dataset roots (meta/, data/, videos/)");
  lerobot->add_option("--name", l->name, "Dataset name in the store (default: directory name)");
  lerobot->add_option("--cameras", l->cameras,
                      "Comma-separated camera features to ingest, or \"none\" for the tables "
                      "alone (default: all)");
  lerobot->add_option("--instruction", l->instruction,
                      "Use this instruction on every step instead of the LeRobot task text");
  lerobot->add_option("--video-codec", l->video_codec, "Store decoded video frames as png or jpeg")
      ->check(CLI::IsMember({"png", "jpeg"}));
  lerobot->add_option("--jpeg-quality", l->jpeg_quality, "JPEG quality for --video-codec jpeg")
      ->check(CLI::Range(1, 100));
  lerobot->callback([l] {
    if (l->name.size() > 0 && l->dirs.size() > 1) {
      throw CLI::ValidationError("--name", "give one DIR with --name");
    }
    RunIngest(*l, [&](const std::string& dir) {
      ingest::Source s;
      s.format = ingest::Source::Format::kLerobot;
      s.lerobot.dir = dir;
      s.lerobot.name = l->name;
      for (size_t p = 0; !l->cameras.empty() && p != std::string::npos;) {
        size_t q = l->cameras.find(',', p);
        s.lerobot.cameras.push_back(l->cameras.substr(p, q == std::string::npos ? q : q - p));
        p = q == std::string::npos ? q : q + 1;
      }
      s.lerobot.instruction = l->instruction;
      s.lerobot.video_codec = l->video_codec;
      s.lerobot.jpeg_quality = l->jpeg_quality;
      return s;
    });
  });
}

struct ZarrArgs : CommonArgs {
  std::string name, config, instruction;
};

void AddZarr(CLI::App* ingest) {
  auto z = std::make_shared<ZarrArgs>();
  CLI::App* zarr = ingest->add_subcommand(
      "zarr", "Zarr v2 replay buffers in Diffusion Policy's layout (e.g. pusht_cchi_v7_replay.zarr)");
  AddCommonOptions(zarr, z.get(), "Zarr groups (.zgroup, data/, meta/episode_ends)");
  zarr->add_option("--name", z->name, "Dataset name in the store (default: the directory stem)");
  zarr->add_option("--config", z->config,
                   "format: zarr dataset config YAML (default: the configs/datasets/ entry "
                   "naming the directory stem)")
      ->check(CLI::ExistingFile);
  zarr->add_option("--instruction", z->instruction,
                   "Use this instruction on every step instead of the config's task_text");
  zarr->callback([z] {
    if (z->name.size() > 0 && z->dirs.size() > 1) {
      throw CLI::ValidationError("--name", "give one DIR with --name");
    }
    RunIngest(*z, [&](const std::string& dir) {
      ingest::Source s;
      s.format = ingest::Source::Format::kZarr;
      s.zarr.dir = dir;
      s.zarr.name = z->name;
      s.zarr.config = z->config;
      s.zarr.instruction = z->instruction;
      return s;
    });
  });
}

}  // namespace

void AddIngestCommands(CLI::App& app) {
  CLI::App* ingest = app.add_subcommand("ingest", "Read demonstrations into a store");
  ingest->require_subcommand(1);
  AddRlds(ingest);
  AddLerobot(ingest);
  AddZarr(ingest);
}

}  // namespace vlaf::cli
