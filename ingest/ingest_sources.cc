#include <spdlog/spdlog.h>

#include <algorithm>
#include <thread>

#include "ingest/ingest.h"
#include "util/config_dir.h"

namespace vlaf::ingest {

std::vector<IngestSummary> IngestSources(const IngestJob& job) {
  const int threads = job.threads > 0 ? job.threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  std::unique_ptr<store::Store> base;
  if (job.append && std::filesystem::exists(job.out)) base = store::Store::Open(job.out);
  store::StoreWriter writer(job.out, base.get());
  std::vector<IngestSummary> out;
  for (Source s : job.sources) {
    IngestSummary sum;
    if (s.format == Source::Format::kRlds) {
      if (s.rlds.config_dir.empty()) s.rlds.config_dir = DefaultConfigDir();
      s.rlds.threads = threads;
      s.rlds.skip_bad_episodes = job.skip_bad_episodes;
      sum = IngestRlds(s.rlds, &writer);
    } else if (s.format == Source::Format::kZarr) {
      s.zarr.threads = threads;
      s.zarr.skip_bad_episodes = job.skip_bad_episodes;
      sum = IngestZarr(s.zarr, &writer);
    } else {
      s.lerobot.threads = threads;
      s.lerobot.skip_bad_episodes = job.skip_bad_episodes;
      sum = IngestLerobot(s.lerobot, &writer);
    }
    spdlog::info("{}: {} episodes, {} frames, {:.1f} MiB of images{}{}", sum.dataset, sum.episodes, sum.frames,
                 static_cast<double>(sum.image_bytes) / (1 << 20),
                 sum.config.empty() ? "" : " (config " + sum.config.string() + ")",
                 sum.skipped.empty() ? "" : fmt::format(", {} skipped", sum.skipped.size()));
    for (const auto& why : sum.skipped) spdlog::warn("skipped: {}", why);
    out.push_back(std::move(sum));
  }
  writer.Commit();
  return out;
}

}  // namespace vlaf::ingest
