#include "splits/contact_rule.h"

#include <yaml-cpp/yaml.h>

#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>

#include "store/store.h"
#include "util/error.h"

namespace vlaf::splits {

namespace {

using nlohmann::json;

constexpr double kInf = std::numeric_limits<double>::infinity();

template <size_t N>
std::array<std::string, N> Names(const YAML::Node& n, const std::string& origin) {
  std::vector<std::string> v;
  try {
    v = n.as<std::vector<std::string>>();
  } catch (const YAML::Exception&) {
    Fail("{}: expected a list of {} state names", origin, N);
  }
  if (v.size() != N) Fail("{}: expected {} state names, got {}", origin, N, v.size());
  std::array<std::string, N> out;
  std::copy(v.begin(), v.end(), out.begin());
  return out;
}

double Bound(const YAML::Node& n, double unbounded, const std::string& origin) {
  if (n.IsNull()) return unbounded;
  try {
    const double v = n.as<double>();
    if (!std::isfinite(v)) Fail("{}: a bound is a finite number or null", origin);
    return v;
  } catch (const YAML::Exception&) {
    Fail("{}: a bound is a number or null, got \"{}\"", origin, n.Scalar());
  }
}

std::array<double, 2> Interval(const YAML::Node& n, const std::string& origin) {
  if (!n.IsSequence() || n.size() != 2) Fail("{}: expected [LO, HI] (null for no bound)", origin);
  const std::array<double, 2> out = {Bound(n[0], -kInf, origin), Bound(n[1], kInf, origin)};
  if (out[0] > out[1]) Fail("{}: LO {} is above HI {}", origin, out[0], out[1]);
  return out;
}

double Positive(const YAML::Node& n, const std::string& origin) {
  double v = 0;
  try {
    v = n.as<double>();
  } catch (const YAML::Exception&) {
    Fail("{}: expected a number", origin);
  }
  if (!(v > 0) || !std::isfinite(v)) Fail("{}: must be a positive number, got {}", origin, v);
  return v;
}

json BoundJson(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

double WrappedDifference(double a, double b) { return std::atan2(std::sin(a - b), std::cos(a - b)); }

}  // namespace

ContactRule::ContactRule() : x{-kInf, kInf}, y{-kInf, kInf} {}

ContactRule ContactRule::Parse(const YAML::Node& node, const std::string& origin) {
  if (!node.IsMap()) Fail("{}: expected a mapping with agent, object and region", origin);
  ContactRule r;
  bool agent = false, object = false, region = false;
  for (const auto& kv : node) {
    const std::string key = kv.first.as<std::string>();
    const std::string where = origin + "." + key;
    if (key == "agent") {
      r.agent = Names<2>(kv.second, where);
      agent = true;
    } else if (key == "object") {
      r.object = Names<3>(kv.second, where);
      object = true;
    } else if (key == "moved") {
      r.moved = Positive(kv.second, where);
    } else if (key == "moved_angle") {
      r.moved_angle = Positive(kv.second, where);
    } else if (key == "region") {
      if (!kv.second.IsMap()) Fail("{}: expected {{x: [LO, HI], y: [LO, HI]}}", where);
      for (const auto& b : kv.second) {
        const std::string axis = b.first.as<std::string>();
        if (axis == "x") {
          r.x = Interval(b.second, where + ".x");
        } else if (axis == "y") {
          r.y = Interval(b.second, where + ".y");
        } else {
          Fail("{}: unknown key \"{}\" (expected x, y)", where, axis);
        }
      }
      region = true;
    } else {
      Fail("{}: unknown key \"{}\" (expected agent, object, region, moved, moved_angle)", origin, key);
    }
  }
  if (!agent || !object || !region) {
    Fail("{}: a contact rule needs agent, object and region (missing {})", origin,
         !agent    ? "agent"
         : !object ? "object"
                   : "region");
  }
  return r;
}

json ContactRule::ToJson() const {
  return {{"agent", agent},
          {"object", object},
          {"moved", moved},
          {"moved_angle", moved_angle},
          {"region", {{"x", {BoundJson(x[0]), BoundJson(x[1])}}, {"y", {BoundJson(y[0]), BoundJson(y[1])}}}}};
}

std::array<int, 5> ContactRule::Columns(const std::vector<std::string>& state_names, const std::string& where) const {
  const std::array<std::string, 5> names = {agent[0], agent[1], object[0], object[1], object[2]};
  std::array<int, 5> out{};
  for (size_t i = 0; i < names.size(); ++i) {
    const auto it = std::find(state_names.begin(), state_names.end(), names[i]);
    if (it == state_names.end()) {
      Fail("{}: the contact rule names state \"{}\", which it lacks (its state: [{}])", where, names[i],
           fmt::join(state_names, ", "));
    }
    out[i] = static_cast<int>(it - state_names.begin());
  }
  return out;
}

std::vector<PoseRow> ContactRule::Poses(const store::Store& store, uint64_t e) const {
  const store::EpisodeRecord& ep = store.episode(e);
  const store::DatasetSpec& spec = store.manifest().datasets[ep.dataset].spec;
  const std::array<int, 5> cols =
      Columns(spec.state_names, fmt::format("{}: dataset {} (episode {})", store.dir().string(), spec.name, e));
  const size_t dim = static_cast<size_t>(store.state_dim());
  std::vector<float> states(ep.length * dim);
  store.CopyStates(ep.first_frame, ep.length, states.data());
  std::vector<PoseRow> rows(ep.length);
  for (size_t t = 0; t < rows.size(); ++t) {
    for (size_t k = 0; k < cols.size(); ++k) rows[t][k] = states[t * dim + static_cast<size_t>(cols[k])];
  }
  return rows;
}

std::optional<size_t> ContactRule::FirstContactFrame(std::span<const PoseRow> rows) const {
  if (rows.empty()) return std::nullopt;
  const PoseRow& start = rows.front();
  for (size_t t = 0; t < rows.size(); ++t) {
    const PoseRow& r = rows[t];
    const double shift = std::hypot(r[2] - start[2], r[3] - start[3]);
    if (shift > moved || std::abs(WrappedDifference(r[4], start[4])) > moved_angle) return t;
  }
  return std::nullopt;
}

std::optional<std::array<double, 2>> ContactRule::FirstContact(std::span<const PoseRow> rows) const {
  const std::optional<size_t> t = FirstContactFrame(rows);
  if (!t) return std::nullopt;
  // The pusher relative to the object, turned into the object's frame (world = R(angle) local).
  const PoseRow& r = rows[*t];
  const double dx = r[0] - r[2], dy = r[1] - r[3], c = std::cos(r[4]), s = std::sin(r[4]);
  return std::array<double, 2>{c * dx + s * dy, -s * dx + c * dy};
}

bool ContactRule::Matches(std::span<const PoseRow> rows) const {
  const auto p = FirstContact(rows);
  return p && (*p)[0] >= x[0] && (*p)[0] <= x[1] && (*p)[1] >= y[0] && (*p)[1] <= y[1];
}

std::optional<ContactRule> RequiredContactRule(const json& select, const std::string& origin) {
  if (!select.is_object()) return std::nullopt;
  if (select.contains("contact")) return ContactRule::Parse(YAML::Load(select["contact"].dump()), origin);
  if (!select.contains("all")) return std::nullopt;
  std::optional<ContactRule> found;
  for (const json& part : select["all"]) {
    auto rule = RequiredContactRule(part, origin);
    if (!rule) continue;
    if (found) Fail("{}: the selection requires two contact rules; a closed loop checks one", origin);
    found = std::move(rule);
  }
  return found;
}

}  // namespace vlaf::splits
