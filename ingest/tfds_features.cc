#include "ingest/tfds_features.h"

#include <fstream>
#include <nlohmann/json.hpp>

#include "util/error.h"

namespace vlaf::ingest {

using nlohmann::json;

int64_t FeatureLeaf::elements() const {
  int64_t n = 1;
  for (int64_t d : shape) {
    if (d < 0) Fail("feature {}: dynamic shape is not supported for a per-step tensor", key);
    n *= d;
  }
  return n;
}

namespace {

std::vector<int64_t> ParseShape(const json& node, const std::string& origin) {
  std::vector<int64_t> shape;
  auto it = node.find("shape");
  if (it == node.end() || !it->contains("dimensions")) return shape;
  for (const auto& d : (*it)["dimensions"]) {
    try {
      shape.push_back(d.is_string() ? std::stoll(d.get<std::string>()) : d.get<int64_t>());
    } catch (const std::exception&) {
      Fail("{}: bad shape dimension {}", origin, d.dump());
    }
  }
  return shape;
}

void Walk(const json& node, const std::string& key, bool per_step, const std::string& file,
          std::vector<FeatureLeaf>* out) {
  const std::string origin = file + ": feature \"" + key + "\"";
  if (!node.is_object()) Fail("{}: not an object", origin);
  if (node.contains("featuresDict")) {
    const json& features = node["featuresDict"]["features"];
    for (auto it = features.begin(); it != features.end(); ++it) {
      Walk(it.value(), key.empty() ? it.key() : key + "/" + it.key(), per_step, file, out);
    }
    return;
  }
  if (node.contains("sequence")) {
    if (per_step) {
      Fail("{}: a sequence inside a sequence (ragged tensors) is not supported", origin);
    }
    Walk(node["sequence"]["feature"], key, true, file, out);
    return;
  }
  FeatureLeaf leaf;
  leaf.key = key;
  leaf.per_step = per_step;
  if (node.contains("image")) {
    const json& img = node["image"];
    leaf.kind = FeatureLeaf::Kind::kImage;
    leaf.dtype = img.value("dtype", "uint8");
    leaf.shape = ParseShape(img, origin);
    leaf.encoding = img.value("encodingFormat", "png");
  } else if (node.contains("text")) {
    leaf.kind = FeatureLeaf::Kind::kText;
    leaf.dtype = "string";
    leaf.encoding = "none";
  } else if (node.contains("tensor")) {
    const json& t = node["tensor"];
    leaf.kind = t.value("dtype", "") == "string" ? FeatureLeaf::Kind::kText : FeatureLeaf::Kind::kTensor;
    leaf.dtype = t.value("dtype", "");
    leaf.shape = ParseShape(t, origin);
    leaf.encoding = t.value("encoding", "none");
  } else if (node.contains("classLabel")) {
    leaf.dtype = "int64";
    leaf.encoding = "none";
  } else {
    Fail("{}: unknown feature kind (pythonClassName {})", origin, node.value("pythonClassName", "?"));
  }
  out->push_back(std::move(leaf));
}

}  // namespace

std::vector<FeatureLeaf> ParseFeaturesJson(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) Fail("{}: cannot open", path.string());
  json j;
  try {
    j = json::parse(in);
  } catch (const json::parse_error& e) {
    Fail("{}: invalid JSON: {}", path.string(), e.what());
  }
  std::vector<FeatureLeaf> leaves;
  Walk(j, "", false, path.string(), &leaves);
  return leaves;
}

const FeatureLeaf* FindLeaf(const std::vector<FeatureLeaf>& leaves, const std::string& key) {
  for (const auto& l : leaves) {
    if (l.key == key) return &l;
  }
  return nullptr;
}

}  // namespace vlaf::ingest
