#include "ingest/dataset_config.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>

#include "util/error.h"
#include "util/yaml_field.h"

namespace vlaf::ingest {

namespace fs = std::filesystem;

namespace {

GripperEncoding ParseGripper(const std::string& s, const fs::path& file) {
  if (s == "open_1_closed_0") return GripperEncoding::kOpen1Closed0;
  if (s == "closed_1_open_0") return GripperEncoding::kClosed1Open0;
  if (s == "open_1_closed_minus1") return GripperEncoding::kOpen1ClosedMinus1;
  if (s == "closed_1_open_minus1") return GripperEncoding::kClosed1OpenMinus1;
  if (s == "relative_close_1_open_minus1") return GripperEncoding::kRelativeClose1OpenMinus1;
  Fail(
      "{}: gripper.encoding \"{}\" is not one of open_1_closed_0, closed_1_open_0, "
      "open_1_closed_minus1, closed_1_open_minus1, relative_close_1_open_minus1",
      file.string(), s);
}

// The keys only a Zarr replay buffer has; in an RLDS config they are an error, not ignored.
void LoadZarrKeys(const YAML::Node& root, const fs::path& path, DatasetConfig* c) {
  const bool zarr = c->format == DatasetConfig::Format::kZarr;
  for (const char* key : {"episode_ends", "task_text", "episode_fields"}) {
    if (root[key] && !zarr) Fail("{}: key \"{}\" is for format: zarr", path.string(), key);
  }
  if (!zarr) {
    if (c->state_end >= 0) Fail("{}: state.columns is for format: zarr", path.string());
    return;
  }
  c->episode_ends_key = YamlRequired<std::string>(root, "episode_ends", path);
  c->task_text = YamlOptional<std::string>(root, "task_text", "", path);
  if (YAML::Node fields = root["episode_fields"]) {
    for (const auto& f : fields) {
      c->episode_fields.push_back(
          {YamlRequired<std::string>(f, "key", path), YamlRequired<std::string>(f, "name", path)});
    }
  }
  if (!c->instruction_key.empty() || !c->reward_key.empty() || !c->task_key.empty()) {
    Fail("{}: a zarr config takes task_text, not instruction, reward or task keys", path.string());
  }
  if (c->action_keys.size() != 1 || c->state_keys.size() > 1) {
    Fail("{}: a zarr config names one action array and at most one state array", path.string());
  }
}

}  // namespace

DatasetConfig LoadDatasetConfig(const fs::path& path) {
  const YAML::Node root = LoadYamlFile(path);
  DatasetConfig c;
  c.file = path;
  const std::string format = YamlOptional<std::string>(root, "format", "rlds", path);
  if (format != "rlds" && format != "zarr") Fail("{}: format \"{}\" is not rlds or zarr", path.string(), format);
  c.format = format == "zarr" ? DatasetConfig::Format::kZarr : DatasetConfig::Format::kRlds;
  c.name = YamlRequired<std::string>(root, "name", path);
  c.aliases = YamlOptional<std::vector<std::string>>(root, "aliases", {}, path);
  YAML::Node action = root["action"];
  if (!action) Fail("{}: missing required key \"action\"", path.string());
  c.action_keys = YamlRequired<std::vector<std::string>>(action, "keys", path);
  c.action_names = YamlRequired<std::vector<std::string>>(action, "names", path);
  if (YAML::Node state = root["state"]) {
    c.state_keys = YamlRequired<std::vector<std::string>>(state, "keys", path);
    c.state_names = YamlRequired<std::vector<std::string>>(state, "names", path);
    if (state["columns"]) {
      const auto cols = YamlRequired<std::vector<int>>(state, "columns", path);
      if (cols.size() != 2 || cols[0] < 0 || cols[1] <= cols[0]) {
        Fail("{}: state.columns must be [begin, end) with 0 <= begin < end", path.string());
      }
      c.state_begin = cols[0];
      c.state_end = cols[1];
      if (static_cast<size_t>(c.state_end - c.state_begin) != c.state_names.size()) {
        Fail("{}: state.columns keeps {} columns, state.names has {}", path.string(), c.state_end - c.state_begin,
             c.state_names.size());
      }
    }
  }
  if (YAML::Node cams = root["cameras"]) {
    for (const auto& cam : cams) {
      c.cameras.push_back({YamlRequired<std::string>(cam, "key", path), YamlRequired<std::string>(cam, "name", path)});
    }
  }
  if (YAML::Node instr = root["instruction"]) {
    c.instruction_key = YamlRequired<std::string>(instr, "key", path);
    std::string enc = YamlOptional<std::string>(instr, "encoding", "text", path);
    if (enc != "text" && enc != "codepoints") {
      Fail("{}: instruction.encoding \"{}\" is not text or codepoints", path.string(), enc);
    }
    c.instruction_codepoints = enc == "codepoints";
    c.task_from_instruction = YamlOptional<bool>(instr, "is_task", false, path);
  }
  c.reward_key = YamlOptional<std::string>(root, "reward", "", path);
  c.task_key = YamlOptional<std::string>(root, "task", "", path);
  if (!c.task_key.empty() && c.task_from_instruction) {
    Fail("{}: give either task or instruction.is_task, not both", path.string());
  }
  if (YAML::Node g = root["gripper"]) {
    c.gripper_dim = YamlRequired<int>(g, "action_dim", path);
    c.gripper = ParseGripper(YamlRequired<std::string>(g, "encoding", path), path);
  }
  c.fps = YamlOptional<double>(root, "fps", 0.0, path);
  LoadZarrKeys(root, path, &c);
  if (c.gripper_dim >= static_cast<int>(c.action_names.size())) {
    Fail("{}: gripper.action_dim {} is outside the {} action names", path.string(), c.gripper_dim,
         c.action_names.size());
  }
  return c;
}

std::optional<DatasetConfig> FindDatasetConfig(const fs::path& dir, const std::string& dataset_name,
                                               DatasetConfig::Format format) {
  std::error_code ec;
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (e.path().extension() == ".yaml") files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  for (const auto& f : files) {
    DatasetConfig c = LoadDatasetConfig(f);
    if (c.format != format) continue;
    if (c.name == dataset_name || std::find(c.aliases.begin(), c.aliases.end(), dataset_name) != c.aliases.end()) {
      return c;
    }
  }
  return std::nullopt;
}

namespace {

bool IsFloat(const FeatureLeaf& l) { return l.dtype == "float32" || l.dtype == "float64"; }

// Appends the leaf's dims as names "<last path component>" or "<component>_<i>".
void AddDims(const FeatureLeaf& l, std::vector<std::string>* keys, std::vector<std::string>* names) {
  keys->push_back(l.key);
  const std::string base = l.key.substr(l.key.rfind('/') + 1);
  const int64_t n = l.elements();
  for (int64_t i = 0; i < n; ++i) names->push_back(n == 1 ? base : base + "_" + std::to_string(i));
}

}  // namespace

DatasetConfig InferDatasetConfig(const std::vector<FeatureLeaf>& leaves, const std::string& name) {
  DatasetConfig c;
  c.name = name;
  auto static_shape = [](const FeatureLeaf& l) {
    for (int64_t d : l.shape) {
      if (d < 0) return false;
    }
    return true;
  };
  if (const FeatureLeaf* a = FindLeaf(leaves, "steps/action");
      a != nullptr && a->kind == FeatureLeaf::Kind::kTensor && static_shape(*a)) {
    AddDims(*a, &c.action_keys, &c.action_names);
  } else {
    for (const auto& l : leaves) {
      if (l.per_step && l.key.rfind("steps/action/", 0) == 0 && IsFloat(l) && static_shape(l) && l.shape.size() <= 1) {
        AddDims(l, &c.action_keys, &c.action_names);
      }
    }
  }
  if (c.action_keys.empty()) {
    Fail(
        "dataset {}: no config in configs/datasets/ and no float steps/action tensor to infer "
        "one from; write a config and pass --config",
        name);
  }
  for (const auto& l : leaves) {
    if (l.per_step && l.key.rfind("steps/observation/", 0) == 0 && IsFloat(l) && l.kind == FeatureLeaf::Kind::kTensor &&
        l.shape.size() == 1 && l.shape[0] > 0 && l.key.find("embedding") == std::string::npos) {
      AddDims(l, &c.state_keys, &c.state_names);
    }
  }
  for (const auto& l : leaves) {
    if (l.per_step && l.kind == FeatureLeaf::Kind::kImage && l.shape.size() == 3) {
      c.cameras.push_back({l.key, l.key.substr(l.key.rfind('/') + 1)});
    }
  }
  for (const char* key : {"steps/language_instruction", "steps/observation/natural_language_instruction"}) {
    if (FindLeaf(leaves, key) != nullptr && c.instruction_key.empty()) c.instruction_key = key;
  }
  if (c.instruction_key.empty()) {
    const FeatureLeaf* codes = FindLeaf(leaves, "steps/observation/instruction");
    if (codes != nullptr && codes->kind == FeatureLeaf::Kind::kTensor) {
      c.instruction_key = codes->key;
      c.instruction_codepoints = true;
    }
  }
  if (c.instruction_key.empty()) {
    for (const auto& l : leaves) {
      if (l.kind == FeatureLeaf::Kind::kText && l.key.rfind("steps/", 0) == 0) {
        c.instruction_key = l.key;
        break;
      }
    }
  }
  c.task_from_instruction = !c.instruction_key.empty();
  if (FindLeaf(leaves, "steps/reward") != nullptr) c.reward_key = "steps/reward";
  return c;
}

void NormalizeGripper(const DatasetConfig& c, size_t steps, std::vector<float>* actions) {
  if (c.gripper_dim < 0) return;
  const size_t a = c.action_names.size(), g = static_cast<size_t>(c.gripper_dim);
  auto at = [&](size_t t) -> float& { return (*actions)[t * a + g]; };
  switch (c.gripper) {
    case GripperEncoding::kOpen1Closed0:
      return;
    case GripperEncoding::kClosed1Open0:
      for (size_t t = 0; t < steps; ++t) at(t) = 1.0f - at(t);
      return;
    case GripperEncoding::kOpen1ClosedMinus1:
      for (size_t t = 0; t < steps; ++t) at(t) = (at(t) + 1.0f) / 2.0f;
      return;
    case GripperEncoding::kClosed1OpenMinus1:
      for (size_t t = 0; t < steps; ++t) at(t) = (1.0f - at(t)) / 2.0f;
      return;
    case GripperEncoding::kRelativeClose1OpenMinus1: {
      // Before the first command the gripper is in the state opposite to it; a step without a
      // command (|g| <= 0.1) keeps the previous state.
      float state = 1.0f;
      for (size_t t = 0; t < steps; ++t) {
        if (at(t) > 0.1f) {
          state = 1.0f;
          break;
        }
        if (at(t) < -0.1f) {
          state = 0.0f;
          break;
        }
      }
      for (size_t t = 0; t < steps; ++t) {
        if (at(t) > 0.1f)
          state = 0.0f;
        else if (at(t) < -0.1f)
          state = 1.0f;
        at(t) = state;
      }
      return;
    }
  }
}

}  // namespace vlaf::ingest
