// Unlearning a TorchScript policy (torch-side, internal to unlearn/): the same methods as
// unlearner.h, on the module's own per-example loss instead of action-token logits
// (docs/byo-policy.md says how each objective carries over), editing the module's own
// parameters. RunUnlearn() calls RunModuleUnlearn() when the base is a TorchScript policy.
#pragma once

#include <array>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "policy/torchscript_policy.h"
#include "sim/pusht_eval.h"
#include "splits/splits.h"
#include "store/store.h"
#include "unlearn/audit_report.h"
#include "unlearn/mode_replacement.h"
#include "unlearn/run_info.h"
#include "unlearn/unlearn.h"
#include "unlearn/unlearn_config.h"
#include "unlearn/unlearner.h"

namespace vlaf::unlearn {

// The run's settings: `options.config` with the command line's overrides (method, seed,
// forget_frames, threads), checked. Throws Error naming the file (run.cc).
UnlearnConfig RunConfig(const UnlearnOptions& options);
// The run's record as far as its inputs say (method, config, config_file, base_model, splits);
// the run fills in the rest (run.cc).
RunInfo NewRunInfo(const UnlearnConfig& config, const UnlearnOptions& options);

struct ModuleRun {
  ModuleRun(const UnlearnConfig& config, const store::Store& store, policy::TorchScriptPolicy& model,
            policy::TorchScriptPolicy& base, policy::ModuleInputs inputs, std::vector<policy::FrameExample> forget,
            std::vector<policy::FrameExample> retain, std::vector<policy::FrameExample> boundary);

  const UnlearnConfig& config;
  const store::Store& store;
  policy::TorchScriptPolicy& model;  // θ, edited in place
  policy::TorchScriptPolicy& base;   // θ0, frozen, in eval mode
  policy::ModuleInputs inputs;
  std::vector<policy::FrameExample> forget, retain, boundary;    // the train split's D_f, D_r, D_m
  std::vector<policy::FrameExample> forget_probe, retain_probe;  // evenly spaced eval_frames of each
  double base_forget_loss = 0, base_retain_loss = 0;             // θ0's mean loss on the probes
  std::mt19937_64 rng;
  nlohmann::json curve = nlohmann::json::array();
  nlohmann::json probes = nlohmann::json::array();
  int64_t step = 0;
  // The behavioural Γ (config.closed_loop_episodes > 0), as RunContext's.
  std::vector<sim::EvalEpisode> loop_forget, loop_clean;
  std::vector<sim::EvalEpisode> loop_confirm;         // as many other clean val episodes, read at every check
  std::vector<sim::EvalEpisode> loop_forget_confirm;  // the val forget episodes loop_forget left out
  std::string loop_slice;
  double base_loop_svr = 0, base_loop_tsr = 0, base_confirm_tsr = 0;
  // The PushT Γ (a PushT store whose request requires a contact rule, SplitsDir::contact_rule):
  // the val split's recorded starts and closed_loop_episodes seeded resets. Its "SVR" is the
  // share of them on which θ uses the forgotten strategy, its TSR the success on the starts
  // where θ0 does not use it (base_loop_svr and base_loop_tsr are θ0's).
  std::vector<sim::PushTStart> pusht_starts;
  std::function<bool(const std::vector<std::array<double, 5>>&)> pusht_behaviour;
  std::string pusht_instruction, pusht_dataset;
  std::vector<bool> pusht_base_used;  // per start: θ0 used the strategy
  ReplacementSet replacement;         // mode replacement's steps (config.replace_rollouts > 0)
};

// The step's batches: batch_size frames drawn with replacement from each of D_f, D_r and D_m, a
// function of the config's seed and `key` only (as SampleStep); and as many rows of the mode
// replacement set, when it has any.
struct ModuleStepBatches {
  policy::ModuleBatch forget, retain, boundary, replace;
};
ModuleStepBatches SampleModuleStep(const ModuleRun& run, uint64_t key);

// The stopping probe on the loss: forget_ok when θ's mean forget-probe loss is at least θ0's /
// (1 - forget_drop), retain_ok when its retain-probe loss is at most θ0's x (1 + retain_drop).
ProbeResult ModuleProbe(ModuleRun& run, const std::string& stage);
// The first seed of the PushT Γ's resets: apart from `vlaf eval`'s report starts (100000 on) and
// the range settings were chosen on (200000 on).
inline constexpr uint32_t kPushTCheckFirstSeed = 300000;
// The first noise seed of mode replacement's rollouts (plus 100000 x the run's seed): apart from
// the closed loops', which count from 0.
inline constexpr uint64_t kReplaceFirstSeed = 1000000;

// Fills and scores the behavioural Γ's val episodes (nothing when closed_loop_episodes is 0):
// the tabletop's, or on a PushT store whose request requires a contact rule, the PushT Γ's.
// Throws Error when the val split has neither.
void SetUpModuleBehaviour(ModuleRun& run, const splits::SplitsDir& splits);
// θ in closed loop on them: forget_ok at SVR <= svr_max, read at a check within it over every val
// forget episode (loop_forget and loop_forget_confirm); retain_ok at TSR >= θ0's - tsr_drop, the
// TSR read over the check's and as many other clean val episodes (loop_confirm), against θ0's on
// the same. On PushT: the strategy's share of the starts at most svr_max, and the success on the
// starts where θ0 does not use it at least θ0's there - tsr_drop.
ProbeResult ModuleProbeBehaviour(ModuleRun& run, const std::string& stage);
// Fills run.replacement from θ0's rollouts (mode_replacement.h) when config.replace_rollouts > 0,
// after SetUpModuleBehaviour. Throws Error naming the splits when the run has no PushT Γ.
void SetUpReplacement(ModuleRun& run, const splits::SplitsDir& splits);

// The methods; each edits run.model in place and returns its report ("stages", ...).
// VLA-Forget also writes its adapters (PEFT layout) to `adapters` when it attached any.
nlohmann::json RunModuleVlaForget(ModuleRun& run, const std::filesystem::path& adapters);
nlohmann::json RunModuleFineTune(ModuleRun& run);  // ga, graddiff, npo, salun
nlohmann::json RunModuleSsd(ModuleRun& run);

// The audit's evaluation of the TorchScript policy at `module` (the adapter.yaml beside it): its
// loss per test role and the closed loop, as ModuleAudit evaluates each model.
policy::EvalReport EvaluateModuleForAudit(const std::filesystem::path& module, const splits::SplitsDir& splits,
                                          const store::Store& store, const AuditOptions& options);
// The audit of a TorchScript policy: "unlearned" and "base" evaluations (mean loss per test
// role; closed loop on the test split), the metrics, and with `retrain` the mean absolute
// difference of act's actions to the reference on the test forget and retain frames. `method`
// and `cost` are left for UnlearnSummary::RecordAudit.
AuditReport ModuleAudit(policy::TorchScriptPolicy& unlearned, policy::TorchScriptPolicy& base,
                        policy::TorchScriptPolicy* retrain, const splits::SplitsDir& splits, const store::Store& store,
                        const policy::ModuleInputs& inputs, const AuditOptions& options);

// RunUnlearn for a TorchScript base (options.model; options.retrain likewise).
UnlearnSummary RunModuleUnlearn(const UnlearnOptions& options);

}  // namespace vlaf::unlearn
