// bench/store_read: how fast the store gives back actions and images, against reading the same
// bytes from the same files with read(2) in the same run.
//
// usage: bench_store_read [FRAMES] [--json]   (default 500,000 frames of a 7-D action, two cameras)
#include <fmt/format.h>

#include <cstring>
#include <random>

#include "bench/bench_util.h"
#include "store/store.h"
#include "util/atomic_dir.h"

namespace fs = std::filesystem;
using namespace vlaf;

int main(int argc, char** argv) {
  const bench::Args args(argc, argv, "bench_store_read [FRAMES] [--json]", 1);
  const uint64_t frames = static_cast<uint64_t>(args.Number(0, 500000));
  if (frames < 100) args.Usage();
  const uint32_t steps = 100;
  fs::path dir = fs::temp_directory_path() / "vlaf-bench-store";
  {
    store::DatasetSpec spec;
    spec.name = "bench";
    spec.source_format = "synthetic";
    spec.action_names = {"x", "y", "z", "r", "p", "w", "g"};
    spec.state_names = {"s0", "s1", "s2", "s3", "s4", "s5", "s6"};
    spec.cameras = {{"a", 64, 64, 3, "jpeg"}, {"b", 64, 64, 3, "jpeg"}};
    store::StoreWriter w(dir);
    uint32_t d = w.AddDataset(spec);
    std::mt19937 rng(1);
    std::normal_distribution<float> n;
    store::EpisodeData e;
    for (uint32_t t = 0; t < steps; ++t) {
      e.instructions.push_back("pick up the cup");
      for (int i = 0; i < 7; ++i) e.actions.push_back(n(rng)), e.states.push_back(n(rng));
      e.rewards.push_back(0);
      e.flags.push_back(t == 0 ? store::kIsFirst : 0);
      e.images.push_back(std::string(2000, 'a'));
      e.images.push_back(std::string(1500, 'b'));
    }
    for (uint64_t i = 0; i < frames / steps; ++i) {
      e.source_record = i;
      w.AddEpisode(d, e);
    }
    w.Commit();
  }
  auto s = store::Store::Open(dir);
  const uint64_t m = s->num_frames();
  std::vector<float> actions(m * 7);
  double sum = 0;
  uint64_t raw_sum = 0, raw_bytes = 0;

  double raw_frames = bench::BestSeconds(3, [&] { raw_bytes = bench::RawRead({dir / "frames.bin"}, &raw_sum); });
  double copy = bench::BestSeconds(3, [&] {
    s->CopyActions(0, m, actions.data());
    sum += actions[m * 7 - 1];
  });
  double view = bench::BestSeconds(3, [&] {
    double acc = 0;
    for (uint64_t j = 0; j < m; ++j) acc += s->frame(j).action()[6];
    sum += acc;
  });
  uint64_t img_bytes = 0;
  std::vector<fs::path> parts;
  for (const auto& name : s->manifest().image_parts) parts.push_back(dir / name);
  double raw_images = bench::BestSeconds(3, [&] { bench::RawRead(parts, &raw_sum); });
  double images = bench::BestSeconds(3, [&] {
    uint64_t acc = 0, bytes = 0;
    for (uint64_t j = 0; j < m; ++j) {
      for (int c = 0; c < 2; ++c) {
        auto img = s->image(j, c);
        for (size_t k = 0; k < img.size(); k += 4096) acc += img[k];
        bytes += img.size();
      }
    }
    img_bytes = bytes;
    raw_sum += acc;
  });
  fmt::print(args.out(),
             "store_read: {} frames, frames.bin {:.1f} MiB, image parts {:.1f} MiB (warm cache, "
             "best of 3)\n",
             m, raw_bytes / 1048576.0, img_bytes / 1048576.0);
  fmt::print(args.out(), "  raw read(2) of frames.bin        {:8.1f} ms\n", raw_frames * 1e3);
  fmt::print(args.out(), "  CopyActions, all frames          {:8.1f} ms   {:.2f}x raw read\n", copy * 1e3,
             raw_frames / copy);
  fmt::print(args.out(), "  FrameView per frame              {:8.1f} ms   {:.2f}x raw read\n", view * 1e3,
             raw_frames / view);
  fmt::print(args.out(), "  raw read(2) of the image parts   {:8.1f} ms\n", raw_images * 1e3);
  fmt::print(args.out(), "  Store::image, one byte per page   {:8.1f} ms   {:.2f}x raw read\n", images * 1e3,
             raw_images / images);
  fmt::print(args.out(), "(ratios > 1: the store is faster than read(2) of the same bytes; checksum {})\n",
             static_cast<uint64_t>(sum) + raw_sum % 7);
  args.Emit({{"bench", "store_read"},
             {"frames", m},
             {"frames_bin_bytes", raw_bytes},
             {"image_bytes", img_bytes},
             {"raw_frames_seconds", raw_frames},
             {"copy_actions_seconds", copy},
             {"frame_view_seconds", view},
             {"raw_images_seconds", raw_images},
             {"images_seconds", images},
             {"copy_actions_vs_raw", raw_frames / copy},
             {"frame_view_vs_raw", raw_frames / view},
             {"images_vs_raw", raw_images / images}});
  fs::remove_all(dir);
  return 0;
}
