#include <spdlog/spdlog.h>

#include <nlohmann/json.hpp>

#include "ingest/ingest.h"
#include "util/config_dir.h"
#include "util/error.h"
#include "util/mpi_world.h"

namespace vlaf::ingest {

namespace fs = std::filesystem;

namespace {

// Reads source `s`'s share `share` into `writer`, with the job's settings.
IngestSummary IngestOne(Source s, const IngestJob& job, int threads, Share share, store::StoreWriter* writer) {
  if (s.format == Source::Format::kRlds) {
    if (s.rlds.config_dir.empty()) s.rlds.config_dir = DefaultConfigDir();
    s.rlds.threads = threads;
    s.rlds.skip_bad_episodes = job.skip_bad_episodes;
    s.rlds.share = share;
    return IngestRlds(s.rlds, writer);
  }
  if (s.format == Source::Format::kZarr) {
    s.zarr.threads = threads;
    s.zarr.skip_bad_episodes = job.skip_bad_episodes;
    s.zarr.share = share;
    return IngestZarr(s.zarr, writer);
  }
  s.lerobot.threads = threads;
  s.lerobot.skip_bad_episodes = job.skip_bad_episodes;
  s.lerobot.share = share;
  return IngestLerobot(s.lerobot, writer);
}

void LogSummary(const IngestSummary& sum) {
  spdlog::info("{}: {} episodes, {} frames, {:.1f} MiB of images{}{}", sum.dataset, sum.episodes, sum.frames,
               static_cast<double>(sum.image_bytes) / (1 << 20),
               sum.config.empty() ? "" : " (config " + sum.config.string() + ")",
               sum.skipped.empty() ? "" : fmt::format(", {} skipped", sum.skipped.size()));
  for (const auto& why : sum.skipped) spdlog::warn("skipped: {}", why);
}

nlohmann::json ToJson(const IngestSummary& s) {
  std::vector<std::string> files;
  for (const auto& f : s.files) files.push_back(f.string());
  return {{"dataset", s.dataset}, {"config", s.config.string()},  {"episodes", s.episodes},
          {"frames", s.frames},   {"image_bytes", s.image_bytes}, {"files", files},
          {"skipped", s.skipped}};
}

// Adds rank `part`'s summary (`j`, from ToJson) of the same source into `into`.
void Accumulate(const nlohmann::json& j, IngestSummary* into) {
  into->dataset = j.at("dataset").get<std::string>();
  into->config = j.at("config").get<std::string>();
  into->episodes += j.at("episodes").get<uint64_t>();
  into->frames += j.at("frames").get<uint64_t>();
  into->image_bytes += j.at("image_bytes").get<uint64_t>();
  for (const auto& f : j.at("files")) into->files.emplace_back(f.get<std::string>());
  for (const auto& why : j.at("skipped")) into->skipped.push_back(why.get<std::string>());
}

std::vector<IngestSummary> IngestAlone(const IngestJob& job, int threads) {
  std::unique_ptr<store::Store> base;
  if (job.append && fs::exists(job.out)) base = store::Store::Open(job.out);
  store::StoreWriter writer(job.out, base.get());
  std::vector<IngestSummary> out;
  for (const Source& s : job.sources) {
    out.push_back(IngestOne(s, job, threads, Share{}, &writer));
    LogSummary(out.back());
  }
  writer.Commit();
  return out;
}

// Each rank writes its share of source s as the part store TEMP/part-<s>-<rank>; rank 0 owns the
// writer whose temporary directory TEMP is, so a failure anywhere removes every part with it.
std::vector<IngestSummary> IngestTogether(const IngestJob& job, int threads, World& world) {
  std::unique_ptr<store::Store> base;
  std::unique_ptr<store::StoreWriter> writer;
  std::string temp;
  world.RunOnAllRanks("ingest " + job.out.string(), [&] {
    if (!world.is_root()) return;
    if (job.append && fs::exists(job.out)) base = store::Store::Open(job.out);
    writer = std::make_unique<store::StoreWriter>(job.out, base.get());
    temp = writer->temp_dir().string();
  });
  temp = world.Broadcast(temp);
  auto part_dir = [&](size_t source, int rank) {
    return fs::path(temp) / fmt::format("part-{:03d}-{:05d}", source, rank);
  };
  std::vector<IngestSummary> mine;
  world.RunOnAllRanks("ingest " + job.out.string(), [&] {
    if (!fs::is_directory(temp)) {
      Fail(
          "{}: rank {} cannot see the store's temporary directory; the store must be on a file system every rank "
          "shares",
          temp, world.rank());
    }
    for (size_t s = 0; s < job.sources.size(); ++s) {
      store::StoreWriter part(part_dir(s, world.rank()));
      mine.push_back(IngestOne(job.sources[s], job, threads, Share{world.rank(), world.size()}, &part));
      part.Commit();
    }
  });
  nlohmann::json own = nlohmann::json::array();
  for (const auto& s : mine) own.push_back(ToJson(s));
  std::vector<IngestSummary> out(job.sources.size());
  for (const std::string& text : world.AllGather(own.dump())) {
    const nlohmann::json ranks = nlohmann::json::parse(text);
    for (size_t s = 0; s < out.size(); ++s) Accumulate(ranks.at(s), &out[s]);
  }
  world.RunOnAllRanks("ingest " + job.out.string() + ": merging the ranks' parts", [&] {
    if (!world.is_root()) return;
    for (size_t s = 0; s < job.sources.size(); ++s) {
      std::vector<fs::path> parts;
      for (int r = 0; r < world.size(); ++r) parts.push_back(part_dir(s, r));
      writer->AddDatasetFromParts(parts);
      for (const auto& p : parts) fs::remove_all(p);
      LogSummary(out[s]);
    }
    writer->Commit();
  });
  return out;
}

}  // namespace

std::vector<IngestSummary> IngestSources(const IngestJob& job) {
  World& world = World::Get();
  const int threads = job.threads > 0 ? job.threads : world.ThreadsPerRank();
  return world.size() == 1 ? IngestAlone(job, threads) : IngestTogether(job, threads, world);
}

}  // namespace vlaf::ingest
