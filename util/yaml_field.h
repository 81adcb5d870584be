// Reading YAML configuration files with the context an error message needs.
#pragma once

#include <yaml-cpp/yaml.h>

#include <filesystem>
#include <set>
#include <string>

#include "util/enum_names.h"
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

// node[key] as T; a named enum (util/enum_names.h) is read by its name. Throws Error "<origin>:
// missing required key "key"" or naming the bad value.
template <typename T>
T YamlRequired(const YAML::Node& node, const char* key, const std::string& origin) {
  if (!node[key]) Fail("{}: missing required key \"{}\"", origin, key);
  try {
    if constexpr (NamedEnum<T>) {
      return FromName<T>(node[key].as<std::string>());
    } else {
      return node[key].as<T>();
    }
  } catch (const YAML::Exception& e) {
    Fail("{}: key \"{}\": {}", origin, key, e.what());
  } catch (const Error& e) {
    Fail("{}: key \"{}\": {}", origin, key, e.what());
  }
}

// node[key] as T, or `fallback` when the key is absent.
template <typename T>
T YamlOptional(const YAML::Node& node, const char* key, T fallback, const std::string& origin) {
  if (!node[key]) return fallback;
  return YamlRequired<T>(node, key, origin);
}

// Reads a config struct from the mapping `y`: `fields(visit)` calls visit(key, field) for each
// field, and each key present overwrites its field (absent keys keep their value). A key that
// is neither a field nor in `also_known` is an error naming `origin`.
template <typename Fields>
void ReadYamlFields(const YAML::Node& y, const std::string& origin, Fields&& fields,
                    const std::set<std::string>& also_known = {}) {
  if (!y.IsMap()) Fail("{}: expected a mapping", origin);
  std::set<std::string> known = also_known;
  fields([&](const char* key, auto& field) {
    known.insert(key);
    field = YamlOptional(y, key, field, origin);
  });
  for (const auto& kv : y) {
    const std::string key = kv.first.as<std::string>();
    if (!known.count(key)) Fail("{}: unknown key \"{}\"", origin, key);
  }
}

}  // namespace vlaf
