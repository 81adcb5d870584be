// Reading YAML configuration files with the context an error message needs.
#pragma once

#include <yaml-cpp/yaml.h>

#include <filesystem>
#include <string>

#include "util/error.h"

namespace vlaf {

// Parses the YAML file at `path`. Throws Error "<path>: cannot parse YAML: ..." on failure.
inline YAML::Node LoadYamlFile(const std::filesystem::path& path) {
  try {
    return YAML::LoadFile(path.string());
  } catch (const YAML::Exception& e) {
    Fail("{}: cannot parse YAML: {}", path.string(), e.what());
  }
}

// node[key] as T. Throws Error "<origin>: missing required key "key"" or naming the bad value.
template <typename T>
T YamlRequired(const YAML::Node& node, const char* key, const std::string& origin) {
  if (!node[key]) Fail("{}: missing required key \"{}\"", origin, key);
  try {
    return node[key].as<T>();
  } catch (const YAML::Exception& e) {
    Fail("{}: key \"{}\": {}", origin, key, e.what());
  }
}

// node[key] as T, or `fallback` when the key is absent.
template <typename T>
T YamlOptional(const YAML::Node& node, const char* key, T fallback, const std::string& origin) {
  if (!node[key]) return fallback;
  return YamlRequired<T>(node, key, origin);
}

}  // namespace vlaf
