#include "store/manifest.h"

#include <filesystem>

#include <nlohmann/json.hpp>

#include "util/error.h"
#include "util/json_field.h"
#include "util/hash.h"

namespace vlaf::store {

using nlohmann::json;

FrameLayout::FrameLayout(int a, int s, int c) : action_dim(a), state_dim(s), num_cameras(c) {
  state = action + 4 * static_cast<size_t>(a);
  size_t end = state + 4 * static_cast<size_t>(s);
  image_offset = (end + 7) / 8 * 8;
  image_size = image_offset + 8 * static_cast<size_t>(c);
  stride = image_size + 8 * static_cast<size_t>(c);
}

namespace {

json Field(const char* name, size_t offset, const char* dtype, std::vector<int> shape = {}) {
  return json{{"name", name}, {"offset", offset}, {"dtype", dtype}, {"shape", shape}};
}

json EpisodesTable(uint64_t rows) {
  return json{
      {"file", "episodes.bin"},
      {"rows", rows},
      {"stride", 56},
      {"fields", json::array({Field("id", 0, "<u8"), Field("dataset", 8, "<u4"), Field("source_file", 12, "<u4"),
                              Field("source_record", 16, "<u8"), Field("instruction", 24, "<u4"),
                              Field("task", 28, "<u4"), Field("first_frame", 32, "<u8"), Field("length", 40, "<u4"),
                              Field("reserved", 44, "<u4"), Field("content_hash", 48, "<u8")})}};
}

json FramesTable(const FrameLayout& l, uint64_t rows) {
  json fields = json::array({Field("episode", l.episode, "<u4"), Field("step", l.step, "<u4"),
                             Field("instruction", l.instruction, "<u4"), Field("flags", l.flags, "<u4"),
                             Field("reward", l.reward, "<f4")});
  if (l.action_dim > 0) fields.push_back(Field("action", l.action, "<f4", {l.action_dim}));
  if (l.state_dim > 0) fields.push_back(Field("state", l.state, "<f4", {l.state_dim}));
  if (l.num_cameras > 0) {
    fields.push_back(Field("image_offset", l.image_offset, "<u8", {l.num_cameras}));
    fields.push_back(Field("image_size", l.image_size, "<u8", {l.num_cameras}));
  }
  return json{{"file", "frames.bin"}, {"rows", rows}, {"stride", l.stride}, {"fields", fields}};
}

json CameraToJson(const CameraSpec& c) {
  return json{{"name", c.name}, {"height", c.height}, {"width", c.width}, {"channels", c.channels}, {"codec", c.codec}};
}

CameraSpec CameraFromJson(const json& j, const std::string& origin) {
  CameraSpec c;
  c.name = JsonField<std::string>(j, "name", origin);
  c.height = JsonField<int>(j, "height", origin);
  c.width = JsonField<int>(j, "width", origin);
  c.channels = JsonField<int>(j, "channels", origin);
  c.codec = JsonField<std::string>(j, "codec", origin);
  return c;
}

uint64_t HexFromJson(const json& j, const char* key, const std::string& origin) {
  std::string hex = JsonField<std::string>(j, key, origin);
  if (hex.size() != 16 || hex.find_first_not_of("0123456789abcdef") != std::string::npos) {
    Fail("{}: manifest key \"{}\" is not a 16-digit hex hash: \"{}\"", origin, key, hex);
  }
  return std::stoull(hex, nullptr, 16);
}

DimStats StatsFromJson(const json& j, const std::string& origin) {
  DimStats s;
  s.count = JsonField<std::vector<uint64_t>>(j, "count", origin);
  s.min = JsonField<std::vector<double>>(j, "min", origin);
  s.max = JsonField<std::vector<double>>(j, "max", origin);
  s.mean = JsonField<std::vector<double>>(j, "mean", origin);
  s.std = JsonField<std::vector<double>>(j, "std", origin);
  s.q01 = JsonField<std::vector<double>>(j, "q01", origin);
  s.q99 = JsonField<std::vector<double>>(j, "q99", origin);
  return s;
}

}  // namespace

json StatsToJson(const DimStats& s) {
  return json{{"count", s.count}, {"min", s.min}, {"max", s.max}, {"mean", s.mean},
              {"std", s.std},     {"q01", s.q01}, {"q99", s.q99}};
}

json ToJson(const Manifest& m) {
  json cameras = json::array();
  for (const auto& c : m.schema.cameras) cameras.push_back(CameraToJson(c));
  json datasets = json::array();
  for (const auto& d : m.datasets) {
    json dcams = json::array();
    for (const auto& c : d.spec.cameras) dcams.push_back(CameraToJson(c));
    datasets.push_back(
        json{{"name", d.spec.name},
             {"source_format", d.spec.source_format},
             {"source_version", d.spec.source_version},
             {"source_path", d.spec.source_path},
             {"fps", d.spec.fps},
             {"action_names", d.spec.action_names},
             {"state_names", d.spec.state_names},
             {"cameras", dcams},
             {"episodes", d.episodes},
             {"frames", d.frames},
             {"skipped", d.skipped},
             {"stats", {{"action", StatsToJson(d.action_stats)}, {"state", StatsToJson(d.state_stats)}}}});
  }
  json files = json::array();
  for (const auto& f : m.files) {
    files.push_back(json{{"name", f.name}, {"bytes", f.bytes}, {"xxh64", HexDigest(f.xxh64)}});
  }
  FrameLayout layout(m.schema.action_dim(), m.schema.state_dim(), static_cast<int>(m.schema.cameras.size()));
  return json{
      {"format", "vlaforget-store"},
      {"format_version", m.format_version},
      {"content_hash", HexDigest(m.content_hash)},
      {"schema",
       {{"action_dim", m.schema.action_dim()},
        {"state_dim", m.schema.state_dim()},
        {"action_names", m.schema.action_names},
        {"state_names", m.schema.state_names},
        {"cameras", cameras}}},
      {"datasets", datasets},
      {"counts",
       {{"episodes", m.num_episodes},
        {"frames", m.num_frames},
        {"strings", m.num_strings},
        {"image_bytes", m.image_bytes}}},
      {"stats", {{"action", StatsToJson(m.action_stats)}, {"state", StatsToJson(m.state_stats)}}},
      {"tables",
       {{"episodes", EpisodesTable(m.num_episodes)},
        {"frames", FramesTable(layout, m.num_frames)},
        {"strings_index", {{"file", "strings.idx"}, {"rows", m.num_strings + 1ull}, {"stride", 8}, {"dtype", "<u8"}}},
        {"episode_metadata_index",
         {{"file", "episode_meta.idx"}, {"rows", m.num_episodes + 1}, {"stride", 8}, {"dtype", "<u8"}}}}},
      {"blobs", {{"images", m.image_parts}, {"strings", "strings.bin"}, {"episode_metadata", "episode_meta.bin"}}},
      {"files", files}};
}

Manifest ManifestFromJson(const json& j, const std::string& origin) {
  if (!j.is_object()) Fail("{}: manifest is not a JSON object", origin);
  if (j.value("format", "") != "vlaforget-store") {
    Fail("{}: not a vlaforget store manifest (\"format\" is not \"vlaforget-store\")", origin);
  }
  Manifest m;
  m.format_version = JsonField<int>(j, "format_version", origin);
  if (m.format_version != 1 && m.format_version != kFormatVersion) {
    Fail("{}: store format version {} is not supported (this build reads 1 to {})", origin, m.format_version,
         kFormatVersion);
  }
  m.content_hash = HexFromJson(j, "content_hash", origin);
  const json schema = JsonField<json>(j, "schema", origin);
  m.schema.action_names = JsonField<std::vector<std::string>>(schema, "action_names", origin);
  m.schema.state_names = JsonField<std::vector<std::string>>(schema, "state_names", origin);
  for (const auto& c : JsonField<json>(schema, "cameras", origin)) {
    m.schema.cameras.push_back(CameraFromJson(c, origin));
  }
  for (const auto& d : JsonField<json>(j, "datasets", origin)) {
    DatasetInfo info;
    info.spec.name = JsonField<std::string>(d, "name", origin);
    info.spec.source_format = JsonField<std::string>(d, "source_format", origin);
    info.spec.source_version = JsonField<std::string>(d, "source_version", origin);
    info.spec.source_path = JsonField<std::string>(d, "source_path", origin);
    info.spec.fps = JsonField<double>(d, "fps", origin);
    info.spec.action_names = JsonField<std::vector<std::string>>(d, "action_names", origin);
    info.spec.state_names = JsonField<std::vector<std::string>>(d, "state_names", origin);
    for (const auto& c : JsonField<json>(d, "cameras", origin)) {
      info.spec.cameras.push_back(CameraFromJson(c, origin));
    }
    info.episodes = JsonField<uint64_t>(d, "episodes", origin);
    info.frames = JsonField<uint64_t>(d, "frames", origin);
    info.skipped = JsonField<std::vector<std::string>>(d, "skipped", origin);
    const json& stats = JsonField<json>(d, "stats", origin);
    info.action_stats = StatsFromJson(JsonField<json>(stats, "action", origin), origin);
    info.state_stats = StatsFromJson(JsonField<json>(stats, "state", origin), origin);
    m.datasets.push_back(std::move(info));
  }
  const json& counts = JsonField<json>(j, "counts", origin);
  m.num_episodes = JsonField<uint64_t>(counts, "episodes", origin);
  m.num_frames = JsonField<uint64_t>(counts, "frames", origin);
  m.num_strings = JsonField<uint32_t>(counts, "strings", origin);
  m.image_bytes = JsonField<uint64_t>(counts, "image_bytes", origin);
  const json& stats = JsonField<json>(j, "stats", origin);
  m.action_stats = StatsFromJson(JsonField<json>(stats, "action", origin), origin);
  m.state_stats = StatsFromJson(JsonField<json>(stats, "state", origin), origin);
  for (const auto& f : JsonField<json>(j, "files", origin)) {
    FileEntry e;
    e.name = JsonField<std::string>(f, "name", origin);
    e.bytes = JsonField<uint64_t>(f, "bytes", origin);
    e.xxh64 = HexFromJson(f, "xxh64", origin);
    m.files.push_back(std::move(e));
  }
  if (m.format_version == 1) {
    m.image_parts = {"images.bin"};
  } else {
    m.image_parts = JsonField<std::vector<std::string>>(JsonField<json>(j, "blobs", origin), "images", origin);
    for (const auto& name : m.image_parts) {
      // A part is a file of the store (a plain name) or a source file referenced in place (an
      // absolute path); nothing else may be reached from a manifest.
      const bool own = !name.empty() && name.find('/') == std::string::npos && !name.starts_with(".");
      if (!own && !std::filesystem::path(name).is_absolute()) {
        Fail("{}: blobs.images names \"{}\", neither a file of the store nor an absolute path", origin, name);
      }
    }
  }
  return m;
}

}  // namespace vlaf::store
