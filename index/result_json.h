// The index stage's results as JSON: one form for `vlaf index` and for the files the splits
// stage writes (docs/splits.md), and the episode-id files both read.
#pragma once

#include <cstdint>
#include <filesystem>
#include <vector>

#include <nlohmann/json.hpp>

#include "index/boundary_set.h"
#include "index/index.h"
#include "index/mismatch_pairs.h"
#include "store/store.h"

namespace vlaf::index {

// {"episode", "partner", "channel", "visual", "instruction", "trajectory"}
nlohmann::json ToJson(const BoundaryMember& m);
// {"visual_min", "instruction_min", "trajectory_max"}
nlohmann::json ThresholdsJson(const BoundarySet& b);
// {"forget", "retain", "instruction", "visual", "trajectory", "combined", "reason"}
nlohmann::json ToJson(const MismatchPair& p);
// {"forget", "copy", "why"}
nlohmann::json ToJson(const Duplicate& d);

// The episode ids listed in `file` (a JSON array), ascending and without repeats. Throws Error
// naming the file when it cannot be read, is not an array, or lists an id `store` lacks.
std::vector<uint64_t> ReadEpisodeIdFile(const std::filesystem::path& file, const store::Store& store);

}  // namespace vlaf::index
