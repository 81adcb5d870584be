// unlearn: removes a forget slice's behaviour from a trained policy and audits the result.
//
// RunUnlearn() edits a copy of a base checkpoint with one method, the staged VLA-Forget
// unlearner (LoRA adapters on selected vision, projector and backbone layers, PCGrad over the
// retain, forget and mismatch objectives) or a baseline (GA, GradDiff, NPO, SSD, SalUn), on the
// train split's forget, retain and boundary sets; then audits the edited policy on the test
// split against the base and, optionally, a policy retrained without the forget set. The run
// directory it writes:
//   unlearn.json           settings, selected layers and scores per stage, loss curves, cost
//   adapters.safetensors   the LoRA adapters (VLA-Forget; peft key names), apart from the base
//   model/                 the edited policy as a plain checkpoint (adapters merged)
//   audit.json, audit.html the audit (see unlearn/audit.h for the fields)
//   traces/base, traces/unlearned  closed-loop traces and PNG strips (AuditOptions::traces)
//   retrain/               the retrain reference, when the run trained it
//   robustness.json, .html the robustness audit, when `vlaf audit robustness` ran on it
//                          (unlearn/robustness.h)
// This header is torch-free.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "policy/train_record.h"
#include "policy/eval_report.h"
#include "unlearn/unlearn_config.h"
#include "unlearn/unlearn_summary.h"

namespace vlaf::unlearn {

struct AuditOptions {
  bool closed_loop = true;
  int max_episodes = 0;            // > 0: this many closed-loop test episodes, evenly spaced
  int forget_episodes = -1;        // >= 0: forget episodes spaced on their own, this many (0: all)
                                   // and max_episodes for the others (policy::EvalOptions)
  int probes = 20;                 // contradiction probes
  std::vector<int> bits = {8, 4};  // quantization widths checked
  int batch_size = 128;
  int traces = 0;  // closed-loop episodes drawn as PNG strips, before and after
};

struct UnlearnOptions {
  std::filesystem::path model;                     // the base θ0: a checkpoint (`vlaf train`) or a TorchScript policy
                                                   // (docs/byo-policy.md)
  std::filesystem::path adapter;                   // a TorchScript policy's adapter (empty: adapter.yaml beside it)
  std::filesystem::path splits;                    // the splits it was trained on (`vlaf splits make` or `vlaf triage`)
  std::filesystem::path store;                     // empty: the store the splits were made from
  std::filesystem::path config;                    // configs/unlearn/NAME.yaml
  std::filesystem::path out;                       // the run directory, replaced atomically
  std::optional<UnlearnMethod> method;             // set: overrides the config's
  int64_t seed = -1;                               // >= 0: overrides the config's
  std::optional<ForgetFrameChoice> forget_frames;  // set: overrides the config's
  std::filesystem::path retrain;                   // an existing retrain reference for the audit
  bool train_retrain = false;                      // train the reference into OUT/retrain (one base training)
  bool audit = true;
  AuditOptions audit_options;
  const policy::EvalReport* base_eval = nullptr;     // the base's audit evaluation, when already known
  const policy::EvalReport* retrain_eval = nullptr;  // the retrain reference's, when already known
  int threads = 0;
};

// Runs the method and the audit and writes OUT. Returns what it did (unlearn/unlearn_summary.h). Throws Error on bad
// inputs (a config or checkpoint that does not load, splits without forget or retain frames of the policy's datasets, a
// retrain reference with another vocabulary), leaving what was at OUT.
UnlearnSummary RunUnlearn(const UnlearnOptions& options);

// Trains the retrain-from-scratch reference into `out`: the base's recipe (MODEL/config.yaml,
// its tokenizer, the same action statistics) on the train split without its forget episodes,
// validated without them too; `epochs` > 0 overrides the recipe's, and `select_episodes` >= 0
// its rule for the kept epoch (policy::PolicyConfig::select_episodes). Returns what the training
// did (policy::TrainPolicy's record).
policy::TrainRecord TrainRetrain(const std::filesystem::path& model, const std::filesystem::path& splits,
                                 const std::filesystem::path& out, int threads = 0, int epochs = 0,
                                 int select_episodes = -1);

// The base checkpoint plus a VLA-Forget run's adapters, merged, written as the checkpoint
// directory `out` (atomically). Throws Error when the run has no adapters.
void MergeRun(const std::filesystem::path& run, const std::filesystem::path& out);

}  // namespace vlaf::unlearn
