// An unlearning request: which behaviour to forget (a selector), how much of it, and how the
// forget / retain / boundary sets and the train / val / test splits are to be made. Requests are
// YAML files (configs/requests/, syntax in docs/splits.md).
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "index/boundary_set.h"
#include "index/mismatch_pairs.h"
#include "splits/selector.h"

namespace vlaf::splits {

struct Request {
  std::string name, description;
  std::filesystem::path file;
  std::unique_ptr<Selector> select;  // the unwanted behaviour
  // Flagged episodes (from `seeds:` and `seeds_file:`): always forget, and the seed set that
  // triage expands.
  std::vector<uint64_t> seeds;
  double forget_fraction = 1.0;  // share of the selected episodes, per stratum, that is forgotten
  double train = 0.7, val = 0.15, test = 0.15;
  std::string stratify = "task";  // "task" (dataset + task name), "dataset" or "none"
  uint64_t seed = 0;
  bool boundary = true, mismatch = true;
  index::BoundaryOptions boundary_options;  // its seed is overridden by `seed`
  index::MismatchOptions mismatch_options;
  // What `splits make --dedup` does with a retain-side copy of a forget episode.
  std::string dedup = "move";  // "move" (to forget) or "drop"
  float dedup_cosine = 0.98f;

  // The request with every default filled in, as splits.json records it.
  nlohmann::json ToJson() const;
};

// Reads and checks a request file. Throws Error naming the file and the key: an unknown key, a
// fraction outside (0, 1], ratios that do not sum to 1, a bad selector, an unreadable seeds file.
Request LoadRequest(const std::filesystem::path& path);

}  // namespace vlaf::splits
