// The leaves of a TFDS features.json FeatureConnector tree, flattened to tf.Example keys.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace vlaf::ingest {

struct FeatureLeaf {
  enum class Kind { kTensor, kImage, kText };
  std::string key;  // tf.Example key, e.g. "steps/observation/image_0"
  Kind kind = Kind::kTensor;
  bool per_step = false;       // under the "steps" Dataset: one value per step, concatenated
  std::string dtype;           // "float32", "uint8", "bool", "int64", ...; "string" for text
  std::vector<int64_t> shape;  // per-step (or per-episode) shape; empty for scalars
  std::string encoding;        // tensors: "none", "zlib" or "bytes"; images: "jpeg" or "png"

  // Number of values per step (product of the shape; 1 for scalars). Requires a static shape.
  int64_t elements() const;
};

// Parses features.json. Throws Error naming the file and the feature path on a node kind this
// reader does not understand (e.g. a nested sequence inside steps).
std::vector<FeatureLeaf> ParseFeaturesJson(const std::filesystem::path& path);

// The leaf with `key`, or nullptr.
const FeatureLeaf* FindLeaf(const std::vector<FeatureLeaf>& leaves, const std::string& key);

}  // namespace vlaf::ingest
