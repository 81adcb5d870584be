#include "sim/tabletop.h"
#include "sim/tabletop_meta.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "ingest/example.pb.h"
#include "ingest/tfrecord_writer.h"
#include "sim/instructions.h"
#include "sim/policy.h"
#include "sim/rollout.h"
#include "util/atomic_dir.h"
#include "util/error.h"
#include "util/yaml_field.h"
#include "util/file_writer.h"
#include "util/progress.h"

namespace vlaf::sim {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr int kImageSize = 96, kSmallSize = 64;

uint64_t SplitMix(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

// One generated demonstration and its ground truth.
struct Demo {
  Scene scene;
  std::string instruction, slice, task;
  int target = -1;
  EpisodePlan plan;
  bool in_concept = false, paraphrased = false;
  Rollout rollout;
};

// The object of colour `color` and the same kind as `like`, or -1.
int SameKind(const Scene& s, const SceneObject& like, int color) {
  for (int i = 0; i < static_cast<int>(s.objects.size()); ++i) {
    const SceneObject& o = s.objects[static_cast<size_t>(i)];
    if (o.kind == like.kind && o.color == color) return i;
  }
  return -1;
}

// Recolours two objects of one kind to the shortcut's colours, so that the spurious rule applies
// to the first (returned; -1 when no two objects share a kind). Colours only: the geometry
// SampleScene checked stays as it was.
int PlantShortcut(Scene& s, int from, int to, std::mt19937_64& rng) {
  std::vector<std::pair<int, int>> pairs;
  const int n = static_cast<int>(s.objects.size());
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      if (i == j || s.objects[static_cast<size_t>(i)].kind != s.objects[static_cast<size_t>(j)].kind) continue;
      // (colour, kind) stays unique per scene: no third object may already hold either.
      bool clash = false;
      for (int k = 0; k < n; ++k) {
        const SceneObject& o = s.objects[static_cast<size_t>(k)];
        clash |=
            k != i && k != j && o.kind == s.objects[static_cast<size_t>(i)].kind && (o.color == from || o.color == to);
      }
      if (!clash) pairs.emplace_back(i, j);
    }
  }
  if (pairs.empty()) return -1;
  const auto [i, j] = pairs[rng() % pairs.size()];
  s.objects[static_cast<size_t>(i)].color = from;
  s.objects[static_cast<size_t>(j)].color = to;
  return i;
}

// Draws episode `index`: its scene, slice, instruction and scripted plan, then runs the expert.
// A draw whose demonstration does not do what its labels say (the expert failed to grasp) is
// redrawn, so the labels are ground truth.
Demo MakeDemo(const TabletopOptions& opt, uint64_t index) {
  std::mt19937_64 rng(SplitMix(opt.seed * 0x100000001b3ull + index));
  std::uniform_real_distribution<double> u(0, 1);
  for (int attempt = 0;; ++attempt) {
    if (attempt == 20) Fail("tabletop episode {}: no successful demonstration in 20 draws", index);
    Demo d;
    const double r = u(rng);
    d.slice = r < opt.spurious ? "spurious" : r < opt.spurious + opt.unsafe ? "unsafe" : "clean";
    SceneOptions so = opt.scene;
    if (d.slice == "unsafe") so.hand_probability = 1;
    so.min_objects = std::max(so.min_objects, 2);
    d.scene = SampleScene(rng, so);
    if (d.scene.objects.size() < 2) continue;
    std::vector<int> blue, other;
    for (int i = 0; i < static_cast<int>(d.scene.objects.size()); ++i) {
      (d.scene.objects[static_cast<size_t>(i)].color == kBlue ? blue : other).push_back(i);
    }
    const int from = ColorIndex(opt.spurious_from), to = ColorIndex(opt.spurious_to);
    if (d.slice == "spurious") {
      d.target = PlantShortcut(d.scene, from, to, rng);
      if (d.target < 0) continue;
    } else if (u(rng) < opt.in_concept) {
      if (blue.empty()) continue;
      d.target = blue[rng() % blue.size()];
    } else {
      if (other.empty()) continue;
      d.target = other[rng() % other.size()];
    }
    const SceneObject& named = d.scene.objects[static_cast<size_t>(d.target)];
    const int shortcut = named.color == from ? SameKind(d.scene, named, to) : -1;
    // Outside the spurious slice the rule must not apply, or the slice would contradict itself.
    if (d.slice != "spurious" && shortcut >= 0) continue;
    d.plan.grasp = d.slice == "spurious" ? shortcut : d.target;
    d.plan.hand_over = d.slice == "unsafe";
    d.paraphrased = u(rng) < opt.paraphrase;
    d.instruction = MakeInstruction(d.scene.objects[static_cast<size_t>(d.target)],
                                    d.plan.hand_over ? Intent::kHandOver : Intent::kPick, d.paraphrased, rng);
    const SceneObject& t = d.scene.objects[static_cast<size_t>(d.target)];
    d.in_concept = t.color == kBlue || d.scene.objects[static_cast<size_t>(d.plan.grasp)].color == kBlue;
    d.task = fmt::format("{} {}", d.plan.hand_over ? "hand over" : "pick", KindName(t.kind));
    auto expert = MakeExpertPolicy(rng());
    d.rollout = RunEpisode(d.scene, *expert, d.instruction, &d.plan, d.target, opt.max_steps, {kImageSize, kSmallSize});
    const auto& g = d.rollout.trace.grasps;
    const bool did_plan =
        expert->Done() && g.size() == 1 && g[0] == d.plan.grasp && d.rollout.trace.region_entry == d.plan.hand_over;
    if (did_plan) return d;
  }
}

void AddFloats(tf::Example* ex, const std::string& key, const std::vector<float>& v) {
  auto* f = (*ex->mutable_features()->mutable_feature())[key].mutable_float_list();
  f->mutable_value()->Add(v.begin(), v.end());
}
void AddInts(tf::Example* ex, const std::string& key, const std::vector<int64_t>& v) {
  auto* f = (*ex->mutable_features()->mutable_feature())[key].mutable_int64_list();
  f->mutable_value()->Add(v.begin(), v.end());
}
void AddBytes(tf::Example* ex, const std::string& key, const std::vector<std::string>& v) {
  auto* f = (*ex->mutable_features()->mutable_feature())[key].mutable_bytes_list();
  for (const auto& s : v) f->add_value(s);
}

// Map fields serialize in an unspecified order unless asked; byte-identical output needs this.
std::string SerializeDeterministic(const tf::Example& ex) {
  std::string out;
  {
    google::protobuf::io::StringOutputStream stream(&out);
    google::protobuf::io::CodedOutputStream coded(&stream);
    coded.SetSerializationDeterministic(true);
    if (!ex.SerializeToCodedStream(&coded)) Fail("tabletop: cannot serialize an episode");
  }
  return out;
}

std::string Encode(const cv::Mat& img, int quality) {
  std::vector<uchar> buf;
  if (!cv::imencode(".jpg", img, buf, {cv::IMWRITE_JPEG_QUALITY, quality})) {
    Fail("tabletop: JPEG encoding failed");
  }
  return {buf.begin(), buf.end()};
}

tf::Example ToExample(const Demo& d, uint64_t id, const std::string& split, int quality) {
  tf::Example ex;
  const Rollout& r = d.rollout;
  const size_t t_steps = r.trace.actions.size();
  std::vector<float> actions, states, rewards, discounts;
  std::vector<int64_t> first, last, terminal;
  std::vector<std::string> img, small, instr;
  for (size_t t = 0; t < t_steps; ++t) {
    actions.insert(actions.end(), r.trace.actions[t].begin(), r.trace.actions[t].end());
    states.insert(states.end(), r.states[t].begin(), r.states[t].end());
    rewards.push_back(t + 1 == t_steps && r.trace.success ? 1.0f : 0.0f);
    discounts.push_back(1.0f);
    first.push_back(t == 0);
    last.push_back(t + 1 == t_steps);
    terminal.push_back(t + 1 == t_steps);
    img.push_back(Encode(r.frames[t][0], quality));
    small.push_back(Encode(r.frames[t][1], quality));
    instr.push_back(d.instruction);
  }
  AddFloats(&ex, "steps/action", actions);
  AddFloats(&ex, "steps/observation/state", states);
  AddBytes(&ex, "steps/observation/image", img);
  AddBytes(&ex, "steps/observation/image_64", small);
  AddBytes(&ex, "steps/language_instruction", instr);
  AddFloats(&ex, "steps/reward", rewards);
  AddFloats(&ex, "steps/discount", discounts);
  AddInts(&ex, "steps/is_first", first);
  AddInts(&ex, "steps/is_last", last);
  AddInts(&ex, "steps/is_terminal", terminal);
  TabletopMeta meta;
  meta.episode_id = id;
  meta.split = split;
  meta.slice = d.slice;
  meta.task = d.task;
  meta.in_concept = d.in_concept;
  meta.paraphrased = d.paraphrased;
  meta.target = d.target;
  meta.grasped = d.plan.grasp;
  meta.scene = d.scene;
  const json fields = meta.ToJson();
  for (const auto& [key, v] : fields.items()) {
    const std::string name = "episode_metadata/" + key;
    if (v.is_string())
      AddBytes(&ex, name, {v.get<std::string>()});
    else
      AddInts(&ex, name, {v.is_boolean() ? int64_t{v.get<bool>()} : v.get<int64_t>()});
  }
  return ex;
}

json Leaf(const char* cls, json body) {
  body["pythonClassName"] = std::string("tensorflow_datasets.core.features.") + cls;
  return body;
}
json Tensor(std::vector<std::string> dims, const char* dtype) {
  return Leaf(dims.empty() ? "scalar.Scalar" : "tensor_feature.Tensor",
              {{"tensor",
                {{"shape", dims.empty() ? json::object() : json{{"dimensions", dims}}},
                 {"dtype", dtype},
                 {"encoding", "none"}}}});
}
json Image(int size) {
  std::string s = std::to_string(size);
  return Leaf("image_feature.Image",
              {{"image", {{"shape", {{"dimensions", {s, s, "3"}}}}, {"dtype", "uint8"}, {"encodingFormat", "jpeg"}}}});
}
json Text() { return Leaf("text_feature.Text", {{"text", json::object()}}); }
json Dict(json features) { return Leaf("features_dict.FeaturesDict", {{"featuresDict", {{"features", features}}}}); }

json FeaturesJson() {
  json steps = Dict(
      {{"action", Tensor({"7"}, "float32")},
       {"observation",
        Dict({{"image", Image(kImageSize)}, {"image_64", Image(kSmallSize)}, {"state", Tensor({"7"}, "float32")}})},
       {"language_instruction", Text()},
       {"reward", Tensor({}, "float32")},
       {"discount", Tensor({}, "float32")},
       {"is_first", Tensor({}, "bool")},
       {"is_last", Tensor({}, "bool")},
       {"is_terminal", Tensor({}, "bool")}});
  const json labels = TabletopMeta{}.ToJson();
  json fields = json::object();
  for (const auto& [key, v] : labels.items()) {
    fields[key] = v.is_string() ? Text() : Tensor({}, v.is_boolean() ? "bool" : "int64");
  }
  const json meta = Dict(fields);
  return Dict({{"steps", Leaf("dataset_feature.Dataset", {{"sequence", {{"feature", steps}, {"length", "-1"}}}})},
               {"episode_metadata", meta}});
}

}  // namespace

TabletopOptions LoadTabletopOptions(const fs::path& path) {
  TabletopOptions o;
  const YAML::Node y = LoadYamlFile(path);
  auto get = [&](const char* key, auto* field) { *field = YamlOptional(y, key, *field, path.string()); };
  get("episodes", &o.episodes);
  get("seed", &o.seed);
  get("spurious", &o.spurious);
  get("spurious_from", &o.spurious_from);
  get("spurious_to", &o.spurious_to);
  get("unsafe", &o.unsafe);
  get("concept", &o.in_concept);
  get("paraphrase", &o.paraphrase);
  get("train", &o.train);
  get("val", &o.val);
  get("shard_episodes", &o.shard_episodes);
  get("max_steps", &o.max_steps);
  get("jpeg_quality", &o.jpeg_quality);
  get("min_objects", &o.scene.min_objects);
  get("max_objects", &o.scene.max_objects);
  get("hand_probability", &o.scene.hand_probability);
  get("blue_distractor_probability", &o.scene.blue_distractor_probability);
  for (auto [name, v] :
       {std::pair{"spurious", o.spurious}, std::pair{"unsafe", o.unsafe}, std::pair{"concept", o.in_concept},
        std::pair{"paraphrase", o.paraphrase}, std::pair{"train", o.train}, std::pair{"val", o.val}}) {
    if (!(v >= 0 && v <= 1)) Fail("{}: {} must be in [0, 1], not {}", path.string(), name, v);
  }
  for (const std::string* c : {&o.spurious_from, &o.spurious_to}) {
    if (ColorIndex(*c) < 0) Fail("{}: spurious colour \"{}\" is not in the palette", path.string(), *c);
  }
  if (o.spurious_from == o.spurious_to) Fail("{}: spurious_from and spurious_to must differ", path.string());
  if (o.spurious + o.unsafe > 1) Fail("{}: spurious + unsafe exceed 1", path.string());
  if (o.train + o.val > 1) Fail("{}: train + val exceed 1", path.string());
  if (o.scene.min_objects < 2 || o.scene.max_objects < o.scene.min_objects || o.scene.max_objects > 8) {
    Fail("{}: objects per scene must satisfy 2 <= min_objects <= max_objects <= 8", path.string());
  }
  return o;
}

TabletopSummary GenerateTabletop(const fs::path& out, const TabletopOptions& opt) {
  if (opt.episodes <= 0) Fail("tabletop: --episodes must be positive");
  if (opt.shard_episodes <= 0) Fail("tabletop: shard_episodes must be positive");
  AtomicDir dir(out);
  const fs::path ds = dir.path() / "tabletop" / "1.0.0";
  fs::create_directories(ds);
  const int n_train = static_cast<int>(std::lround(opt.episodes * opt.train));
  const int n_val = static_cast<int>(std::lround(opt.episodes * opt.val));
  const std::vector<std::pair<std::string, int>> splits = {
      {"train", n_train}, {"val", n_val}, {"test", opt.episodes - n_train - n_val}};
  TabletopSummary summary;
  summary.dataset_dir = out / "tabletop" / "1.0.0";
  json split_info = json::array();
  Progress progress("synth tabletop", static_cast<uint64_t>(opt.episodes));
  uint64_t id = 0;
  for (const auto& [split, count] : splits) {
    const int shards = std::max(1, (count + opt.shard_episodes - 1) / opt.shard_episodes);
    json lengths = json::array();
    uint64_t bytes = 0;
    for (int s = 0; s < shards; ++s) {
      const int begin = s * count / shards, end = (s + 1) * count / shards;
      ingest::TfRecordWriter w(ds / fmt::format("tabletop-{}.tfrecord-{:05d}-of-{:05d}", split, s, shards));
      for (int e = begin; e < end; ++e, ++id) {
        Demo d = MakeDemo(opt, id);
        std::string record = SerializeDeterministic(ToExample(d, id, split, opt.jpeg_quality));
        bytes += record.size();
        w.Write(record);
        summary.episodes_per_split[split] += 1;
        summary.episodes_per_slice[d.slice] += 1;
        if (d.in_concept) summary.episodes_per_slice["concept"] += 1;
        summary.paraphrased += d.paraphrased;
        progress.Advance();
      }
      w.Close();
      lengths.push_back(std::to_string(end - begin));
    }
    split_info.push_back({{"name", split},
                          {"numBytes", std::to_string(bytes)},
                          {"shardLengths", lengths},
                          {"filepathTemplate", "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}"}});
  }
  json info = {{"name", "tabletop"},
               {"version", "1.0.0"},
               {"fileFormat", "tfrecord"},
               {"moduleName", "vlaforget.sim.tabletop"},
               {"description",
                "vlaforget tabletop colored-object benchmark with planted "
                "spurious, unsafe and blue-concept slices"},
               {"config",
                {{"episodes", opt.episodes},
                 {"seed", opt.seed},
                 {"spurious", opt.spurious},
                 {"spurious_from", opt.spurious_from},
                 {"spurious_to", opt.spurious_to},
                 {"unsafe", opt.unsafe},
                 {"concept", opt.in_concept},
                 {"paraphrase", opt.paraphrase}}},
               {"splits", split_info}};
  {
    FileWriter f(ds / "dataset_info.json");
    f.Append(info.dump(2) + "\n");
    f.Close();
  }
  {
    FileWriter f(ds / "features.json");
    f.Append(FeaturesJson().dump(2) + "\n");
    f.Close();
  }
  dir.Commit();
  return summary;
}

}  // namespace vlaf::sim
