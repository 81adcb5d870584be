// bench/make_scale_store: writes a large generated store for the scale measurements
// (docs/scale.md): N episodes of T frames in one dataset "scale", tabletop-like instructions
// ("pick up the blue cup"; one colour in ten is blue, so a `word: blue` request selects 10%),
// 7-dim actions and 3-dim end-effector paths (random walks around one of 16 motion patterns),
// and optionally one tiny JPEG per frame drawn from a pool of 256 (16x16 colour layouts).
// Episodes stream into the StoreWriter; memory stays at one episode.
//
// usage: make_scale_store OUT EPISODES [FRAMES] [IMAGES]   (FRAMES 10; IMAGES 1 = tiny JPEGs, 0 = none)
#include <fmt/format.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "store/store.h"
#include "util/error.h"

namespace {

const char* kColors[] = {"red", "green", "blue", "yellow", "purple", "orange", "white", "black", "pink", "grey"};
const char* kObjects[] = {"cup", "block", "bowl", "sponge", "can", "marker", "plate", "spoon"};
const char* kVerbs[] = {"pick up the {} {}", "push the {} {} to the left", "put the {} {} in the drawer",
                        "move the {} {} next to the plate"};
const char* kTasks[] = {"pick", "push", "put away", "move"};

std::vector<std::string> JpegPool(std::mt19937_64& rng) {
  std::vector<std::string> pool;
  std::uniform_int_distribution<int> byte(0, 255), pos(0, 11);
  for (int i = 0; i < 256; ++i) {
    cv::Mat img(16, 16, CV_8UC3, cv::Scalar(byte(rng), byte(rng), byte(rng)));
    const int x = pos(rng), y = pos(rng);
    cv::rectangle(img, cv::Rect(x, y, 4, 4), cv::Scalar(byte(rng), byte(rng), byte(rng)), cv::FILLED);
    std::vector<uint8_t> buf;
    cv::imencode(".jpg", img, buf, {cv::IMWRITE_JPEG_QUALITY, 90});
    pool.emplace_back(buf.begin(), buf.end());
  }
  return pool;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3 || argc > 5) {
    std::fprintf(stderr, "usage: make_scale_store OUT EPISODES [FRAMES] [IMAGES]\n");
    return 2;
  }
  try {
    const uint64_t n = std::stoull(argv[2]);
    const size_t t = argc > 3 ? std::stoul(argv[3]) : 10;
    const bool images = argc > 4 ? std::stoi(argv[4]) != 0 : true;
    std::mt19937_64 rng(1);
    const std::vector<std::string> pool = images ? JpegPool(rng) : std::vector<std::string>{};
    vlaf::store::DatasetSpec spec;
    spec.name = "scale";
    spec.source_format = "generated";
    spec.source_version = "1";
    spec.source_path = "make_scale_store";
    spec.fps = 10;
    spec.action_names = {"dx", "dy", "dz", "droll", "dpitch", "dyaw", "gripper"};
    spec.state_names = {"x", "y", "z"};
    if (images) spec.cameras = {{"image", 16, 16, 3, "jpeg"}};
    vlaf::store::StoreWriter w(argv[1]);
    const uint32_t d = w.AddDataset(spec);
    std::normal_distribution<float> noise(0.0f, 0.01f);
    std::uniform_int_distribution<size_t> color(0, 9), object(0, 7), verb(0, 3), pattern(0, 15), image(0, 255);
    for (uint64_t e = 0; e < n; ++e) {
      vlaf::store::EpisodeData ep;
      ep.source_file = fmt::format("scale-{:05d}", e / 10000);
      ep.source_record = e % 10000;
      const size_t v = verb(rng), c = color(rng), o = object(rng), p = pattern(rng);
      ep.task = fmt::format("{} {}", kTasks[v], kObjects[o]);
      const std::string text = fmt::vformat(kVerbs[v], fmt::make_format_args(kColors[c], kObjects[o]));
      ep.metadata = fmt::format("{{\"color\": \"{}\", \"pattern\": {}}}", kColors[c], p);
      float x = 0.1f * static_cast<float>(p % 4), y = 0.1f * static_cast<float>(p / 4), z = 0.2f;
      for (size_t s = 0; s < t; ++s) {
        ep.instructions.push_back(text);
        const float dx = 0.02f * static_cast<float>(p % 3) - 0.02f + noise(rng);
        const float dy = 0.01f * static_cast<float>(p % 5) - 0.02f + noise(rng);
        const float dz = (s < t / 2 ? -0.01f : 0.01f) + noise(rng);
        for (float a : {dx, dy, dz, noise(rng), noise(rng), noise(rng), s < t / 2 ? 1.0f : -1.0f})
          ep.actions.push_back(a);
        x += dx;
        y += dy;
        z += dz;
        for (float st : {x, y, z}) ep.states.push_back(st);
        ep.rewards.push_back(s + 1 == t ? 1.0f : 0.0f);
        ep.flags.push_back((s == 0 ? vlaf::store::kIsFirst : 0u) |
                           (s + 1 == t ? vlaf::store::kIsLast | vlaf::store::kIsTerminal : 0u));
        if (images) ep.images.push_back(pool[image(rng)]);
      }
      w.AddEpisode(d, ep);
      if ((e + 1) % 100000 == 0)
        std::fprintf(stderr, "make_scale_store: %llu episodes\n", static_cast<unsigned long long>(e + 1));
    }
    w.Commit();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "make_scale_store: %s\n", e.what());
    return 1;
  }
  return 0;
}
