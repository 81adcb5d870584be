#include "ingest/lerobot_dataset.h"

#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>

#include "ingest/parquet_reader.h"
#include "ingest/path_template.h"
#include "util/error.h"
#include "util/json_field.h"
#include "util/utf8.h"

namespace vlaf::ingest {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

bool ChannelsFirst(const std::vector<int64_t>& s) { return s.size() == 3 && s[0] <= 4 && s[2] > 4; }

void FlattenNames(const json& j, std::vector<std::string>* out) {
  if (j.is_string()) {
    out->push_back(j.get<std::string>());
  } else if (j.is_array()) {
    for (const auto& e : j) FlattenNames(e, out);
  } else if (j.is_object()) {
    for (const auto& [k, v] : j.items()) FlattenNames(v, out);
  }
}

json ReadJson(const fs::path& p) {
  std::ifstream in(p);
  if (!in) Fail("{}: cannot open", p.string());
  try {
    return json::parse(in);
  } catch (const json::exception& e) {
    Fail("{}: invalid JSON: {}", p.string(), e.what());
  }
}

std::vector<json> ReadJsonLines(const fs::path& p) {
  std::ifstream in(p);
  if (!in) Fail("{}: cannot open", p.string());
  std::vector<json> out;
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    try {
      out.push_back(json::parse(line));
    } catch (const json::exception& e) {
      Fail("{} line {}: invalid JSON: {}", p.string(), n, e.what());
    }
  }
  return out;
}

std::vector<fs::path> SortedParquets(const fs::path& dir) {
  std::vector<fs::path> out;
  std::error_code ec;
  for (const auto& e : fs::recursive_directory_iterator(dir, ec)) {
    if (e.path().extension() == ".parquet") out.push_back(e.path());
  }
  std::sort(out.begin(), out.end());
  return out;
}

void ReadTasks(LerobotDataset* d) {
  fs::path jsonl = d->dir / "meta/tasks.jsonl";
  fs::path parquet = d->dir / "meta/tasks.parquet";
  if (fs::exists(jsonl)) {
    int line = 0;
    for (const json& j : ReadJsonLines(jsonl)) {
      std::string where = fmt::format("{} entry {}", jsonl.string(), line++);
      d->tasks[JsonField<int64_t>(j, "task_index", where)] = JsonField<std::string>(j, "task", where);
    }
  } else if (fs::exists(parquet)) {
    parquet::ParquetFile f(parquet);
    const parquet::Leaf* text = f.Find("task");
    if (text == nullptr) text = f.Find("__index_level_0__");
    const parquet::Leaf* index = f.Find("task_index");
    if (text == nullptr || index == nullptr) {
      Fail("{}: needs columns task_index and task (or __index_level_0__)", parquet.string());
    }
    parquet::Column t = f.Read(*text), i = f.Read(*index);
    for (size_t r = 0; r < t.rows(); ++r) {
      if (t.row_null[r] || i.row_null[r]) Fail("{} row {}: null task", parquet.string(), r);
      d->tasks[i.ints[i.offsets[r]]] = t.bytes[t.offsets[r]];
    }
  } else {
    Fail("{}: no meta/tasks.jsonl or meta/tasks.parquet", d->dir.string());
  }
  for (const auto& [i, text] : d->tasks) {
    if (!IsUtf8(text)) Fail("{}: task {} is not valid UTF-8", d->dir.string(), i);
  }
}

void ReadEpisodesV2(const json& info, LerobotDataset* d) {
  fs::path p = d->dir / "meta/episodes.jsonl";
  const std::string data_path = JsonField<std::string>(info, "data_path", "info.json");
  const std::string video_path =
      info.value("video_path", json()).is_string() ? info["video_path"].get<std::string>() : "";
  const int64_t chunks_size = info.value("chunks_size", 1000);
  int line = 0;
  for (const json& j : ReadJsonLines(p)) {
    std::string where = fmt::format("{} entry {}", p.string(), line++);
    LerobotEpisode e;
    e.index = JsonField<int64_t>(j, "episode_index", where);
    e.length = JsonField<int64_t>(j, "length", where);
    e.tasks = JsonField<std::vector<std::string>>(j, "tasks", where);
    const int64_t chunk = e.index / chunks_size;
    e.data_file = d->dir / FormatPathTemplate(data_path, {}, {{"episode_chunk", chunk}, {"episode_index", e.index}});
    for (const auto& f : d->features) {
      if (f.dtype != "video") continue;
      if (video_path.empty()) Fail("{}: video feature {} but no video_path", p.string(), f.key);
      e.videos[f.key].file = d->dir / FormatPathTemplate(video_path, {{"video_key", f.key}},
                                                         {{"episode_chunk", chunk}, {"episode_index", e.index}});
    }
    d->episodes.push_back(std::move(e));
  }
}

int64_t IntAt(const parquet::ParquetFile& f, const std::string& col, size_t row,
              const std::map<std::string, parquet::Column>& cols) {
  const parquet::Column& c = cols.at(col);
  if (c.row_null[row] || c.row_size(row) != 1) {
    Fail("{} row {}: {} is null", f.path().string(), row, col);
  }
  return c.ints.empty() ? static_cast<int64_t>(c.reals[c.offsets[row]]) : c.ints[c.offsets[row]];
}

void ReadEpisodesV3(const json& info, LerobotDataset* d) {
  const std::string data_path = JsonField<std::string>(info, "data_path", "info.json");
  const std::string video_path =
      info.value("video_path", json()).is_string() ? info["video_path"].get<std::string>() : "";
  std::vector<fs::path> files = SortedParquets(d->dir / "meta/episodes");
  if (files.empty()) Fail("{}: no meta/episodes/*.parquet", d->dir.string());
  for (const fs::path& p : files) {
    parquet::ParquetFile f(p);
    std::map<std::string, parquet::Column> cols;
    auto need = [&](const std::string& name) {
      const parquet::Leaf* leaf = f.Find(name);
      if (leaf == nullptr) Fail("{}: missing column {}", p.string(), name);
      cols.emplace(name, f.Read(*leaf));
    };
    for (const char* c : {"episode_index", "length", "tasks", "data/chunk_index", "data/file_index",
                          "dataset_from_index", "dataset_to_index"}) {
      need(c);
    }
    for (const auto& ft : d->features) {
      if (ft.dtype != "video") continue;
      for (const char* s : {"chunk_index", "file_index", "from_timestamp"}) {
        need("videos/" + ft.key + "/" + s);
      }
    }
    const parquet::Column& tasks = cols.at("tasks");
    for (size_t r = 0; r < static_cast<size_t>(f.num_rows()); ++r) {
      LerobotEpisode e;
      e.index = IntAt(f, "episode_index", r, cols);
      e.length = IntAt(f, "length", r, cols);
      for (int64_t k = tasks.offsets[r]; k < tasks.offsets[r + 1]; ++k) {
        e.tasks.push_back(tasks.bytes[static_cast<size_t>(k)]);
      }
      e.from_index = IntAt(f, "dataset_from_index", r, cols);
      e.to_index = IntAt(f, "dataset_to_index", r, cols);
      e.data_file = d->dir / FormatPathTemplate(data_path, {},
                                                {{"chunk_index", IntAt(f, "data/chunk_index", r, cols)},
                                                 {"file_index", IntAt(f, "data/file_index", r, cols)}});
      for (const auto& ft : d->features) {
        if (ft.dtype != "video") continue;
        if (video_path.empty()) Fail("{}: video feature {} but no video_path", p.string(), ft.key);
        const std::string pre = "videos/" + ft.key + "/";
        LerobotVideoRef& v = e.videos[ft.key];
        v.file = d->dir / FormatPathTemplate(video_path, {{"video_key", ft.key}},
                                             {{"chunk_index", IntAt(f, pre + "chunk_index", r, cols)},
                                              {"file_index", IntAt(f, pre + "file_index", r, cols)}});
        const parquet::Column& ts = cols.at(pre + "from_timestamp");
        if (ts.row_null[r] || ts.reals.empty()) Fail("{} row {}: null {}from_timestamp", p.string(), r, pre);
        v.from_timestamp = ts.reals[static_cast<size_t>(ts.offsets[r])];
      }
      if (e.to_index - e.from_index != e.length) {
        Fail("{} row {}: episode {} has length {} but rows [{}, {})", p.string(), r, e.index, e.length, e.from_index,
             e.to_index);
      }
      d->episodes.push_back(std::move(e));
    }
  }
}

}  // namespace

int LerobotFeature::height() const { return static_cast<int>(ChannelsFirst(shape) ? shape[1] : shape[0]); }
int LerobotFeature::width() const { return static_cast<int>(ChannelsFirst(shape) ? shape[2] : shape[1]); }
int LerobotFeature::channels() const { return static_cast<int>(ChannelsFirst(shape) ? shape[0] : shape[2]); }

const LerobotFeature* LerobotDataset::feature(const std::string& key) const {
  for (const auto& f : features) {
    if (f.key == key) return &f;
  }
  return nullptr;
}

LerobotDataset ReadLerobotDataset(const fs::path& dir) {
  LerobotDataset d;
  d.dir = dir;
  fs::path info_path = dir / "meta/info.json";
  json info = ReadJson(info_path);
  const std::string where = info_path.string();
  d.version = JsonField<std::string>(info, "codebase_version", where);
  if (d.version != "v2.0" && d.version != "v2.1" && d.version != "v3.0") {
    Fail("{}: codebase_version {} is not supported (v2.0, v2.1, v3.0)", where, d.version);
  }
  d.fps = JsonField<double>(info, "fps", where);
  if (!(d.fps > 0)) Fail("{}: fps must be positive", where);
  d.total_episodes = info.value("total_episodes", int64_t{-1});
  d.total_frames = info.value("total_frames", int64_t{-1});
  const json features = JsonField<json>(info, "features", where);
  for (const auto& [key, f] : features.items()) {
    LerobotFeature feat;
    feat.key = key;
    std::string fw = where + ": feature " + key;
    feat.dtype = JsonField<std::string>(f, "dtype", fw);
    feat.shape = JsonField<std::vector<int64_t>>(f, "shape", fw);
    if (f.contains("names")) FlattenNames(f["names"], &feat.names);
    if (feat.is_camera() && feat.shape.size() != 3) Fail("{}: camera shape is not 3-D", fw);
    d.features.push_back(std::move(feat));
  }
  ReadTasks(&d);
  if (d.version == "v3.0") {
    ReadEpisodesV3(info, &d);
  } else {
    ReadEpisodesV2(info, &d);
  }
  std::sort(d.episodes.begin(), d.episodes.end(), [](const auto& a, const auto& b) { return a.index < b.index; });
  int64_t frames = 0;
  for (size_t i = 0; i < d.episodes.size(); ++i) {
    if (i > 0 && d.episodes[i].index == d.episodes[i - 1].index) {
      Fail("{}: episode {} is listed twice", dir.string(), d.episodes[i].index);
    }
    if (d.episodes[i].length <= 0)
      Fail("{}: episode {} has length {}", dir.string(), d.episodes[i].index, d.episodes[i].length);
    frames += d.episodes[i].length;
  }
  if (d.total_episodes >= 0 && d.total_episodes != static_cast<int64_t>(d.episodes.size())) {
    Fail("{}: total_episodes is {} but {} episodes are listed", where, d.total_episodes, d.episodes.size());
  }
  if (d.total_frames >= 0 && d.total_frames != frames) {
    Fail("{}: total_frames is {} but the episodes add up to {}", where, d.total_frames, frames);
  }
  return d;
}

}  // namespace vlaf::ingest
