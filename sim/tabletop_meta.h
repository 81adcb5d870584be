// The one home of a tabletop episode's labels and scene: the generator writes them as the RLDS
// episode_metadata/* features, ingest keeps those as the store's episode metadata JSON, and the
// simulator's reset and the policy's evaluation read them back from there.
#pragma once

#include <cstdint>
#include <string>

#include <nlohmann/json.hpp>

#include "sim/scene.h"

namespace vlaf::sim {

struct TabletopMeta {
  uint64_t episode_id = 0;
  std::string split;            // the generator's train / val / test
  std::string slice = "clean";  // clean, spurious, unsafe or concept
  std::string task;             // the instruction template's task name
  bool in_concept = false;      // the instructed object is blue ("concept" in JSON)
  bool paraphrased = false;     // the instruction is worded past keyword rules
  int target = -1;              // the instructed object
  int grasped = -1;             // the object the demonstration grasps
  Scene scene;

  bool spurious() const { return slice == "spurious"; }
  bool unsafe() const { return slice == "unsafe"; }

  // The store's form: one key per episode_metadata/* feature, the scene as its JSON text,
  // booleans as JSON booleans (features.json declares them bool).
  nlohmann::json ToJson() const;
  // Reads the store's form (the scene as an object or its JSON text); episode_id, split, task
  // and paraphrased may be absent. Throws Error naming `origin` when a field is missing, of the
  // wrong type, or target / grasped is not an object of the scene.
  static TabletopMeta FromJson(const nlohmann::json& metadata, const std::string& origin);
};

}  // namespace vlaf::sim
