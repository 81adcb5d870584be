// Reading one key of a JSON object with the context an error message needs.
#pragma once

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "util/error.h"

namespace vlaf {

// j[key] as T. Throws Error "<origin>: missing "key"" or "<origin>: "key" has the wrong type".
template <typename T>
T JsonField(const nlohmann::json& j, const char* key, const std::string& origin) {
  auto it = j.find(key);
  if (it == j.end()) Fail("{}: missing \"{}\"", origin, key);
  try {
    return it->get<T>();
  } catch (const nlohmann::json::exception& e) {
    Fail("{}: \"{}\" has the wrong type: {}", origin, key, e.what());
  }
}

// The JSON document in `path`. Throws Error "<path>: cannot open" or "<path>: not valid JSON".
inline nlohmann::json ReadJsonFile(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) Fail("{}: cannot open", path.string());
  nlohmann::json j = nlohmann::json::parse(in, nullptr, false);
  if (j.is_discarded()) Fail("{}: not valid JSON", path.string());
  return j;
}

}  // namespace vlaf
