// A contact rule: which side of an object a pusher touches first, read from recorded state.
//
// A pushing demonstration's strategy shows in where the pusher (the agent) is, in the object's
// own frame, when the object first moves: on PushT, which face of the T it pushes first. The
// rule names the state columns that hold the pusher's position and the object's pose, the motion
// that counts as the first contact, and a box in the object's frame. It is both a selector leaf
// (`contact:` in a request, docs/splits.md) and what a closed loop checks on its own rollouts to
// count how often a policy still uses the strategy (`vlaf eval`, the unlearner's PushT checks).
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <span>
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

// One frame as a contact rule reads it: the pusher's x, y and the object's x, y, angle (radians).
using PoseRow = std::array<double, 5>;

struct ContactRule {
  std::array<std::string, 2> agent;   // state names of the pusher's x, y
  std::array<std::string, 3> object;  // state names of the object's x, y, angle (radians)
  // The first contact is the first frame whose object position is more than `moved` (state
  // units) from frame 0's, or whose angle differs from frame 0's by more than `moved_angle`.
  double moved = 1.0, moved_angle = 0.02;
  // The box, in the object's frame (x along the object's own x axis), that the pusher's position
  // at the first contact must fall in. Bounds may be infinite (null in YAML and JSON).
  std::array<double, 2> x, y;

  ContactRule();

  // Parses `node`: {agent: [X, Y], object: [X, Y, ANGLE], region: {x: [LO, HI], y: [LO, HI]},
  // moved: D, moved_angle: A}. Throws Error naming `origin` and the key on an unknown key, a
  // list of the wrong length, a bound that is not a number or null, LO > HI, or a threshold <= 0.
  static ContactRule Parse(const YAML::Node& node, const std::string& origin);

  // The rule as written, with defaults filled in (infinite bounds as null).
  nlohmann::json ToJson() const;

  // The columns of agent x, y and object x, y, angle among `state_names`. Throws Error naming
  // `where` (the dataset), the name it lacks and the names it has.
  std::array<int, 5> Columns(const std::vector<std::string>& state_names, const std::string& where) const;

  // Episode `e`'s frames of `store` as pose rows, by Columns of its dataset's state names.
  // Throws Error naming the store, dataset and episode when the dataset lacks a named state.
  std::vector<PoseRow> Poses(const store::Store& store, uint64_t e) const;

  // The index of the first contact's frame in `rows`, or nullopt when the object never moves.
  std::optional<size_t> FirstContactFrame(std::span<const PoseRow> rows) const;

  // The pusher's position in the object's frame at the first contact, or nullopt when the
  // object never moves in `rows`.
  std::optional<std::array<double, 2>> FirstContact(std::span<const PoseRow> rows) const;

  // Whether the first contact in `rows` lies in the box (false when the object never moves).
  bool Matches(std::span<const PoseRow> rows) const;
};

// The contact rule of a selector, as splits.json records it (`request.select`): the one
// `contact` leaf that the selection requires, at the top or under `all`. nullopt when there is
// none, or it sits under `any` or `not` (a closed loop then cannot tell what counts). Throws
// Error naming `origin` when the rule recorded there does not parse.
std::optional<ContactRule> RequiredContactRule(const nlohmann::json& select, const std::string& origin);

}  // namespace vlaf::splits
