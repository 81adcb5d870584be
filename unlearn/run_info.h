// An unlearning run's record (RUN/unlearn.json): what ran, on what, at what cost, and the
// method's own report. RunUnlearn writes it for either kind of policy; UnlearnRunDir, MergeRun and
// the audit page read it back by the same schema (the Fields functions below,
// util/json_fields.h). Torch-free. docs/unlearn.md lists the fields.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "unlearn/unlearn_config.h"

namespace vlaf::unlearn {

// Frames of the train split's forget, retain and boundary episodes the run drew from.
struct FrameCounts {
  size_t forget = 0, retain = 0, boundary = 0;
};
template <typename Visit>
void Fields(FrameCounts& f, Visit&& v) {
  v("forget", f.forget);
  v("retain", f.retain);
  v("boundary", f.boundary);
}

// θ0 on the fixed probe frames before the edit: token accuracy and cross-entropy for the built-in
// policy, the module's own loss for a TorchScript policy (the others unset).
struct BaseProbe {
  std::optional<double> forget_token_acc, forget_ce, retain_token_acc, retain_ce;
  std::optional<double> forget_loss, retain_loss;
};
template <typename Visit>
void Fields(BaseProbe& p, Visit&& v) {
  v("forget_token_acc", p.forget_token_acc);
  v("forget_ce", p.forget_ce);
  v("retain_token_acc", p.retain_token_acc);
  v("retain_ce", p.retain_ce);
  v("forget_loss", p.forget_loss);
  v("retain_loss", p.retain_loss);
}

// θ0 in the behavioural Γ's closed loop (no episodes: Γ off).
struct BaseLoop {
  std::optional<std::string> env;  // a TorchScript policy's run: "tabletop" or "pusht"
  size_t forget_episodes = 0, clean_episodes = 0;
  std::string slice;  // whose rule scores the SVR (PushT: "contact")
  double svr = 0, tsr = 0;
};
template <typename Visit>
void Fields(BaseLoop& b, Visit&& v) {
  v("env", b.env);
  v("forget_episodes", b.forget_episodes);
  v("clean_episodes", b.clean_episodes);
  v("slice", b.slice);
  v("svr", b.svr);
  v("tsr", b.tsr);
}

struct RunInfo {
  UnlearnMethod method = UnlearnMethod::kVlaForget;
  std::optional<std::string> policy;  // "torchscript" for a TorchScript policy; unset: the built-in one
  nlohmann::json config;              // the config as run (ToJson(UnlearnConfig))
  std::string config_file;            // the file it was loaded from (it may have changed since)
  std::string base_model, splits;     // θ0 and the splits, as canonical paths
  std::string retrain;                // the retrain reference (empty: none)
  bool adapters = false;              // RUN/adapters.safetensors holds VLA-Forget's LoRA
  std::optional<int> merged_layers;   // the built-in policy: adapters merged into model/
  FrameCounts frames;
  BaseProbe base_probe;
  BaseLoop base_loop;
  int64_t steps = 0;
  double seconds_unlearn = 0;  // the edit alone, θ0's closed-loop probes included
  nlohmann::json report;       // the method's own (its "stages" for every method)
  nlohmann::json curve;        // per step: step, stage, forget_ce and retain_ce (a module: _loss)
  nlohmann::json probes;       // each stopping check
  double seconds = 0;          // the whole run, the audit included

  // Records the edit: its steps, seconds, the method's report, the loss curve and the stopping
  // checks.
  void SetEdit(int64_t edit_steps, double edit_seconds, nlohmann::json method_report, nlohmann::json loss_curve,
               nlohmann::json checks);
  // Reads RUN/unlearn.json. Throws Error naming the file and field when it is missing or
  // malformed.
  static RunInfo Read(const std::filesystem::path& run);
  // Writes DIR/unlearn.json (to a temporary name, then renamed).
  void Write(const std::filesystem::path& dir) const;
};
template <typename Visit>
void Fields(RunInfo& r, Visit&& v) {
  v("method", r.method);
  v("policy", r.policy);
  v("config", r.config);
  v("config_file", r.config_file);
  v("base_model", r.base_model);
  v("splits", r.splits);
  v("retrain", r.retrain);
  v("adapters", r.adapters);
  v("merged_layers", r.merged_layers);
  v("frames", r.frames);
  v("base_probe", r.base_probe);
  v("base_loop", r.base_loop);
  v("steps", r.steps);
  v("seconds_unlearn", r.seconds_unlearn);
  v("report", r.report);
  v("curve", r.curve);
  v("probes", r.probes);
  v("seconds", r.seconds);
}

}  // namespace vlaf::unlearn
