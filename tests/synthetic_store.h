// Synthetic episodes and stores for tests: random but seeded, with two datasets of different
// dims and cameras so padding and camera unions are exercised.
#pragma once

#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "store/store.h"
#include "util/error.h"

namespace vlaf::testing {

inline store::DatasetSpec SpecA() {
  store::DatasetSpec s;
  s.name = "synthetic_a";
  s.source_format = "rlds";
  s.source_version = "1.0.0";
  s.source_path = "/data/a";
  s.fps = 5;
  s.action_names = {"x", "y", "z", "roll", "pitch", "yaw", "gripper"};
  s.state_names = {"s0", "s1", "s2"};
  s.cameras = {{"image_0", 8, 8, 3, "jpeg"}, {"wrist", 4, 4, 3, "png"}};
  return s;
}

inline store::DatasetSpec SpecB() {
  store::DatasetSpec s;
  s.name = "synthetic_b";
  s.source_format = "lerobot";
  s.source_version = "v3.0";
  s.source_path = "/data/b";
  s.fps = 10;
  s.action_names = {"dx", "dy"};
  s.state_names = {"px", "py", "pz", "pw"};
  s.cameras = {{"wrist", 4, 4, 3, "png"}};
  return s;
}

// Episode with `steps` steps in `spec`'s dims. Images are random byte strings of varying length
// (the store never decodes them); every fifth one is missing.
inline store::EpisodeData MakeEpisode(const store::DatasetSpec& spec, size_t steps, uint64_t record,
                                      std::mt19937_64& rng) {
  std::normal_distribution<float> normal(0.5f, 2.0f);
  std::uniform_int_distribution<int> byte(0, 255), len(1, 200);
  store::EpisodeData e;
  e.source_file = spec.source_path + "/shard-" + std::to_string(record % 3);
  e.source_record = record;
  e.task = "task " + std::to_string(record % 4);
  e.metadata = "{\"slice\": \"" + std::string(record % 2 ? "clean" : "spurious") +
               "\", \"record\": " + std::to_string(record) + "}";
  for (size_t t = 0; t < steps; ++t) {
    e.instructions.push_back(t < steps / 2 ? "pick up the blue cup" : "place it " + std::to_string(record % 5));
    for (size_t i = 0; i < spec.action_names.size(); ++i) e.actions.push_back(normal(rng));
    for (size_t i = 0; i < spec.state_names.size(); ++i) e.states.push_back(normal(rng) * 3);
    e.rewards.push_back(t + 1 == steps ? 1.0f : 0.0f);
    uint32_t flags = 0;
    if (t == 0) flags |= store::kIsFirst;
    if (t + 1 == steps) flags |= store::kIsLast | store::kIsTerminal;
    e.flags.push_back(flags);
    for (size_t c = 0; c < spec.cameras.size(); ++c) {
      std::string img;
      if ((t + c) % 5 != 4) {
        img.resize(static_cast<size_t>(len(rng)));
        for (char& ch : img) ch = static_cast<char>(byte(rng));
      }
      e.images.push_back(img);
    }
  }
  return e;
}

struct SyntheticStore {
  std::vector<store::EpisodeData> episodes;
  std::vector<uint32_t> dataset_of;
};

// Writes a committed store at `dir` with episodes alternating between SpecA and SpecB.
inline SyntheticStore WriteSyntheticStore(const std::filesystem::path& dir, size_t n_episodes, uint64_t seed = 7) {
  std::mt19937_64 rng(seed);
  SyntheticStore out;
  store::StoreWriter w(dir);
  uint32_t a = w.AddDataset(SpecA());
  uint32_t b = w.AddDataset(SpecB());
  for (size_t i = 0; i < n_episodes; ++i) {
    uint32_t d = i % 3 == 2 ? b : a;
    out.episodes.push_back(MakeEpisode(d == a ? SpecA() : SpecB(), 3 + i % 7, i, rng));
    out.dataset_of.push_back(d);
    w.AddEpisode(d, out.episodes.back());
  }
  w.Commit();
  return out;
}

// XORs byte `at` of file `p` with `mask` in place.
inline void FlipByte(const std::filesystem::path& p, uint64_t at, char mask = 0x20) {
  std::fstream f(p, std::ios::in | std::ios::out | std::ios::binary);
  f.seekg(static_cast<std::streamoff>(at));
  char c;
  f.get(c);
  f.seekp(static_cast<std::streamoff>(at));
  f.put(static_cast<char>(c ^ mask));
}

// A fresh empty directory under the system temp dir, removed when the object dies.
class TempDir {
 public:
  TempDir() {
    std::random_device rd;
    path_ = std::filesystem::temp_directory_path() / ("vlaf-test-" + std::to_string(rd()) + std::to_string(rd()));
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// The message of the vlaf::Error that `f` throws; "" when it throws none.
inline std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace vlaf::testing
