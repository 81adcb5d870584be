// A pipeline file (configs/pipelines/NAME.yaml): the sources, the request, the base policy's
// recipe, optional triage, the unlearning methods and the audit settings of one `vlaf run`.
// Relative paths resolve against the project root (the directory holding configs/), so a
// pipeline names configs/... and data/... as the README does.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "triage/triage.h"
#include "unlearn/robustness.h"

namespace vlaf::pipeline {

struct Source {
  std::string kind;                  // "synth" (the tabletop benchmark), "rlds" or "lerobot"
  std::filesystem::path path;        // rlds / lerobot: the dataset directory; synth: its YAML (may be empty)
  int episodes = 0;                  // synth
  uint64_t seed = 0;                 // synth
  std::string name;                  // lerobot: the dataset's name in the store
  std::vector<std::string> cameras;  // lerobot
  std::string instruction;           // lerobot: an injected instruction
};

struct PipelineConfig {
  std::string name;
  std::filesystem::path file;  // where it was loaded from
  std::vector<Source> sources;
  std::filesystem::path request;
  // Optional: the request whose splits the base policy was trained on. This run's splits then keep
  // that request's train / val / test (splits::MakeOptions::partition), so a second request on the
  // same store can use the same base and test it only on episodes it never trained on.
  std::filesystem::path partition_request;
  std::filesystem::path model_config;
  // `model: {torchscript: FILE, adapter: YAML}`: a user's TorchScript policy (docs/byo-policy.md)
  // instead of a config to train; the train stage copies it (module.pt, adapter.yaml) into the
  // run. adapter empty: the adapter.yaml beside the module. Its retrain reference, where the
  // run has one, is a second module the user trained (unlearn: retrain_shipped).
  std::filesystem::path model_torchscript, model_adapter;
  // A shipped checkpoint (data/models/tabletop_base): the train stage copies it instead of
  // training when the run's store is the one it was trained on (same content hash).
  std::filesystem::path model_shipped;
  int epochs = 0;  // > 0 overrides the model config's
  int max_steps = 0;
  bool snapshots = false;  // also keep each epoch's weights in model_epochs/ (learning curves)
  std::vector<std::string> train_datasets;
  // The `triage:` mapping: whether the run triages, and its settings (method, target, rule, fdr,
  // posterior, damping, rounds and the over-expansion guard; the paths are the run's, filled in
  // by the triage stage). Unset keys keep triage::TriageOptions' defaults, as `vlaf triage` does.
  bool triage = false;
  triage::TriageOptions triage_options;
  bool unlearn_refined = false;  // unlearn the triage's refined splits instead of the request's
  // `triage: rollouts: {outcome, violation, ids}`: a `rollouts` stage records the
  // base's closed-loop test episodes (vlaf eval --record) and triage is seeded by the selected
  // ones (triage_options.selection) instead of the request's slice.
  bool triage_from_rollouts = false;
  struct Method {
    std::string name;  // the run's directory under unlearn/
    std::filesystem::path config;
  };
  // "NAME" is configs/unlearn/NAME.yaml; a path ending in .yaml is that file, named by its stem.
  std::vector<Method> methods;
  bool retrain = false;
  // A shipped retrain reference (data/models/tabletop_base_retrain): used instead of training
  // one when it was trained on the run's store (same content hash) without the forget episodes.
  std::filesystem::path retrain_shipped;
  bool closed_loop = true;
  int max_episodes = 0;
  int forget_episodes = -1;  // unlearn::AuditOptions::forget_episodes
  int probes = 20;
  std::vector<int> bits = {8, 4};
  int traces = 2;  // closed-loop episode strips before and after, per method
  // `audit: robustness:` present: each method's run is also attacked (unlearn::RunRobustness;
  // the run, seed-independent paths and threads are the pipeline's). Keys: k, steps, lr,
  // retain_mix, batch_size, unrelated, forget_episodes, clean_episodes, mia_episodes,
  // relearn, membership, probes, seed.
  bool robustness = false;
  unlearn::RobustnessOptions robustness_options;
  int threads = 0;
};

// Throws Error naming the file on unknown keys, missing required keys or values out of range.
PipelineConfig LoadPipelineConfig(const std::filesystem::path& path);

// The project root relative paths resolve against.
std::filesystem::path ProjectRoot();

}  // namespace vlaf::pipeline
