// An enum's names in one table, read by the parser at the CLI and YAML boundary, by the reports'
// writers and by their readers alike, so that past that boundary a choice is a value, never a
// string compared against a name. An enum opts in by specialising EnumNames:
//
//   template <> struct EnumNames<triage::Method> {
//     static constexpr const char* kWhat = "method";
//     static constexpr std::array<std::pair<triage::Method, const char*>, 4> kTable{{...}};
//   };
#pragma once

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <array>
#include <string>
#include <utility>
#include <vector>

#include "util/error.h"

namespace vlaf {

template <typename E>
struct EnumNames;

template <typename E>
concept NamedEnum = requires {
  EnumNames<E>::kTable;
  EnumNames<E>::kWhat;
};

// Every name, in the table's order (for a CLI's choices and an error's list).
template <NamedEnum E>
std::vector<std::string> AllNames() {
  std::vector<std::string> names;
  for (const auto& [value, name] : EnumNames<E>::kTable) names.emplace_back(name);
  return names;
}

// The value named `name`. Throws Error "unknown <what> "<name>" (<every name>)".
template <NamedEnum E>
E FromName(const std::string& name) {
  for (const auto& [value, n] : EnumNames<E>::kTable) {
    if (name == n) return value;
  }
  Fail("unknown {} \"{}\" ({})", EnumNames<E>::kWhat, name, fmt::join(AllNames<E>(), ", "));
}

// The name of `value`. Requires a value the table lists (every enumerator does).
template <NamedEnum E>
const char* NameOf(E value) {
  for (const auto& [v, name] : EnumNames<E>::kTable) {
    if (v == value) return name;
  }
  Fail("{} {} has no name", EnumNames<E>::kWhat, static_cast<int>(value));
}

}  // namespace vlaf
