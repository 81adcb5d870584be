// The metadata of a LeRobotDataset (codebase v2.0, v2.1 or v3.0): info.json, episodes, tasks,
// and where each episode's rows and video frames are.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace vlaf::ingest {

struct LerobotFeature {
  std::string key;
  std::string dtype;  // "float32", "int64", "bool", "image", "video", ...
  std::vector<int64_t> shape;
  std::vector<std::string> names;  // flattened from a list, {"motors": [...]} or [[...]]
  bool is_camera() const { return dtype == "image" || dtype == "video"; }
  int height() const;  // camera shape, [H, W, C] or [C, H, W]
  int width() const;
  int channels() const;
};

struct LerobotVideoRef {
  std::filesystem::path file;
  double from_timestamp = 0;  // where the episode starts inside the file (v3.0)
};

struct LerobotEpisode {
  int64_t index = 0;
  int64_t length = 0;
  std::vector<std::string> tasks;
  std::filesystem::path data_file;  // the parquet holding its rows
  int64_t from_index = -1;          // v3.0: global row range [from_index, to_index)
  int64_t to_index = -1;
  std::map<std::string, LerobotVideoRef> videos;  // per video feature key
};

struct LerobotDataset {
  std::filesystem::path dir;
  std::string version;  // "v2.0", "v2.1" or "v3.0"
  double fps = 0;
  int64_t total_episodes = 0;
  int64_t total_frames = 0;
  std::vector<LerobotFeature> features;
  std::map<int64_t, std::string> tasks;  // task_index -> text
  std::vector<LerobotEpisode> episodes;  // in episode_index order

  const LerobotFeature* feature(const std::string& key) const;
};

// Reads and cross-checks the metadata under `dir`. Throws Error naming the file and the entry
// (line, row or key) on anything missing, malformed or inconsistent.
LerobotDataset ReadLerobotDataset(const std::filesystem::path& dir);

}  // namespace vlaf::ingest
