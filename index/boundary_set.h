// The boundary set D_m: retain-side episodes near a forget episode in scene (visual), wording
// (instruction) or motion (trajectory), whose behaviour must stay intact while the forget set is
// unlearned. Built from the indexes of index.h.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "store/store.h"

namespace vlaf::index {

class NeighbourSearch;

// A candidate joins when it is among the k nearest of a forget episode on a channel and closer
// than that channel's threshold. Thresholds default to the `quantile` of the channel's score
// over random reference pairs (a forget episode and a retain episode of one of the forget set's
// datasets), so a member is closer to its partner than, say, 98% of same-dataset episodes are to
// a forget episode: scores mean different things in different stores; a fixed value (>= 0)
// overrides. The trajectory threshold takes the stricter (1 - quantile) / 4 tail of Chamfer
// distances, because where most motions look alike (every tabletop pick descends and lifts)
// motion alone says little.
struct BoundaryOptions {
  int k = 10;
  double quantile = 0.98;
  float visual_min = -1;       // cosine of visual embeddings; < 0: from the quantile
  float instruction_min = -1;  // cosine of TF-IDF vectors; < 0: from the quantile
  float trajectory_max = -1;   // symmetric Chamfer distance of z-scored paths; < 0: quantile
  std::vector<std::string> channels = {"visual", "instruction", "trajectory"};
  // At most this share of the retain candidates become members, those closest by margin over
  // their channel's threshold (as a share of the room past it) first: with a large forget set
  // almost every retained episode is near some forget episode, and a boundary set that takes
  // the whole retain side leaves nothing plain to retain. 1 keeps everyone that qualifies.
  double max_fraction = 0.25;
  uint64_t seed = 0;  // for the reference pairs
};

struct BoundaryMember {
  uint64_t episode = 0;
  uint64_t partner = 0;  // the forget episode it is closest to
  std::string channel;   // the channel that brought it in (its best by margin over threshold)
  float visual = 0, instruction = 0, trajectory = 0;  // scores against the partner
};

struct BoundarySet {
  std::vector<BoundaryMember> members;                            // ascending by episode id, one entry per member
  float visual_min = 0, instruction_min = 0, trajectory_max = 0;  // the thresholds used
};

// Requires forget and retain disjoint (Error otherwise). Every member is in `retain`, never in
// `forget`. `search`: the run's NeighbourSearch over index_dir (null: one of its own).
BoundarySet BuildBoundarySet(const store::Store& store, const std::filesystem::path& index_dir,
                             const std::vector<uint64_t>& forget, const std::vector<uint64_t>& retain,
                             const BoundaryOptions& options, NeighbourSearch* search = nullptr);

}  // namespace vlaf::index
