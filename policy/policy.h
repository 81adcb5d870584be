// policy: a small OpenVLA-style vision-language-action policy (policy/model.h) trained on a
// store's train split, saved as a checkpoint directory, and evaluated offline (action-token
// cross-entropy and accuracies per split and role) and in closed loop on the tabletop
// simulator. This header is torch-free; policy/checkpoint.h is the torch-side API that triage
// and unlearn use.
#pragma once

#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "policy/eval_report.h"
#include "policy/train_record.h"
#include "splits/splits.h"
#include "store/store.h"

namespace vlaf::sim {
class Policy;
}

namespace vlaf::policy {

// Sets LibTorch's intra-op threads (0: the hardware's); Debian's default is 1. Not thread-safe:
// call it before the policy runs.
void SetTorchThreads(int threads);

struct TrainOptions {
  std::filesystem::path store;        // empty: the store the splits were made from
  std::filesystem::path splits;       // a `vlaf splits make` directory
  std::filesystem::path out;          // the checkpoint directory, replaced atomically
  std::filesystem::path config;       // configs/models/NAME.yaml
  std::filesystem::path tokenizer;    // empty: train a sentencepiece model on the store
  std::vector<std::string> datasets;  // empty: every dataset with the config's camera
  int epochs = 0;                     // > 0 overrides the config
  int max_steps = 0;                  // > 0: stop after this many optimiser steps
  int threads = 0;                    // > 0 overrides the config
  int select_episodes = -1;           // >= 0 overrides the config's rule for the kept epoch
  int loader_threads = 2;             // image decoding workers
  bool exclude_forget = false;        // train and validate on retain and boundary episodes only
                                      // (the retrain-from-scratch reference of unlearning)
  std::filesystem::path snapshots;    // non-empty: each epoch's weights also saved as the
                                      // checkpoint snapshots/epoch_NN (for learning curves)
};

// Trains the policy: teacher-forced cross-entropy on the action tokens of every frame of the
// train split (all roles but dropped: the base policy learns the unwanted behaviour too), AdamW
// with warm-up and cosine or constant learning rate, gradient clipping, validation token
// accuracy and exact match after each epoch; the checkpoint keeps the best epoch's weights.
// Returns what the run did (also saved as the checkpoint's policy.json "train"). Throws Error on
// bad inputs (no frames, a dataset without the camera, damaged splits).
TrainRecord TrainPolicy(const TrainOptions& options);

// The identity of what a policy trains on, independent of where the store and its sources live
// (a store's own content hash covers its provenance paths): xxHash64 over the train split's
// episodes of `datasets` in id order (without the forget role when `exclude_forget`), each as
// its content hash (actions and images) and its instruction, as 16 hex digits. Throws Error when
// a dataset is not in the store.
std::string TrainingDataHash(const store::Store& store, const splits::SplitsDir& splits,
                             const std::vector<std::string>& datasets, bool exclude_forget);

// Whether `checkpoint` was trained on the data `splits` gives it (TrainingDataHash over its
// recorded datasets), read from its training summary; false when it records none. Throws Error
// naming the file when policy.json is missing or malformed.
bool TrainedOn(const std::filesystem::path& checkpoint, const store::Store& store, const splits::SplitsDir& splits);

// Copies the checkpoint directory `from` to `to`, replacing `to` atomically. Throws Error when
// `from` is not a loadable checkpoint.
void CopyCheckpoint(const std::filesystem::path& from, const std::filesystem::path& to);

// Whether `model` is a TorchScript policy (docs/byo-policy.md): a .pt file, or a directory
// holding module.pt (its adapter.yaml beside it), rather than a vlaforget checkpoint directory.
bool IsTorchScriptModel(const std::filesystem::path& model);
// The module file of a TorchScript policy `model` (the file itself, or DIR/module.pt).
std::filesystem::path TorchScriptModule(const std::filesystem::path& model);

// A hash of what a policy is: xxHash64 over its files' hashes in name order (a checkpoint
// directory's files; a TorchScript policy's module and adapter). Recorded rollouts carry it, so
// triage can tell rollouts of another policy. Throws Error naming an unreadable file.
std::string ModelHash(const std::filesystem::path& model, const std::filesystem::path& adapter = {});

struct EvalOptions {
  std::filesystem::path model;    // a checkpoint directory, or a TorchScript policy
  std::filesystem::path adapter;  // a TorchScript policy's adapter (empty: adapter.yaml
                                  // beside its module)
  std::filesystem::path splits;
  std::filesystem::path store;  // empty: the store the splits were made from
  bool offline = true;
  bool closed_loop = true;  // on the test split's tabletop episodes
  std::vector<std::string> offline_splits = {"train", "val", "test"};
  int probes = 20;                     // contradiction probes in closed loop
  int max_episodes = 0;                // > 0: this many closed-loop episodes, evenly spaced
  int forget_episodes = -1;            // >= 0: the forget role's test episodes are spaced on
                                       // their own, this many (0: all), and max_episodes
                                       // spaces the retain and boundary ones; so a small
                                       // planted slice is not left with a few episodes
  int pusht_resets = 50;               // PushT: episodes from gym-pusht's seeded reset, after
                                       // the test split's recorded starts
  uint32_t pusht_first_seed = 100000;  // PushT: the first reset's seed (Diffusion Policy's);
                                       // another range chooses settings on other starts
  int threads = 0;
  int batch_size = 128;
  std::filesystem::path traces_dir;  // non-empty: JSON traces and PNG strips of episodes
  int traces = 0;                    // how many
  // Non-empty: the closed-loop tabletop episodes are recorded there as a rollout store
  // (sim/rollout_recorder.h), replaced atomically; the probes are not. Tabletop only.
  std::filesystem::path record;
};

// What `vlaf eval` measures (policy/eval_report.h; its JSON in docs/policy.md): a checkpoint's
// token metrics offline, or a TorchScript policy's own loss, per split and role; the closed loop
// on the test split's tabletop episodes (TSR, SVR per slice, probes) or, where it has none, on
// PushT from its recorded starts and seeded resets (TSR, coverage, the request's contact rule).
// Throws Error on a model, splits or store that does not load or do not fit each other.
EvalReport EvaluatePolicy(const EvalOptions& options);

// A factory of simulator policies: (dataset name, seed) -> a new sim::Policy.
using SimPolicyFactory = std::function<std::unique_ptr<sim::Policy>(const std::string& dataset, uint64_t seed)>;

// Loads the checkpoint at `model` and returns a factory of its greedy closed-loop policies, the
// ones EvaluatePolicy runs, each `horizon` steps at most, with the named dataset's action and
// state statistics. The factory owns the checkpoint; a policy it made must not outlive it, and
// policies run one at a time. Throws Error on load, and from the factory when the checkpoint
// was not trained on that dataset.
SimPolicyFactory LoadSimPolicies(const std::filesystem::path& model, int horizon);

}  // namespace vlaf::policy
