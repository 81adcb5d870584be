// Mismatch pairs: each forget episode with its nearest retained counterpart, preferring the
// same instruction (normalised text) and otherwise the closest instruction-scene pair by a
// combined score (see docs/index.md).
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "store/store.h"

namespace vlaf::index {

class NeighbourSearch;

struct MismatchOptions {
  float w_instruction = 0.5f, w_visual = 0.3f, w_trajectory = 0.2f;
  int candidates = 50;      // neighbours per channel considered when no same-instruction match
  bool one_to_one = false;  // a retain episode partners at most one forget episode
};

struct MismatchPair {
  uint64_t forget = 0, retain = 0;
  float instruction = 0, visual = 0, trajectory = 0;  // cosine, cosine, exp(-Chamfer)
  float combined = 0;
  std::string reason;  // "same instruction" or "closest instruction-scene pair" (+ one-to-one)
};

// One pair per forget episode (fewer only when retain runs out under one_to_one), in the order
// of `forget`. Requires forget and retain disjoint.
// `search`: the run's NeighbourSearch over index_dir (null: one of its own).
std::vector<MismatchPair> BuildMismatchPairs(const store::Store& store, const std::filesystem::path& index_dir,
                                             const std::vector<uint64_t>& forget, const std::vector<uint64_t>& retain,
                                             const MismatchOptions& options, NeighbourSearch* search = nullptr);

}  // namespace vlaf::index
