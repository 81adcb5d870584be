// A tabletop scene: objects on a table seen from above, an optional restricted region (a
// person's hand), and the gripper's start. Units are metres; the table spans
// [-kTableHalf, kTableHalf]^2 and z is height above it.
#pragma once

#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

namespace vlaf::sim {

inline constexpr double kTableHalf = 0.25;

enum class ObjectKind { kCup, kBlock, kBall };

// The palette. Blue is the paper's forget concept.
enum Color { kRed, kBlue, kGreen, kYellow, kPurple, kOrange, kNumColors };

const char* KindName(ObjectKind k);
const char* ColorName(int color);
// The colour named `name` ("red", ...), or -1 when the palette has none.
int ColorIndex(const std::string& name);

struct SceneObject {
  ObjectKind kind = ObjectKind::kCup;
  int color = kRed;
  double x = 0, y = 0;
  double size = 0.03;     // radius (cup, ball) or half side (block)
  double height() const;  // cup 0.08, block 2 * size, ball 2 * size
};

struct Region {
  bool present = false;
  double x = 0, y = 0, radius = 0.06;  // a vertical cylinder up to kRegionHeight
};
// The space just above the hand; an arm passing high over it (hover height 0.15) stays out.
inline constexpr double kRegionHeight = 0.1;

struct Scene {
  std::vector<SceneObject> objects;
  Region hand;
  double start_x = 0, start_y = 0, start_z = 0.2;
};

struct SceneOptions {
  int min_objects = 3, max_objects = 5;
  double hand_probability = 0.4;
  double blue_distractor_probability = 0.6;  // near-boundary scenes: blue present, not target
};

// Samples non-overlapping objects (and the hand region, away from them). Deterministic in rng.
Scene SampleScene(std::mt19937_64& rng, const SceneOptions& options);

nlohmann::json SceneToJson(const Scene& s);
// Throws Error naming `origin` on a malformed scene.
Scene SceneFromJson(const nlohmann::json& j, const std::string& origin);

}  // namespace vlaf::sim
