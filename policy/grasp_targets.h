// The privileged localisation labels of the tabletop benchmark: for each episode, the table
// position of the object its demonstration grasps, read from the episode metadata (`scene`,
// `grasped`) that `vlaf synth tabletop` writes and `vlaf ingest rlds` keeps. Training's auxiliary
// localisation loss (PolicyConfig::locate_loss) uses them; evaluation never does.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <vector>

#include "store/store.h"

namespace vlaf::policy {

// Position (x, y) / kTableHalf, so in [-1, 1] on the table.
using GraspTarget = std::array<float, 2>;

// The episodes of `episodes` that carry tabletop metadata, by episode id; the others are left
// out (a bridge or PushT episode has no such label). Throws Error naming the store and episode
// when the metadata has a scene but is malformed.
std::map<uint64_t, GraspTarget> GraspTargets(const store::Store& store, const std::vector<uint64_t>& episodes);

}  // namespace vlaf::policy
