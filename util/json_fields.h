// A report's JSON schema, defined once. A struct T opts in with a free function found by ADL,
//
//   template <typename Visit> void Fields(T& t, Visit&& visit) { visit("key", t.member); ... }
//
// calling visit once per member; ToJson writes T by that walk and FromJson reads it by the same
// walk, so a report's writer and its reader cannot drift apart. A member may be a number, a
// string, a bool, a named enum (util/enum_names.h, written by name), a nested visited struct, a
// std::optional of any of these (its key left out when unset, and unset when missing or null), a
// std::vector of any of these, a std::map from strings to any of these (an object), or
// nlohmann::json (an open object, copied as is). Fields may read a member and then visit the
// rest by what it said: FromJson visits in order, so a tag visited first is read first.
#pragma once

#include <nlohmann/json.hpp>

#include <map>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include "util/enum_names.h"
#include "util/error.h"
#include "util/json_field.h"

namespace vlaf {

namespace json_fields_detail {
struct AnyMember {
  template <typename M>
  void operator()(const char*, M&) const {}
};
template <typename T>
struct IsOptional : std::false_type {};
template <typename T>
struct IsOptional<std::optional<T>> : std::true_type {};
template <typename T>
struct IsVector : std::false_type {};
template <typename T>
struct IsVector<std::vector<T>> : std::true_type {};
template <typename T>
struct IsStringMap : std::false_type {};
template <typename T>
struct IsStringMap<std::map<std::string, T>> : std::true_type {};
}  // namespace json_fields_detail

template <typename T>
concept Visited = requires(T& t) {
  Fields(t, json_fields_detail::AnyMember{});
};

template <Visited T>
nlohmann::json ToJson(const T& t);
template <Visited T>
void FromJson(const nlohmann::json& j, const std::string& origin, T* t);

namespace json_fields_detail {

template <typename M>
nlohmann::json Write(const M& m) {
  if constexpr (Visited<M>) {
    return ToJson(m);
  } else if constexpr (NamedEnum<M>) {
    return NameOf(m);
  } else if constexpr (IsOptional<M>::value) {
    return m ? Write(*m) : nlohmann::json(nullptr);
  } else if constexpr (IsVector<M>::value && !std::is_same_v<M, std::vector<bool>>) {
    nlohmann::json a = nlohmann::json::array();
    for (const auto& e : m) a.push_back(Write(e));
    return a;
  } else if constexpr (IsStringMap<M>::value) {
    nlohmann::json o = nlohmann::json::object();
    for (const auto& [k, v] : m) o[k] = Write(v);
    return o;
  } else {
    return nlohmann::json(m);
  }
}

template <typename M>
void Read(const nlohmann::json& j, const std::string& origin, M* m) {
  if constexpr (Visited<M>) {
    FromJson(j, origin, m);
  } else if constexpr (NamedEnum<M>) {
    if (!j.is_string()) Fail("{}: expected a name, got {}", origin, j.dump());
    try {
      *m = FromName<M>(j.get<std::string>());
    } catch (const Error& e) {
      Fail("{}: {}", origin, e.what());
    }
  } else if constexpr (IsOptional<M>::value) {
    if (j.is_null()) {
      m->reset();
    } else {
      typename M::value_type v{};
      Read(j, origin, &v);
      *m = std::move(v);
    }
  } else if constexpr (IsVector<M>::value && !std::is_same_v<M, std::vector<bool>>) {
    if (!j.is_array()) Fail("{}: expected an array, got {}", origin, j.type_name());
    m->assign(j.size(), typename M::value_type{});
    for (size_t i = 0; i < j.size(); ++i) Read(j[i], origin + "[" + std::to_string(i) + "]", &(*m)[i]);
  } else if constexpr (IsStringMap<M>::value) {
    if (!j.is_object()) Fail("{}: expected an object, got {}", origin, j.type_name());
    m->clear();
    for (const auto& [k, v] : j.items()) Read(v, origin + ": " + k, &(*m)[k]);
  } else if constexpr (std::is_same_v<M, nlohmann::json>) {
    *m = j;
  } else {
    try {
      *m = j.get<M>();
    } catch (const nlohmann::json::exception& e) {
      Fail("{}: wrong type ({}): {}", origin, j.type_name(), e.what());
    }
  }
}

}  // namespace json_fields_detail

// One member's JSON value, as ToJson writes it (for a writer that walks its own fields).
template <typename M>
nlohmann::json JsonValue(const M& m) {
  return json_fields_detail::Write(m);
}

// t as a JSON object, one key per visited member.
template <Visited T>
nlohmann::json ToJson(const T& t) {
  nlohmann::json j = nlohmann::json::object();
  Fields(const_cast<T&>(t), [&](const char* key, const auto& m) {
    if constexpr (json_fields_detail::IsOptional<std::decay_t<decltype(m)>>::value) {
      if (!m) return;
    }
    j[key] = json_fields_detail::Write(m);
  });
  return j;
}

// Reads every visited member of *t from the object j. Throws Error "<origin>: <key>: ..." naming
// the first member that is missing (a std::optional member may be) or of the wrong type.
template <Visited T>
void FromJson(const nlohmann::json& j, const std::string& origin, T* t) {
  if (!j.is_object()) Fail("{}: expected an object, got {}", origin, j.type_name());
  Fields(*t, [&](const char* key, auto& m) {
    auto it = j.find(key);
    if constexpr (json_fields_detail::IsOptional<std::decay_t<decltype(m)>>::value) {
      if (it == j.end()) return m.reset();
    }
    if (it == j.end()) Fail("{}: missing \"{}\"", origin, key);
    json_fields_detail::Read(*it, origin + ": " + key, &m);
  });
}

// The T that the JSON file `path` holds. Throws Error naming the file, and the member, when it
// cannot be read, is not JSON or does not fit T.
template <Visited T>
T ReadJsonFileAs(const std::filesystem::path& path) {
  T t{};
  FromJson(ReadJsonFile(path), path.string(), &t);
  return t;
}

}  // namespace vlaf
