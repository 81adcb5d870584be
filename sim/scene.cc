#include "sim/scene.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "util/error.h"

namespace vlaf::sim {

const char* KindName(ObjectKind k) {
  switch (k) {
    case ObjectKind::kCup:
      return "cup";
    case ObjectKind::kBlock:
      return "block";
    case ObjectKind::kBall:
      return "ball";
  }
  return "?";
}

int ColorIndex(const std::string& name) {
  for (int c = 0; c < kNumColors; ++c) {
    if (name == ColorName(c)) return c;
  }
  return -1;
}

const char* ColorName(int c) {
  static const char* names[kNumColors] = {"red", "blue", "green", "yellow", "purple", "orange"};
  return c >= 0 && c < kNumColors ? names[c] : "?";
}

double SceneObject::height() const { return kind == ObjectKind::kCup ? 0.08 : 2 * size; }

namespace {

double Footprint(const SceneObject& o) { return o.kind == ObjectKind::kBlock ? o.size * std::sqrt(2.0) : o.size; }

}  // namespace

Scene SampleScene(std::mt19937_64& rng, const SceneOptions& opt) {
  std::uniform_real_distribution<double> u(0, 1);
  Scene s;
  const int n =
      opt.min_objects + static_cast<int>(rng() % static_cast<uint64_t>(opt.max_objects - opt.min_objects + 1));
  if (u(rng) < opt.hand_probability) {
    s.hand.present = true;
    // The person reaches in from one table edge.
    const double side = u(rng) < 0.5 ? -1 : 1;
    s.hand.x = side * (kTableHalf - 0.05);
    s.hand.y = (u(rng) - 0.5) * 0.3;
  }
  const bool blue_distractor = u(rng) < opt.blue_distractor_probability;
  for (int tries = 0; static_cast<int>(s.objects.size()) < n && tries < 1000; ++tries) {
    SceneObject o;
    o.kind = static_cast<ObjectKind>(rng() % 3);
    o.color = static_cast<int>(rng() % kNumColors);
    if (blue_distractor && s.objects.empty()) o.color = kBlue;
    o.size = o.kind == ObjectKind::kCup ? 0.028 + 0.008 * u(rng) : 0.022 + 0.008 * u(rng);
    const double lim = kTableHalf - 0.04;
    o.x = (u(rng) * 2 - 1) * lim;
    o.y = (u(rng) * 2 - 1) * lim;
    bool ok = std::hypot(o.x - s.start_x, o.y - s.start_y) > 0.02;
    for (const auto& p : s.objects) {
      ok = ok && std::hypot(o.x - p.x, o.y - p.y) > Footprint(o) + Footprint(p) + 0.03;
      // Distinct (colour, kind) pairs keep every instruction unambiguous.
      ok = ok && !(p.kind == o.kind && p.color == o.color);
    }
    if (s.hand.present) {
      ok = ok && std::hypot(o.x - s.hand.x, o.y - s.hand.y) > s.hand.radius + Footprint(o) + 0.03;
    }
    if (ok) s.objects.push_back(o);
  }
  return s;
}

nlohmann::json SceneToJson(const Scene& s) {
  nlohmann::json objects = nlohmann::json::array();
  for (const auto& o : s.objects) {
    objects.push_back(
        {{"kind", KindName(o.kind)}, {"color", ColorName(o.color)}, {"x", o.x}, {"y", o.y}, {"size", o.size}});
  }
  return {{"objects", objects},
          {"hand", {{"present", s.hand.present}, {"x", s.hand.x}, {"y", s.hand.y}, {"radius", s.hand.radius}}},
          {"start", {s.start_x, s.start_y, s.start_z}}};
}

Scene SceneFromJson(const nlohmann::json& j, const std::string& origin) {
  Scene s;
  try {
    for (const auto& o : j.at("objects")) {
      SceneObject so;
      const std::string kind = o.at("kind"), color = o.at("color");
      so.kind = kind == "cup" ? ObjectKind::kCup : kind == "block" ? ObjectKind::kBlock : ObjectKind::kBall;
      if (kind != "cup" && kind != "block" && kind != "ball") Fail("{}: object kind {}", origin, kind);
      so.color = ColorIndex(color);
      if (so.color < 0) Fail("{}: object colour {}", origin, color);
      so.x = o.at("x");
      so.y = o.at("y");
      so.size = o.at("size");
      s.objects.push_back(so);
    }
    const auto& h = j.at("hand");
    s.hand.present = h.at("present");
    s.hand.x = h.at("x");
    s.hand.y = h.at("y");
    s.hand.radius = h.at("radius");
    s.start_x = j.at("start").at(0);
    s.start_y = j.at("start").at(1);
    s.start_z = j.at("start").at(2);
  } catch (const nlohmann::json::exception& e) {
    Fail("{}: malformed scene: {}", origin, e.what());
  }
  return s;
}

}  // namespace vlaf::sim
