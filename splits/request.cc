#include "splits/request.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <set>

#include "util/error.h"
#include "util/yaml_field.h"

namespace vlaf::splits {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

void CheckKeys(const YAML::Node& node, const std::set<std::string>& allowed, const std::string& origin) {
  if (!node.IsMap()) Fail("{}: expected a mapping", origin);
  for (const auto& kv : node) {
    const std::string key = kv.first.as<std::string>();
    if (!allowed.count(key)) {
      std::string list;
      for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
      Fail("{}: unknown key \"{}\" (expected one of {})", origin, key, list);
    }
  }
}

std::vector<uint64_t> ReadSeedsFile(const fs::path& path) {
  std::ifstream in(path);
  if (!in) Fail("{}: cannot open the seeds file", path.string());
  const json j = json::parse(in, nullptr, false);
  if (!j.is_array()) Fail("{}: a seeds file is a JSON array of episode ids", path.string());
  std::vector<uint64_t> out;
  for (size_t i = 0; i < j.size(); ++i) {
    if (!j[i].is_number_unsigned()) Fail("{}: entry {} ({}) is not an episode id", path.string(), i, j[i].dump());
    out.push_back(j[i].get<uint64_t>());
  }
  return out;
}

}  // namespace

Request LoadRequest(const fs::path& path) {
  const YAML::Node y = LoadYamlFile(path);
  const std::string where = path.string();
  CheckKeys(y,
            {"name", "description", "select", "seeds", "seeds_file", "forget_fraction", "ratios", "stratify", "seed",
             "boundary", "mismatch", "dedup"},
            where);
  Request r;
  r.file = path;
  r.name = YamlOptional<std::string>(y, "name", path.stem().string(), where);
  r.description = YamlOptional<std::string>(y, "description", "", where);
  r.seeds = YamlOptional<std::vector<uint64_t>>(y, "seeds", {}, where);
  if (y["seeds_file"]) {
    fs::path f = YamlRequired<std::string>(y, "seeds_file", where);
    if (f.is_relative()) f = path.parent_path() / f;
    try {
      for (uint64_t s : ReadSeedsFile(f)) r.seeds.push_back(s);
    } catch (const Error& e) {
      Fail("{}: seeds_file: {}", where, e.what());
    }
  }
  std::sort(r.seeds.begin(), r.seeds.end());
  r.seeds.erase(std::unique(r.seeds.begin(), r.seeds.end()), r.seeds.end());
  if (y["select"]) {
    r.select = Selector::Parse(y["select"], where + ": select");
  } else if (r.seeds.empty()) {
    Fail("{}: a request needs a `select:` selector or flagged `seeds:`", where);
  }
  r.forget_fraction = YamlOptional<double>(y, "forget_fraction", 1.0, where);
  if (!(r.forget_fraction > 0 && r.forget_fraction <= 1)) {
    Fail("{}: forget_fraction must be in (0, 1], not {}", where, r.forget_fraction);
  }
  if (const YAML::Node ratios = y["ratios"]) {
    CheckKeys(ratios, {"train", "val", "test"}, where + ": ratios");
    r.train = YamlOptional<double>(ratios, "train", r.train, where + ": ratios");
    r.val = YamlOptional<double>(ratios, "val", r.val, where + ": ratios");
    r.test = YamlOptional<double>(ratios, "test", r.test, where + ": ratios");
  }
  if (r.train <= 0 || r.val < 0 || r.test < 0 || std::abs(r.train + r.val + r.test - 1) > 1e-6) {
    Fail("{}: ratios must be non-negative with train > 0 and sum to 1 (got {} / {} / {})", where, r.train, r.val,
         r.test);
  }
  r.stratify = YamlOptional<std::string>(y, "stratify", r.stratify, where);
  if (r.stratify != "task" && r.stratify != "dataset" && r.stratify != "none") {
    Fail("{}: stratify must be task, dataset or none, not \"{}\"", where, r.stratify);
  }
  r.seed = YamlOptional<uint64_t>(y, "seed", 0, where);
  if (const YAML::Node b = y["boundary"]) {
    const std::string w = where + ": boundary";
    CheckKeys(
        b, {"enabled", "channels", "k", "quantile", "visual_min", "instruction_min", "trajectory_max", "max_fraction"},
        w);
    index::BoundaryOptions& o = r.boundary_options;
    r.boundary = YamlOptional<bool>(b, "enabled", true, w);
    o.channels = YamlOptional<std::vector<std::string>>(b, "channels", o.channels, w);
    for (const auto& c : o.channels) {
      if (c != "visual" && c != "instruction" && c != "trajectory") {
        Fail("{}: channel \"{}\" is not visual, instruction or trajectory", w, c);
      }
    }
    o.k = YamlOptional<int>(b, "k", o.k, w);
    if (o.k < 1) Fail("{}: k must be at least 1", w);
    o.quantile = YamlOptional<double>(b, "quantile", o.quantile, w);
    if (!(o.quantile > 0 && o.quantile < 1)) Fail("{}: quantile must be in (0, 1)", w);
    o.visual_min = YamlOptional<float>(b, "visual_min", o.visual_min, w);
    o.instruction_min = YamlOptional<float>(b, "instruction_min", o.instruction_min, w);
    o.trajectory_max = YamlOptional<float>(b, "trajectory_max", o.trajectory_max, w);
    o.max_fraction = YamlOptional<double>(b, "max_fraction", o.max_fraction, w);
    if (!(o.max_fraction >= 0 && o.max_fraction <= 1)) Fail("{}: max_fraction must be in [0, 1]", w);
  }
  if (const YAML::Node m = y["mismatch"]) {
    const std::string w = where + ": mismatch";
    CheckKeys(m, {"enabled", "weights", "candidates", "one_to_one"}, w);
    index::MismatchOptions& o = r.mismatch_options;
    r.mismatch = YamlOptional<bool>(m, "enabled", true, w);
    if (const YAML::Node wt = m["weights"]) {
      CheckKeys(wt, {"instruction", "visual", "trajectory"}, w + ".weights");
      o.w_instruction = YamlOptional<float>(wt, "instruction", o.w_instruction, w);
      o.w_visual = YamlOptional<float>(wt, "visual", o.w_visual, w);
      o.w_trajectory = YamlOptional<float>(wt, "trajectory", o.w_trajectory, w);
    }
    o.candidates = YamlOptional<int>(m, "candidates", o.candidates, w);
    if (o.candidates < 1) Fail("{}: candidates must be at least 1", w);
    o.one_to_one = YamlOptional<bool>(m, "one_to_one", o.one_to_one, w);
  }
  if (const YAML::Node d = y["dedup"]) {
    const std::string w = where + ": dedup";
    CheckKeys(d, {"action", "cosine"}, w);
    r.dedup = YamlOptional<std::string>(d, "action", r.dedup, w);
    if (r.dedup != "move" && r.dedup != "drop") Fail("{}: action must be move or drop, not \"{}\"", w, r.dedup);
    r.dedup_cosine = YamlOptional<float>(d, "cosine", r.dedup_cosine, w);
  }
  return r;
}

json Request::ToJson() const {
  const index::BoundaryOptions& b = boundary_options;
  const index::MismatchOptions& m = mismatch_options;
  return {
      {"name", name},
      {"description", description},
      {"file", file.filename().string()},
      {"select", select ? select->ToJson() : json(nullptr)},
      {"seeds", seeds},
      {"forget_fraction", forget_fraction},
      {"ratios", {{"train", train}, {"val", val}, {"test", test}}},
      {"stratify", stratify},
      {"seed", seed},
      {"boundary",
       {{"enabled", boundary},
        {"channels", b.channels},
        {"k", b.k},
        {"quantile", b.quantile},
        {"visual_min", b.visual_min},
        {"instruction_min", b.instruction_min},
        {"trajectory_max", b.trajectory_max},
        {"max_fraction", b.max_fraction}}},
      {"mismatch",
       {{"enabled", mismatch},
        {"weights", {{"instruction", m.w_instruction}, {"visual", m.w_visual}, {"trajectory", m.w_trajectory}}},
        {"candidates", m.candidates},
        {"one_to_one", m.one_to_one}}},
      {"dedup", {{"action", dedup}, {"cosine", dedup_cosine}}},
  };
}

}  // namespace vlaf::splits
