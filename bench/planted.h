// The tabletop benchmark's planted slices, for the benchmarks that score against them.
#pragma once

#include <cstdint>
#include <map>
#include <set>
#include <string>

#include <nlohmann/json.hpp>

#include "store/store.h"

namespace vlaf::bench {

// Episode ids by planted slice: each episode under its metadata's "slice" ("clean", "spurious",
// "unsafe"), and the concept's episodes (metadata "concept": true) under "concept" as well.
// Episodes without tabletop metadata (another dataset of the store) are in none.
inline std::map<std::string, std::set<uint64_t>> PlantedSlices(const store::Store& store) {
  std::map<std::string, std::set<uint64_t>> planted;
  for (uint64_t e = 0; e < store.num_episodes(); ++e) {
    const nlohmann::json meta = nlohmann::json::parse(store.episode_metadata(e), nullptr, false);
    if (!meta.is_object() || !meta.contains("slice") || !meta["slice"].is_string()) continue;
    planted[meta["slice"].get<std::string>()].insert(e);
    if (meta.value("concept", false)) planted["concept"].insert(e);
  }
  return planted;
}

}  // namespace vlaf::bench
