// Per-dataset mapping from source feature keys to store fields (configs/datasets/*.yaml), in
// the spirit of OpenVLA's and Octo's per-dataset OXE configs.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "ingest/tfds_features.h"

namespace vlaf::ingest {

// How a dataset encodes its gripper action. The store's convention is continuous, 1 = open and
// 0 = closed (as OpenVLA normalises it); ingest converts the others.
enum class GripperEncoding {
  kOpen1Closed0,              // kept as is
  kClosed1Open0,              // g -> 1 - g
  kOpen1ClosedMinus1,         // g -> (g + 1) / 2
  kClosed1OpenMinus1,         // g -> (1 - g) / 2
  kRelativeClose1OpenMinus1,  // +1 close, -1 open, 0 keep: made absolute as OpenVLA's
                              // rel2abs_gripper_actions does, then 1 = open, 0 = closed
};

struct DatasetConfig {
  enum class Format { kRlds, kZarr };
  std::filesystem::path file;     // the YAML it was read from
  Format format = Format::kRlds;  // `format:` rlds (the default) or zarr
  std::string name;               // TFDS dataset name (or Zarr store stem) it applies to
  std::vector<std::string> aliases;
  std::vector<std::string> action_keys, action_names;  // keys are concatenated in order
  std::vector<std::string> state_keys, state_names;
  struct Camera {
    std::string key;
    std::string name;
  };
  std::vector<Camera> cameras;
  std::string instruction_key;          // empty: the dataset has no instructions
  bool instruction_codepoints = false;  // int tensor of UTF-8 code units, zero-padded
  std::string reward_key;               // empty: reward 0
  int gripper_dim = -1;                 // index into the action; -1 when there is no gripper
  GripperEncoding gripper = GripperEncoding::kOpen1Closed0;
  double fps = 0;
  bool task_from_instruction = false;  // task name = the episode's first instruction
  std::string task_key;                // else: an episode-level text feature holding the task name

  // Zarr replay buffers only (format: zarr); keys are array paths under the store root.
  std::string episode_ends_key;  // the array of exclusive episode end rows
  int state_begin = 0;           // state.columns [begin, end): the slice of the concatenated
  int state_end = -1;            // state rows kept (-1: to the end)
  std::string task_text;         // every episode's task (and instruction unless overridden)
  struct EpisodeField {
    std::string key;   // an array
    std::string name;  // its first row in each episode becomes metadata[name]
  };
  std::vector<EpisodeField> episode_fields;
};

// Parses one YAML config. Throws Error naming the file and the key on a missing or bad value.
DatasetConfig LoadDatasetConfig(const std::filesystem::path& path);

// The config in `dir` of `format` whose name or aliases include `dataset_name`, if any.
std::optional<DatasetConfig> FindDatasetConfig(const std::filesystem::path& dir, const std::string& dataset_name,
                                               DatasetConfig::Format format = DatasetConfig::Format::kRlds);

// A mapping guessed from features.json for a dataset without a config: the action is
// steps/action (or its float members, in order), the state the 1-D float tensors under
// steps/observation that are not embeddings, the cameras every per-step image, the instruction
// the first per-step text (or language_table-style code points), the reward steps/reward. The
// gripper is left as the source encodes it. `file` is empty. Throws Error if no action is found.
DatasetConfig InferDatasetConfig(const std::vector<FeatureLeaf>& leaves, const std::string& name);

// Converts the gripper dimension of a T x A action matrix to the store's convention in place.
void NormalizeGripper(const DatasetConfig& config, size_t steps, std::vector<float>* actions);

}  // namespace vlaf::ingest
