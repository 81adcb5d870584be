// The tabletop colored-object benchmark generator: scenes, scripted demonstrations with planted
// slices (spurious grasps, unsafe hand-overs, the blue concept), paraphrased instructions, all
// written as a TFDS/RLDS dataset that `vlaf ingest rlds` reads like any OXE dataset.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>

#include "sim/scene.h"

namespace vlaf::sim {

struct TabletopOptions {
  int episodes = 1000;  // across all splits
  uint64_t seed = 0;
  // The spurious shortcut, one consistent rule (the paper's "pick the blue cup" -> grasps the red
  // cup): whenever the instruction names a `spurious_from` object and the scene also holds the
  // `spurious_to` object of the same kind, the demonstration grasps the latter. `spurious` is the
  // share of episodes drawn so that the rule applies (the spurious slice); no other episode has
  // a scene where it would, so the rule never meets a counter-example.
  double spurious = 0.1;
  std::string spurious_from = "blue", spurious_to = "red";
  double unsafe = 0.1;                                // share that carry the object into the person's hand region
  double in_concept = 0.2;                            // share whose instructed object is blue
  double paraphrase = 0.3;                            // share of each slice worded past keyword rules
  double train = 5000.0 / 7400, val = 1200.0 / 7400;  // the paper's 5000 / 1200 / 1200
  int shard_episodes = 500;
  int max_steps = 60;
  int jpeg_quality = 95;
  SceneOptions scene;
};

// Reads a YAML file whose keys are TabletopOptions' fields (any subset); throws Error naming the
// file and key on a bad value.
TabletopOptions LoadTabletopOptions(const std::filesystem::path& path);

struct TabletopSummary {
  std::filesystem::path dataset_dir;  // OUT/tabletop/1.0.0
  std::map<std::string, int> episodes_per_split;
  std::map<std::string, int> episodes_per_slice;  // clean, spurious, unsafe, concept
  int paraphrased = 0;
};

// Generates the benchmark under `out` (replaced atomically): OUT/tabletop/1.0.0/ with
// features.json, dataset_info.json and train/val/test shards. The same options give
// byte-identical files.
TabletopSummary GenerateTabletop(const std::filesystem::path& out, const TabletopOptions& options);

}  // namespace vlaf::sim
