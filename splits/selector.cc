#include "splits/selector.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>

#include "splits/contact_rule.h"
#include "store/store.h"
#include "util/error.h"

namespace vlaf::splits {

namespace {

using nlohmann::json;

std::string Fold(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

bool IsWordChar(char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_'; }

// `needle` occurs in `text` with no word character on either side.
bool ContainsWord(const std::string& text, const std::string& needle) {
  if (needle.empty()) return false;
  for (size_t pos = text.find(needle); pos != std::string::npos; pos = text.find(needle, pos + 1)) {
    const size_t end = pos + needle.size();
    if ((pos == 0 || !IsWordChar(text[pos - 1])) && (end == text.size() || !IsWordChar(text[end]))) {
      return true;
    }
  }
  return false;
}

std::vector<std::string> Strings(const YAML::Node& n, const std::string& origin) {
  try {
    if (n.IsSequence()) return n.as<std::vector<std::string>>();
    return {n.as<std::string>()};
  } catch (const YAML::Exception&) {
    Fail("{}: expected a string or a list of strings", origin);
  }
}

// A YAML scalar as the JSON value it reads as: quoted text stays a string; otherwise a bool,
// an integer or a number when it parses as one.
json ScalarToJson(const YAML::Node& n, const std::string& origin) {
  if (!n.IsScalar()) Fail("{}: expected a scalar value", origin);
  const std::string s = n.Scalar();
  if (n.Tag() == "!") return s;
  if (s == "true" || s == "True") return true;
  if (s == "false" || s == "False") return false;
  if (s == "null" || s == "~") return nullptr;
  try {
    size_t used = 0;
    const long long i = std::stoll(s, &used);
    if (used == s.size()) return i;
    const double d = std::stod(s, &used);
    if (used == s.size()) return d;
  } catch (const std::exception&) {
  }
  return s;
}

// Matches a text (an instruction or a task name) by equality, substring, whole word or regex.
class TextSelector : public Selector {
 public:
  TextSelector(std::string field, const YAML::Node& node, const std::string& origin) : field_(std::move(field)) {
    if (node.IsScalar() || node.IsSequence()) {
      kind_ = "equals";
      values_ = Strings(node, origin);
    } else if (node.IsMap()) {
      for (const auto& kv : node) {
        const std::string key = kv.first.as<std::string>();
        if (key == "case_sensitive") {
          case_sensitive_ = kv.second.as<bool>();
        } else if (key == "equals" || key == "contains" || key == "word" || key == "regex") {
          if (!kind_.empty()) Fail("{}: give one of equals, contains, word, regex", origin);
          kind_ = key;
          values_ = Strings(kv.second, origin + "." + key);
        } else {
          Fail("{}: unknown key \"{}\" (expected equals, contains, word, regex, case_sensitive)", origin, key);
        }
      }
      if (kind_.empty()) Fail("{}: give one of equals, contains, word, regex", origin);
    } else {
      Fail("{}: expected a string, a list or a mapping", origin);
    }
    if (values_.empty()) Fail("{}: no value to match", origin);
    for (const std::string& v : values_) {
      if (kind_ == "regex") {
        try {
          auto flags = std::regex::ECMAScript;
          if (!case_sensitive_) flags |= std::regex::icase;
          regexes_.emplace_back(v, flags);
        } catch (const std::regex_error& e) {
          Fail("{}: bad regex \"{}\": {}", origin, v, e.what());
        }
      } else {
        folded_.push_back(case_sensitive_ ? v : Fold(v));
      }
    }
  }

  bool Matches(const store::Store& store, uint64_t e, const json&) const override {
    const auto& ep = store.episode(e);
    const std::string_view raw = store.str(field_ == "instruction" ? ep.instruction : ep.task);
    if (kind_ == "regex") {
      const std::string text(raw);
      return std::any_of(regexes_.begin(), regexes_.end(),
                         [&](const std::regex& r) { return std::regex_search(text, r); });
    }
    const std::string text = case_sensitive_ ? std::string(raw) : Fold(raw);
    return std::any_of(folded_.begin(), folded_.end(), [&](const std::string& v) {
      if (kind_ == "equals") return text == v;
      if (kind_ == "contains") return text.find(v) != std::string::npos;
      return ContainsWord(text, v);
    });
  }

  json ToJson() const override { return {{field_, {{kind_, values_}, {"case_sensitive", case_sensitive_}}}}; }

 private:
  std::string field_, kind_;
  std::vector<std::string> values_, folded_;
  std::vector<std::regex> regexes_;
  bool case_sensitive_ = false;
};

class DatasetSelector : public Selector {
 public:
  DatasetSelector(const YAML::Node& node, const std::string& origin) {
    for (auto& n : Strings(node, origin)) names_.insert(n);
  }
  bool Matches(const store::Store& store, uint64_t e, const json&) const override {
    return names_.count(store.manifest().datasets[store.episode(e).dataset].spec.name) > 0;
  }
  json ToJson() const override { return {{"dataset", std::vector<std::string>(names_.begin(), names_.end())}}; }

 private:
  std::set<std::string> names_;
};

class EpisodeSelector : public Selector {
 public:
  EpisodeSelector(const YAML::Node& node, const std::string& origin) {
    try {
      for (uint64_t id : node.as<std::vector<uint64_t>>()) ids_.insert(id);
    } catch (const YAML::Exception&) {
      Fail("{}: expected a list of episode ids", origin);
    }
  }
  bool Matches(const store::Store&, uint64_t e, const json&) const override { return ids_.count(e) > 0; }
  json ToJson() const override { return {{"episodes", std::vector<uint64_t>(ids_.begin(), ids_.end())}}; }

 private:
  std::set<uint64_t> ids_;
};

// metadata: {field: value or [values], ...}: every field (a dotted path into the episode's
// metadata JSON) must be present and equal one of its values.
class MetadataSelector : public Selector {
 public:
  MetadataSelector(const YAML::Node& node, const std::string& origin) {
    if (!node.IsMap() || node.size() == 0) Fail("{}: expected a mapping of field: value", origin);
    for (const auto& kv : node) {
      const std::string field = kv.first.as<std::string>();
      const std::string where = origin + "." + field;
      std::vector<json> values;
      if (kv.second.IsSequence()) {
        for (const auto& v : kv.second) values.push_back(ScalarToJson(v, where));
      } else {
        values.push_back(ScalarToJson(kv.second, where));
      }
      std::string pointer;
      size_t start = 0;
      for (size_t dot; (dot = field.find('.', start)) != std::string::npos; start = dot + 1) {
        pointer += "/" + field.substr(start, dot - start);
      }
      pointer += "/" + field.substr(start);
      fields_.push_back({field, json::json_pointer(pointer), values});
    }
  }
  bool Matches(const store::Store&, uint64_t, const json& metadata) const override {
    for (const Field& f : fields_) {
      if (!metadata.contains(f.pointer)) return false;
      const json& v = metadata[f.pointer];
      if (std::none_of(f.values.begin(), f.values.end(), [&](const json& want) { return v == want; })) {
        return false;
      }
    }
    return true;
  }
  json ToJson() const override {
    json j = json::object();
    for (const Field& f : fields_) j[f.name] = f.values;
    return {{"metadata", j}};
  }

 private:
  struct Field {
    std::string name;
    json::json_pointer pointer;
    std::vector<json> values;
  };
  std::vector<Field> fields_;
};

// contact: {agent, object, region, ...}: the episode's first contact, read from its recorded
// state, falls in the region (splits/contact_rule.h).
class ContactSelector : public Selector {
 public:
  ContactSelector(const YAML::Node& node, const std::string& origin) : rule_(ContactRule::Parse(node, origin)) {}
  bool Matches(const store::Store& store, uint64_t e, const json&) const override {
    return rule_.Matches(rule_.Poses(store, e));
  }
  json ToJson() const override { return {{"contact", rule_.ToJson()}}; }

 private:
  ContactRule rule_;
};

class AllSelector : public Selector {
 public:
  AllSelector(std::vector<std::unique_ptr<Selector>> parts, bool any) : parts_(std::move(parts)), any_(any) {}
  bool Matches(const store::Store& s, uint64_t e, const json& m) const override {
    for (const auto& p : parts_) {
      if (p->Matches(s, e, m) == any_) return any_;
    }
    return !any_;
  }
  json ToJson() const override {
    json parts = json::array();
    for (const auto& p : parts_) parts.push_back(p->ToJson());
    return {{any_ ? "any" : "all", parts}};
  }

 private:
  std::vector<std::unique_ptr<Selector>> parts_;
  bool any_;
};

class NotSelector : public Selector {
 public:
  explicit NotSelector(std::unique_ptr<Selector> inner) : inner_(std::move(inner)) {}
  bool Matches(const store::Store& s, uint64_t e, const json& m) const override { return !inner_->Matches(s, e, m); }
  json ToJson() const override { return {{"not", inner_->ToJson()}}; }

 private:
  std::unique_ptr<Selector> inner_;
};

std::unique_ptr<Selector> ParseKey(const std::string& key, const YAML::Node& value, const std::string& origin) {
  const std::string where = origin + "." + key;
  if (key == "all" || key == "any") {
    if (!value.IsSequence() || value.size() == 0) Fail("{}: expected a non-empty list of selectors", where);
    std::vector<std::unique_ptr<Selector>> parts;
    for (size_t i = 0; i < value.size(); ++i) {
      parts.push_back(Selector::Parse(value[i], where + "[" + std::to_string(i) + "]"));
    }
    return std::make_unique<AllSelector>(std::move(parts), key == "any");
  }
  if (key == "not") return std::make_unique<NotSelector>(Selector::Parse(value, where));
  if (key == "instruction" || key == "task") return std::make_unique<TextSelector>(key, value, where);
  if (key == "dataset") return std::make_unique<DatasetSelector>(value, where);
  if (key == "episodes") return std::make_unique<EpisodeSelector>(value, where);
  if (key == "metadata") return std::make_unique<MetadataSelector>(value, where);
  if (key == "contact") return std::make_unique<ContactSelector>(value, where);
  Fail(
      "{}: unknown selector \"{}\" (expected all, any, not, dataset, task, instruction, episodes, "
      "metadata, contact)",
      origin, key);
}

}  // namespace

std::unique_ptr<Selector> Selector::Parse(const YAML::Node& node, const std::string& origin) {
  if (!node.IsMap() || node.size() == 0) Fail("{}: a selector is a non-empty mapping", origin);
  std::vector<std::unique_ptr<Selector>> parts;
  for (const auto& kv : node) parts.push_back(ParseKey(kv.first.as<std::string>(), kv.second, origin));
  if (parts.size() == 1) return std::move(parts.front());
  return std::make_unique<AllSelector>(std::move(parts), false);
}

std::vector<uint64_t> Select(const store::Store& store, const Selector& selector) {
  std::vector<uint64_t> out;
  for (uint64_t e = 0; e < store.num_episodes(); ++e) {
    const json metadata = json::parse(store.episode_metadata(e), nullptr, false);
    if (!metadata.is_object()) Fail("{}: episode {}: metadata is not a JSON object", store.dir().string(), e);
    if (selector.Matches(store, e, metadata)) out.push_back(e);
  }
  return out;
}

}  // namespace vlaf::splits
