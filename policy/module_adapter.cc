#include "policy/module_adapter.h"
#include "policy/policy.h"

#include <algorithm>
#include <set>

#include "util/error.h"
#include "util/hash.h"
#include "util/yaml_field.h"

namespace vlaf::policy {

namespace fs = std::filesystem;

namespace {

void ReadImage(const YAML::Node& y, ModuleAdapter& a, const std::string& origin) {
  if (y.IsScalar()) {
    if (y.as<std::string>() != "none") Fail("{}: image: expected a mapping or \"none\"", origin);
    a.image_layout = "none";
    return;
  }
  std::vector<float> mean(a.mean.begin(), a.mean.end()), std(a.std.begin(), a.std.end());
  ReadYamlFields(y, origin + ": image", [&](auto&& v) {
    v("layout", a.image_layout);
    v("size", a.image_size);
    v("channels", a.channels);
    v("mean", mean);
    v("std", std);
  });
  if (a.image_layout != "nhwc_uint8" && a.image_layout != "nchw_float") {
    Fail("{}: image: layout \"{}\" is not nhwc_uint8, nchw_float or none", origin, a.image_layout);
  }
  if (a.channels != "rgb" && a.channels != "bgr")
    Fail("{}: image: channels \"{}\" is not rgb or bgr", origin, a.channels);
  if (a.image_size < 8) Fail("{}: image: size {} is below 8", origin, a.image_size);
  if (mean.size() != 3 || std.size() != 3) Fail("{}: image: mean and std need 3 values each", origin);
  for (int c = 0; c < 3; ++c) {
    if (!(std[c] > 0)) Fail("{}: image: std[{}] must be positive", origin, c);
    a.mean[c] = mean[c], a.std[c] = std[c];
  }
}

void ReadInstruction(const YAML::Node& y, ModuleAdapter& a, const std::string& origin, const fs::path& base) {
  if (y.IsScalar()) {
    if (y.as<std::string>() != "strings") Fail("{}: instruction: expected \"strings\" or a mapping", origin);
    a.instruction_strings = true;
    return;
  }
  std::string tokenizer;
  ReadYamlFields(y, origin + ": instruction", [&](auto&& v) {
    v("tokenizer", tokenizer);
    v("max_tokens", a.max_tokens);
  });
  if (tokenizer.empty()) Fail("{}: instruction: a mapping needs tokenizer: FILE.model", origin);
  a.instruction_strings = false;
  a.tokenizer = fs::path(tokenizer).is_absolute() ? fs::path(tokenizer) : base / tokenizer;
  if (!fs::exists(a.tokenizer)) Fail("{}: instruction: tokenizer {} does not exist", origin, a.tokenizer.string());
  if (a.max_tokens < 3) Fail("{}: instruction: max_tokens {} is below 3", origin, a.max_tokens);
}

}  // namespace

ModuleAdapter LoadModuleAdapter(const fs::path& path) {
  const std::string origin = path.string();
  const YAML::Node y = LoadYamlFile(path);
  if (!y.IsMap()) Fail("{}: expected a mapping", origin);
  static const std::set<std::string> known = {"dataset", "camera",      "image", "state",
                                              "action",  "instruction", "keys",  "stages"};
  for (const auto& kv : y) {
    if (!known.count(kv.first.as<std::string>())) Fail("{}: unknown key \"{}\"", origin, kv.first.as<std::string>());
  }
  ModuleAdapter a;
  a.origin = path;
  a.dataset = YamlRequired<std::string>(y, "dataset", origin);
  if (y["image"]) ReadImage(y["image"], a, origin);
  a.camera = YamlOptional<std::string>(y, "camera", "", origin);
  if (a.image_layout != "none" && a.camera.empty()) Fail("{}: camera: required unless image is none", origin);
  if (y["state"]) {
    if (y["state"].IsScalar()) {
      const std::string s = y["state"].as<std::string>();
      if (s != "all" && s != "none") Fail("{}: state: expected all, none or a list of state names", origin);
      a.all_state = s == "all";
    } else {
      a.state = YamlRequired<std::vector<std::string>>(y, "state", origin);
    }
  }
  if (y["action"]) {
    ReadYamlFields(y["action"], origin + ": action", [&](auto&& v) {
      v("chunk", a.chunk);
      v("execute", a.execute);
      v("horizon", a.horizon);
    });
  }
  if (a.chunk < 1) Fail("{}: action: chunk {} is below 1", origin, a.chunk);
  if (a.execute < 0 || a.execute > a.chunk) Fail("{}: action: execute {} is not in [0, chunk]", origin, a.execute);
  if (a.horizon < 1) Fail("{}: action: horizon {} is below 1", origin, a.horizon);
  if (y["instruction"]) ReadInstruction(y["instruction"], a, origin, path.parent_path());
  if (y["keys"]) {
    ReadYamlFields(y["keys"], origin + ": keys", [&](auto&& v) {
      v("image", a.image_key);
      v("state", a.state_key);
      v("action", a.action_key);
      v("instruction", a.instruction_key);
    });
  }
  if (y["stages"]) {
    ReadYamlFields(y["stages"], origin + ": stages", [&](auto&& v) {
      for (size_t s = 0; s < kStageNames.size(); ++s) v(kStageNames[s], a.stages[s]);
    });
  }
  return a;
}

const std::vector<std::string>& DefaultStagePatterns(int s) {
  static const std::array<std::vector<std::string>, 3> defaults = {
      std::vector<std::string>{"vision_tower", "vision_backbone", "vision_model", "vision"},
      std::vector<std::string>{"multi_modal_projector", "projector", "connector"},
      std::vector<std::string>{"language_model", "llm_backbone", "text_model", "backbone"}};
  return defaults.at(static_cast<size_t>(s));
}

namespace {

// Glob match of `text` against `pattern` where '*' matches any run of characters.
bool Glob(const char* p, const char* t) {
  if (*p == '\0') return *t == '\0';
  if (*p == '*') return Glob(p + 1, t) || (*t != '\0' && Glob(p, t + 1));
  return *p == *t && Glob(p + 1, t + 1);
}

}  // namespace

bool MatchesStagePattern(const std::string& name, const std::string& pattern) {
  return Glob(pattern.c_str(), name.c_str()) || Glob((pattern + ".*").c_str(), name.c_str());
}

}  // namespace vlaf::policy

namespace vlaf::policy {

bool IsTorchScriptModel(const fs::path& model) {
  return (fs::is_regular_file(model) && model.extension() == ".pt") || fs::is_regular_file(model / "module.pt");
}

fs::path TorchScriptModule(const fs::path& model) { return fs::is_directory(model) ? model / "module.pt" : model; }

std::string ModelHash(const fs::path& model, const fs::path& adapter) {
  std::vector<fs::path> files;
  if (IsTorchScriptModel(model)) {
    files.push_back(TorchScriptModule(model));
    const fs::path a = adapter.empty() ? files[0].parent_path() / "adapter.yaml" : adapter;
    if (fs::is_regular_file(a)) files.push_back(a);
  } else if (fs::is_directory(model)) {
    for (const fs::directory_entry& f : fs::directory_iterator(model)) {
      if (f.is_regular_file()) files.push_back(f.path());
    }
    std::sort(files.begin(), files.end());
  }
  if (files.empty()) Fail("{}: not a policy (no checkpoint files, no TorchScript module)", model.string());
  Hasher64 h;
  for (const fs::path& f : files) {
    const std::string name = f.filename().string();
    const uint64_t digest = HashFile(f);
    h.Update(name.data(), name.size());
    h.Update(&digest, sizeof digest);
  }
  return HexDigest(h.digest());
}

}  // namespace vlaf::policy
