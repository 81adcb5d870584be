// Selectors: which episodes of a store an unlearning request is about.
//
// A selector is a tree read from a request's YAML: leaves test one property of an episode, and
// `all` / `any` / `not` combine them (a mapping with several keys means all of them). See
// docs/splits.md for the syntax.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

namespace YAML {
class Node;
}

namespace vlaf::store {
class Store;
}

namespace vlaf::splits {

class Selector {
 public:
  virtual ~Selector() = default;

  // Parses `node`. Throws Error naming `origin` (the request file and key path) and what is
  // wrong: an unknown key, a bad regex, a value of the wrong type.
  static std::unique_ptr<Selector> Parse(const YAML::Node& node, const std::string& origin);

  // Whether episode `e` of `store` is selected. `metadata` is that episode's metadata, parsed.
  virtual bool Matches(const store::Store& store, uint64_t e, const nlohmann::json& metadata) const = 0;

  // The selector as written, with defaults filled in (for splits.json).
  virtual nlohmann::json ToJson() const = 0;
};

// The episodes of `store` that `selector` matches, ascending. Throws Error naming the episode
// whose metadata is not a JSON object.
std::vector<uint64_t> Select(const store::Store& store, const Selector& selector);

}  // namespace vlaf::splits
