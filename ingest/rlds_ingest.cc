#include <fmt/format.h>
#include <fmt/ranges.h>
#include <spdlog/spdlog.h>
#include <zlib.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <unordered_map>

#include "ingest/dataset_config.h"
#include "ingest/image_codec.h"
#include "ingest/example.pb.h"

#include <google/protobuf/stubs/logging.h>
#include "ingest/decoded_batch.h"
#include "ingest/ingest.h"
#include "ingest/tfds_features.h"
#include "ingest/tfrecord_reader.h"
#include "util/config_dir.h"
#include "util/error.h"
#include "util/hash.h"
#include "util/mpi_world.h"
#include "util/ordered_parallel.h"
#include "util/progress.h"
#include "util/utf8.h"

namespace vlaf::ingest {

namespace fs = std::filesystem;
using FeatureMap = google::protobuf::Map<std::string, tf::Feature>;

namespace {

struct Shard {
  std::string split;
  fs::path path;
  uint64_t records;
};

std::vector<Shard> ListShards(const fs::path& dir, const std::string& only_split, std::string* name,
                              std::string* version) {
  fs::path info_path = dir / "dataset_info.json";
  std::ifstream in(info_path);
  if (!in) Fail("{}: cannot open (is {} a TFDS dataset directory?)", info_path.string(), dir.string());
  nlohmann::json info;
  try {
    info = nlohmann::json::parse(in);
    *name = info.at("name").get<std::string>();
    *version = info.value("version", "");
  } catch (const nlohmann::json::exception& e) {
    Fail("{}: {}", info_path.string(), e.what());
  }
  std::string format = info.value("fileFormat", "tfrecord");
  if (format != "tfrecord") Fail("{}: fileFormat \"{}\" is not supported", info_path.string(), format);
  std::vector<Shard> shards;
  bool found = false;
  for (const auto& split : info.value("splits", nlohmann::json::array())) {
    std::string split_name = split.value("name", "");
    if (!only_split.empty() && split_name != only_split) continue;
    found = true;
    std::string tmpl = split.value("filepathTemplate", "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}");
    const auto& lengths = split.value("shardLengths", nlohmann::json::array());
    for (size_t i = 0; i < lengths.size(); ++i) {
      std::string file = tmpl;
      auto sub = [&](const std::string& k, const std::string& v) {
        for (size_t p; (p = file.find(k)) != std::string::npos;) file.replace(p, k.size(), v);
      };
      sub("{DATASET}", *name);
      sub("{SPLIT}", split_name);
      sub("{FILEFORMAT}", format);
      sub("{SHARD_X_OF_Y}", fmt::format("{:05d}-of-{:05d}", i, lengths.size()));
      uint64_t records = 0;
      try {
        records = std::stoull(lengths[i].is_string() ? lengths[i].get<std::string>() : lengths[i].dump());
      } catch (const std::exception&) {
        Fail("{}: split {} shardLengths[{}] is not a number", info_path.string(), split_name, i);
      }
      fs::path path = dir / file;
      if (!fs::exists(path)) {
        Fail("{}: shard {} of split {} is missing: {}", info_path.string(), i, split_name, path.string());
      }
      shards.push_back({split_name, path, records});
    }
  }
  if (!found) {
    Fail("{}: no split {}", info_path.string(), only_split.empty() ? "at all" : only_split);
  }
  return shards;
}

size_t DtypeSize(const std::string& dtype, const std::string& origin) {
  if (dtype == "float32" || dtype == "int32" || dtype == "uint32") return 4;
  if (dtype == "float64" || dtype == "int64" || dtype == "uint64") return 8;
  if (dtype == "int16" || dtype == "uint16" || dtype == "float16") return 2;
  if (dtype == "uint8" || dtype == "int8" || dtype == "bool") return 1;
  Fail("{}: dtype {} is not supported", origin, dtype);
}

float RawToFloat(const uint8_t* p, const std::string& dtype) {
  auto load = [p]<typename T>(T) {
    T v;
    std::memcpy(&v, p, sizeof(T));
    return static_cast<float>(v);
  };
  if (dtype == "float32") return load(float{});
  if (dtype == "float64") return load(double{});
  if (dtype == "int32") return load(int32_t{});
  if (dtype == "uint32") return load(uint32_t{});
  if (dtype == "int64") return load(int64_t{});
  if (dtype == "uint64") return load(uint64_t{});
  if (dtype == "int16") return load(int16_t{});
  if (dtype == "uint16") return load(uint16_t{});
  if (dtype == "int8") return load(int8_t{});
  return load(uint8_t{});  // uint8, bool
}

// Decodes a numeric feature into T x elements floats. TFDS stores "none"-encoded tensors in the
// native lists and "zlib"/"bytes" ones as one raw little-endian byte string per step.
std::vector<float> NumericValues(const tf::Feature& f, const FeatureLeaf& leaf, size_t steps,
                                 const std::string& origin) {
  const size_t per = static_cast<size_t>(leaf.elements());
  const size_t rows = leaf.per_step ? steps : 1;
  std::vector<float> out;
  out.reserve(rows * per);
  if (leaf.encoding == "none") {
    if (f.has_float_list()) {
      out.assign(f.float_list().value().begin(), f.float_list().value().end());
    } else if (f.has_int64_list()) {
      for (int64_t v : f.int64_list().value()) out.push_back(static_cast<float>(v));
    } else {
      Fail("{}: feature {} should be a float or int64 list", origin, leaf.key);
    }
  } else if (leaf.encoding == "zlib" || leaf.encoding == "bytes") {
    if (!f.has_bytes_list())
      Fail("{}: feature {} ({}-encoded) should be a bytes list", origin, leaf.key, leaf.encoding);
    const size_t width = DtypeSize(leaf.dtype, origin + ": feature " + leaf.key);
    std::vector<uint8_t> raw(per * width);
    for (int i = 0; i < f.bytes_list().value_size(); ++i) {
      const std::string& b = f.bytes_list().value(i);
      const uint8_t* src = reinterpret_cast<const uint8_t*>(b.data());
      size_t n = b.size();
      if (leaf.encoding == "zlib") {
        uLongf dest = raw.size();
        if (uncompress(raw.data(), &dest, src, b.size()) != Z_OK || dest != raw.size()) {
          Fail("{}: feature {} step {}: cannot inflate to {} bytes", origin, leaf.key, i, raw.size());
        }
        src = raw.data();
        n = dest;
      }
      if (n != per * width) {
        Fail("{}: feature {} step {}: {} bytes, expected {} ({} x {})", origin, leaf.key, i, n, per * width, per,
             leaf.dtype);
      }
      for (size_t k = 0; k < per; ++k) out.push_back(RawToFloat(src + k * width, leaf.dtype));
    }
  } else {
    Fail("{}: feature {} has unknown encoding {}", origin, leaf.key, leaf.encoding);
  }
  if (out.size() != rows * per) {
    Fail("{}: feature {} has {} values, expected {} steps x {} = {}", origin, leaf.key, out.size(), rows, per,
         rows * per);
  }
  if (!leaf.per_step && steps > 1) {  // episode-level value: the same on every step
    std::vector<float> rep;
    for (size_t t = 0; t < steps; ++t) rep.insert(rep.end(), out.begin(), out.end());
    out.swap(rep);
  }
  return out;
}

const tf::Feature& Get(const FeatureMap& m, const std::string& key, const std::string& origin) {
  auto it = m.find(key);
  if (it == m.end()) Fail("{}: feature {} is missing from the record", origin, key);
  return it->second;
}

const FeatureLeaf& Leaf(const std::vector<FeatureLeaf>& leaves, const std::string& key, const DatasetConfig& c) {
  const FeatureLeaf* leaf = FindLeaf(leaves, key);
  if (leaf == nullptr) Fail("{}: key {} is not in the dataset's features.json", c.file.string(), key);
  return *leaf;
}

// Concatenates `keys` per step into T x (sum of widths) floats.
std::vector<float> Concat(const FeatureMap& m, const std::vector<FeatureLeaf>& leaves, const DatasetConfig& c,
                          const std::vector<std::string>& keys, size_t steps, const std::string& origin) {
  std::vector<std::vector<float>> parts;
  std::vector<size_t> widths;
  size_t total = 0;
  for (const auto& key : keys) {
    const FeatureLeaf& leaf = Leaf(leaves, key, c);
    parts.push_back(NumericValues(Get(m, key, origin), leaf, steps, origin));
    widths.push_back(static_cast<size_t>(leaf.elements()));
    total += widths.back();
  }
  std::vector<float> out;
  out.reserve(steps * total);
  for (size_t t = 0; t < steps; ++t) {
    for (size_t k = 0; k < parts.size(); ++k) {
      out.insert(out.end(), parts[k].begin() + t * widths[k], parts[k].begin() + (t + 1) * widths[k]);
    }
  }
  return out;
}

std::vector<std::string> Instructions(const FeatureMap& m, const std::vector<FeatureLeaf>& leaves,
                                      const DatasetConfig& c, size_t steps, const std::string& origin) {
  if (c.instruction_key.empty()) return std::vector<std::string>(steps);
  const FeatureLeaf& leaf = Leaf(leaves, c.instruction_key, c);
  const tf::Feature& f = Get(m, c.instruction_key, origin);
  std::vector<std::string> out;
  if (c.instruction_codepoints) {
    std::vector<float> codes = NumericValues(f, leaf, steps, origin);
    const size_t per = static_cast<size_t>(leaf.elements());
    for (size_t t = 0; t < steps; ++t) {
      std::string s;
      for (size_t k = 0; k < per && codes[t * per + k] != 0; ++k) {
        s.push_back(static_cast<char>(static_cast<uint8_t>(codes[t * per + k])));
      }
      out.push_back(std::move(s));
    }
    return out;
  }
  if (!f.has_bytes_list()) Fail("{}: feature {} should be a bytes list", origin, leaf.key);
  out.assign(f.bytes_list().value().begin(), f.bytes_list().value().end());
  if (!leaf.per_step && out.size() == 1) out.assign(steps, out[0]);
  if (out.size() != steps) Fail("{}: feature {} has {} strings for {} steps", origin, leaf.key, out.size(), steps);
  return out;
}

// The episode-level (non-steps) features as a JSON object: the record's metadata, which is where
// datasets keep labels and provenance (episode_metadata/file_path, a benchmark's slice labels).
std::string EpisodeMetadata(const FeatureMap& m, const std::vector<FeatureLeaf>& leaves, const std::string& origin) {
  nlohmann::json out = nlohmann::json::object();
  for (const FeatureLeaf& leaf : leaves) {
    if (leaf.per_step || leaf.kind == FeatureLeaf::Kind::kImage) continue;
    auto it = m.find(leaf.key);
    if (it == m.end()) continue;
    const tf::Feature& f = it->second;
    std::string key = leaf.key.rfind("episode_metadata/", 0) == 0 ? leaf.key.substr(17) : leaf.key;
    nlohmann::json v = nlohmann::json::array();
    if (leaf.kind == FeatureLeaf::Kind::kText) {
      for (const std::string& b : f.bytes_list().value()) {
        if (!IsUtf8(b)) Fail("{}: metadata {} is not valid UTF-8", origin, leaf.key);
        v.push_back(b);
      }
    } else if (f.has_int64_list()) {
      for (int64_t x : f.int64_list().value()) {
        if (leaf.dtype == "bool")
          v.push_back(x != 0);
        else
          v.push_back(x);
      }
    } else if (f.has_float_list()) {
      for (float x : f.float_list().value()) v.push_back(std::isfinite(x) ? nlohmann::json(x) : nlohmann::json());
    } else {
      continue;  // raw-byte tensors at episode level carry nothing a label needs
    }
    out[key] = leaf.shape.empty() && v.size() == 1 ? v[0] : v;
  }
  return out.dump();
}

// How many steps the episode has: is_first's length, else the first action key's.
size_t StepCount(const FeatureMap& m, const std::vector<FeatureLeaf>& leaves, const DatasetConfig& c,
                 const std::string& origin) {
  size_t steps = 0;
  if (auto it = m.find("steps/is_first"); it != m.end()) {
    steps = static_cast<size_t>(it->second.int64_list().value_size());
  } else {
    const FeatureLeaf& leaf = Leaf(leaves, c.action_keys[0], c);
    steps = NumericValues(Get(m, leaf.key, origin), leaf, 1, origin).size() / static_cast<size_t>(leaf.elements());
  }
  if (steps == 0) Fail("{}: episode has no steps", origin);
  return steps;
}

// Where the image `img` lies, verbatim, in `record`. A BytesList stores its values in order, each
// after a one-byte tag and its varint length, so the next image is looked for right after the
// previous one (`*from`) first, then anywhere. Every match is compared byte for byte.
uint64_t FindInRecord(std::span<const uint8_t> record, const std::string& img, size_t* from,
                      const std::string& origin) {
  size_t varint = 1;
  for (uint64_t n = img.size(); n >= 0x80; n >>= 7) ++varint;
  auto at = [&](size_t pos) {
    return pos <= record.size() && img.size() <= record.size() - pos &&
           std::memcmp(record.data() + pos, img.data(), img.size()) == 0;
  };
  size_t pos = *from + 1 + varint;
  if (!at(pos)) {
    const void* hit = ::memmem(record.data(), record.size(), img.data(), img.size());
    if (hit == nullptr)
      Fail("{}: an image's bytes are not stored verbatim in the record; ingest it with --images copy", origin);
    pos = static_cast<size_t>(static_cast<const uint8_t*>(hit) - record.data());
  }
  *from = pos + img.size();
  return pos;
}

// Decodes one tf.Example episode (record `record` of `path`) into store form. With `refs`, it
// also records where each image lies in `bytes` (EpisodeData::image_refs, handle 0 for now).
store::EpisodeData DecodeEpisode(std::span<const uint8_t> bytes, const std::vector<FeatureLeaf>& leaves,
                                 const DatasetConfig& c, const store::DatasetSpec& spec, const fs::path& path,
                                 uint64_t record, bool refs = false) {
  const std::string origin = fmt::format("{} record {}", path.string(), record);
  tf::Example example;
  if (!example.ParseFromArray(bytes.data(), static_cast<int>(bytes.size()))) {
    Fail("{}: not a valid tf.train.Example", origin);
  }
  const FeatureMap& m = example.features().feature();
  const size_t steps = StepCount(m, leaves, c, origin);

  store::EpisodeData e;
  e.source_record = record;
  e.metadata = EpisodeMetadata(m, leaves, origin);
  e.actions = Concat(m, leaves, c, c.action_keys, steps, origin);
  NormalizeGripper(c, steps, &e.actions);
  e.states = Concat(m, leaves, c, c.state_keys, steps, origin);
  e.instructions = Instructions(m, leaves, c, steps, origin);
  if (c.task_from_instruction) e.task = e.instructions[0];
  if (!c.task_key.empty()) {
    const tf::Feature& task = Get(m, c.task_key, origin);
    if (task.bytes_list().value_size() != 1) Fail("{}: {} is not one text value", origin, c.task_key);
    e.task = task.bytes_list().value(0);
    if (!IsUtf8(e.task)) Fail("{}: {} is not valid UTF-8", origin, c.task_key);
  }
  e.rewards = c.reward_key.empty()
                  ? std::vector<float>(steps, 0.0f)
                  : NumericValues(Get(m, c.reward_key, origin), Leaf(leaves, c.reward_key, c), steps, origin);
  e.flags.assign(steps, 0);
  for (auto [key, bit] : {std::pair{"steps/is_first", store::kIsFirst}, std::pair{"steps/is_last", store::kIsLast},
                          std::pair{"steps/is_terminal", store::kIsTerminal}}) {
    auto it = m.find(key);
    if (it == m.end()) continue;
    const auto& v = it->second.int64_list().value();
    if (static_cast<size_t>(v.size()) != steps) {
      Fail("{}: {} has {} values for {} steps", origin, key, v.size(), steps);
    }
    for (size_t t = 0; t < steps; ++t) {
      if (v[static_cast<int>(t)] != 0) e.flags[t] |= bit;
    }
  }
  if (m.find("steps/is_first") == m.end()) e.flags[0] |= store::kIsFirst;
  if (m.find("steps/is_last") == m.end()) e.flags[steps - 1] |= store::kIsLast;
  e.images.resize(steps * c.cameras.size());
  if (refs) e.image_refs.resize(steps * c.cameras.size(), {0, 0});
  for (size_t k = 0; k < c.cameras.size(); ++k) {
    size_t from = 0;
    // The parsed record dies with this call: the images are moved out of it, not copied.
    auto found = example.mutable_features()->mutable_feature()->find(c.cameras[k].key);
    if (found == example.mutable_features()->mutable_feature()->end()) {
      Fail("{}: feature {} is missing from the record", origin, c.cameras[k].key);
    }
    tf::Feature& f = found->second;
    if (f.bytes_list().value_size() != static_cast<int>(steps)) {
      Fail("{}: camera {} has {} images for {} steps", origin, c.cameras[k].key, f.bytes_list().value_size(), steps);
    }
    for (size_t t = 0; t < steps; ++t) {
      std::string& img = *f.mutable_bytes_list()->mutable_value(static_cast<int>(t));
      std::string problem = ImageProblem(img, spec.cameras[k].codec, spec.cameras[k].height, spec.cameras[k].width);
      if (!problem.empty()) Fail("{} step {}: camera {}: {}", origin, t, c.cameras[k].key, problem);
      if (refs && !img.empty()) e.image_refs[t * c.cameras.size() + k].second = FindInRecord(bytes, img, &from, origin);
      e.images[t * c.cameras.size() + k] = std::move(img);
    }
  }
  for (size_t t = 0; t < steps; ++t) {
    if (!IsUtf8(e.instructions[t])) Fail("{} step {}: instruction is not valid UTF-8", origin, t);
  }
  for (const auto* values : {&e.actions, &e.states}) {
    for (size_t i = 0; i < values->size(); ++i) {
      if (!std::isfinite((*values)[i])) {
        const bool is_action = values == &e.actions;
        const size_t width = is_action ? c.action_names.size() : c.state_names.size();
        Fail("{} step {}: {} [{}] is {}", origin, i / width, is_action ? "action" : "state", i % width, (*values)[i]);
      }
    }
  }
  return e;
}

// A TFDS dataset opened for decoding: where it is, its shards, feature leaves and mapping.
struct OpenedRlds {
  fs::path dir;
  std::string name, version;
  std::vector<Shard> shards;
  std::vector<FeatureLeaf> leaves;
  DatasetConfig config;
};

DatasetConfig FindConfig(const RldsOptions& opt, const OpenedRlds& d) {
  if (!opt.config.empty()) {
    DatasetConfig c = LoadDatasetConfig(opt.config);
    if (c.format != DatasetConfig::Format::kRlds) Fail("{}: a zarr config, not an RLDS one", opt.config.string());
    return c;
  }
  const fs::path config_dir = (opt.config_dir.empty() ? DefaultConfigDir() : opt.config_dir) / "datasets";
  if (auto found = FindDatasetConfig(config_dir, d.name)) return *found;
  if (!opt.infer_config) {
    Fail(
        "{}: no dataset config for \"{}\" in {}; write one (see configs/datasets/README.md) "
        "and pass --config, or drop --require-config to infer one from features.json",
        d.dir.string(), d.name, config_dir.string());
  }
  DatasetConfig c = InferDatasetConfig(d.leaves, d.name);
  c.file = d.dir / "features.json";
  spdlog::warn(
      "{}: no config for \"{}\" in {}; inferred from features.json: action {}, "
      "state {}, {} camera(s), instruction {}; the gripper is kept as encoded",
      d.dir.string(), d.name, config_dir.string(), fmt::join(c.action_keys, "+"),
      c.state_keys.empty() ? "none" : fmt::format("{}", fmt::join(c.state_keys, "+")), c.cameras.size(),
      c.instruction_key.empty() ? "none" : c.instruction_key);
  return c;
}

OpenedRlds OpenRlds(const RldsOptions& opt) {
  // A corrupt record makes protobuf log to stderr on its own; our error already names the
  // file and record, so its lines are only noise.
  static const bool quiet = [] {
    google::protobuf::SetLogHandler([](google::protobuf::LogLevel, const char*, int, const std::string&) {});
    return true;
  }();
  (void)quiet;
  OpenedRlds d;
  d.dir = ResolveTfdsDir(opt.dir);
  d.shards = ListShards(d.dir, opt.split, &d.name, &d.version);
  d.leaves = ParseFeaturesJson(d.dir / "features.json");
  d.config = FindConfig(opt, d);
  return d;
}

// The store's description of the dataset; checks the config's names against the features.
store::DatasetSpec SpecOf(const OpenedRlds& d) {
  const DatasetConfig& c = d.config;
  store::DatasetSpec spec;
  spec.name = d.name;
  spec.source_format = "rlds";
  spec.source_version = d.version;
  spec.source_path = fs::weakly_canonical(d.dir).string();
  spec.fps = c.fps;
  spec.action_names = c.action_names;
  spec.state_names = c.state_names;
  size_t action_width = 0, state_width = 0;
  for (const auto& k : c.action_keys) action_width += Leaf(d.leaves, k, c).elements();
  for (const auto& k : c.state_keys) state_width += Leaf(d.leaves, k, c).elements();
  if (action_width != c.action_names.size() || state_width != c.state_names.size()) {
    Fail(
        "{}: the action keys give {} dims and the state keys {}, but {} action and {} state "
        "names are given",
        c.file.string(), action_width, state_width, c.action_names.size(), c.state_names.size());
  }
  for (const auto& cam : c.cameras) {
    const FeatureLeaf& leaf = Leaf(d.leaves, cam.key, c);
    if (leaf.kind != FeatureLeaf::Kind::kImage || leaf.shape.size() != 3) {
      Fail("{}: camera key {} is not an HxWxC image feature", c.file.string(), cam.key);
    }
    spec.cameras.push_back({cam.name, static_cast<int>(leaf.shape[0]), static_cast<int>(leaf.shape[1]),
                            static_cast<int>(leaf.shape[2]), leaf.encoding});
  }
  return spec;
}

// Every episode of one shard; a bad one is skipped and listed when the options say so.
DecodedBatch DecodeShard(const OpenedRlds& d, const store::DatasetSpec& spec, const Shard& shard,
                         const RldsOptions& opt) {
  DecodedBatch out;
  TfRecordReader reader(shard.path, opt.verify_crc);
  const std::string file = fs::weakly_canonical(shard.path).string();
  if (opt.reference_images) {
    out.file = fs::absolute(file);
    out.file_bytes = reader.file_bytes().size();
    out.file_xxh64 = Hash64(reader.file_bytes().data(), reader.file_bytes().size());
  }
  std::span<const uint8_t> bytes;
  while (true) {
    try {
      if (!reader.Next(&bytes)) break;
    } catch (const Error& err) {
      if (!opt.skip_bad_episodes) throw;
      if (reader.resumable()) {
        out.skipped.push_back(err.what());
        continue;
      }
      // The framing is lost: nothing after this point of the shard can be trusted.
      out.skipped.push_back(fmt::format("{} (and the rest of the shard)", err.what()));
      return out;
    }
    const uint64_t record = reader.record_index() - 1;
    try {
      out.episodes.push_back(DecodeEpisode(bytes, d.leaves, d.config, spec, shard.path, record, opt.reference_images));
      out.episodes.back().source_file = file;
      // Offsets in the record become offsets in the shard.
      const uint64_t record_at = static_cast<uint64_t>(bytes.data() - reader.file_bytes().data());
      for (auto& ref : out.episodes.back().image_refs) ref.second += record_at;
    } catch (const Error& err) {
      if (!opt.skip_bad_episodes) throw;
      out.skipped.push_back(err.what());
    }
  }
  if (reader.record_index() != shard.records) {
    Fail("{}: holds {} records but dataset_info.json says {}", shard.path.string(), reader.record_index(),
         shard.records);
  }
  return out;
}

}  // namespace

IngestSummary IngestRlds(const RldsOptions& opt, store::StoreWriter* writer) {
  const OpenedRlds d = OpenRlds(opt);
  const store::DatasetSpec spec = SpecOf(d);
  const uint32_t dataset = writer->AddDataset(spec);
  IngestSummary summary;
  summary.dataset = d.name;
  summary.config = d.config.file;
  std::vector<uint64_t> bytes;
  for (const auto& s : d.shards) bytes.push_back(fs::file_size(s.path));
  const std::pair<size_t, size_t> range = BalancedRange(bytes, opt.share.part, opt.share.parts);
  const size_t lo = range.first, hi = range.second;
  uint64_t total_records = 0;
  for (size_t i = lo; i < hi; ++i) total_records += d.shards[i].records;
  Progress progress("ingest " + d.name, total_records);
  // Shards decode in parallel; episodes are added in shard order, so the store is the same
  // whatever the thread count.
  std::function<DecodedBatch(size_t)> decode = [&](size_t i) { return DecodeShard(d, spec, d.shards[lo + i], opt); };
  std::function<void(size_t, DecodedBatch &&)> add = [&](size_t i, DecodedBatch&& batch) {
    AddBatch(std::move(batch), dataset, writer, &summary, &progress);
    summary.files.push_back(d.shards[lo + i].path);
  };
  OrderedParallel(hi - lo, opt.threads, decode, add);
  return summary;
}

std::vector<RldsEpisodeLabels> ReadRldsLabels(const RldsOptions& opt) {
  const OpenedRlds d = OpenRlds(opt);
  std::vector<RldsEpisodeLabels> out;
  for (const Shard& shard : d.shards) {
    TfRecordReader reader(shard.path, opt.verify_crc);
    std::span<const uint8_t> bytes;
    while (reader.Next(&bytes)) {
      const std::string origin = fmt::format("{} record {}", shard.path.string(), reader.record_index() - 1);
      tf::Example example;
      if (!example.ParseFromArray(bytes.data(), static_cast<int>(bytes.size()))) {
        Fail("{}: not a valid tf.train.Example", origin);
      }
      const FeatureMap& m = example.features().feature();
      const size_t steps = StepCount(m, d.leaves, d.config, origin);
      out.push_back(
          {EpisodeMetadata(m, d.leaves, origin), Instructions(m, d.leaves, d.config, steps, origin)[0], origin});
    }
  }
  return out;
}

}  // namespace vlaf::ingest
