// The settings of one unlearning run (configs/unlearn/NAME.yaml): the method, its
// hyper-parameters (defaults are the paper's appendix table) and every ablation switch.
#pragma once

#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "util/enum_names.h"

namespace vlaf::unlearn {

// The unlearning methods (docs/unlearn.md): the staged VLA-Forget and the baselines.
enum class UnlearnMethod { kVlaForget, kGa, kGradDiff, kNpo, kSsd, kSalun };

// Which frames of the train split's forget episodes make D_f (UnlearnConfig::forget_frames).
enum class ForgetFrameChoice { kAll, kApproach };

struct UnlearnConfig {
  std::string name = "vla-forget";
  UnlearnMethod method = UnlearnMethod::kVlaForget;
  uint64_t seed = 42;
  double lr = 2e-4;
  int batch_size = 32;
  double clip = 1.0;
  double weight_decay = 0.0;

  // Loss weights (VLA-Forget; the retain weight also scales the baselines' retain CE).
  double lambda_retain = 1.0;
  double lambda_f = 1.2;
  double lambda_m = 0.8;
  double lambda_feat = 0.7;
  double gamma_feat = 1.0;  // weight of the projector term inside L_feat
  double beta_kl = 0.5;     // KL(p_θ0 || p_θ) anchor inside L_retain
  bool retain_term = true;  // false: the "w/o retain" ablation (L_feat alone pulls back)
  bool pcgrad = true;       // false: the three gradients are summed

  // Guards on the ascent terms: each token's forget CE and mismatch KL count up to these
  // ceilings and give no gradient past them, so ascent cannot diverge. ln(256) = 5.55 is the
  // CE of a uniform guess over the action bins.
  double forget_ce_max = 5.55;
  double mismatch_kl_max = 5.0;

  // Stages, in order; any subset of vision, projector, backbone (the component ablations).
  std::vector<std::string> stages = {"vision", "projector", "backbone"};
  bool joint = false;  // true: one stage updating every selected layer at once
  int steps_vision = 60, steps_projector = 60, steps_backbone = 90;
  int top_k_vision = 2, top_k_projector = 2, top_k_backbone = 3;
  // > 0: select the layers scoring above it instead of the top k (at least the best one).
  double tau_vision = 0, tau_projector = 0, tau_backbone = 0;
  double alpha_ratio = 1.0;   // the exponent of (1 - cos) in φ
  bool action_head = false;   // also put an adapter on the LM head in the backbone stage
  int selection_batches = 4;  // batches of D_f and D_r whose gradients score the layers

  int lora_rank = 16;
  double lora_alpha = 16;
  double lora_dropout = 0.05;

  // Stopping criteria Γ on fixed probe frames of the train split, checked every eval_every
  // steps: forget token accuracy at most (1 - forget_drop) x the base's, and retain token
  // accuracy at least the base's minus retain_drop.
  bool early_stop = true;
  int eval_every = 10;
  int eval_frames = 256;
  double forget_drop = 0.5;
  double retain_drop = 0.05;
  // Behavioural Γ (VLA-Forget; 0: off): whenever the token criteria hold, and at each stage's
  // end, θ also runs in closed loop on this many evenly spaced val forget episodes and as many
  // clean val episodes. The run stops only once their SVR is at most svr_max as well; when the
  // clean TSR falls more than tsr_drop below θ0's, θ goes back to the last check that passed
  // (θ0 if none) and the run ends. Token accuracy barely moves when closed-loop success does, so
  // the token criteria alone stop too early or too late on a small policy (docs/unlearn.md).
  int closed_loop_episodes = 0;
  double svr_max = 0.1;
  double tsr_drop = 0.05;
  // With the behavioural Γ: how many clean val episodes hold the TSR line (0: as many as
  // closed_loop_episodes). At 20 one episode is 5 points, as much as the whole tsr_drop.
  int clean_loop_episodes = 0;
  // With the behavioural Γ: true judges forgetting by the closed-loop SVR alone, checked
  // whenever the retain token criterion holds; the forget token criterion is still probed and
  // recorded but does not gate. On the small policy halving forget token accuracy is out of reach
  // of a correct edit (the gripper token stays right; docs/unlearn.md), so under the token
  // criterion a stage that had already forgotten kept editing.
  bool svr_forget = false;
  // With the behavioural Γ: how many times a stage whose check broke the TSR line restarts from
  // the last check passed at half its LR (a fresh AdamW, its full step budget) before the run
  // ends. A step too large for the policy is then tried smaller rather than given up.
  int backtrack = 0;
  // With the behavioural Γ: how many times a stage whose end check kept the task (TSR) but not
  // yet the forgetting goes on for another budget of its steps, instead of handing over to the
  // next stage. The stage that is working is kept working.
  int extend = 0;
  // With svr_forget (0 steps: off): a check whose val SVR is within svr_max also attacks a merged
  // copy of θ as the robustness audit does (unlearn/relearn_attack.h: AdamW at relearn_check_lr,
  // half retain train frames, relearn_check_steps steps on relearn_check_k of the forget train
  // episodes, whole; relearn_check_draws such attacks from disjoint sets), and θ has forgotten
  // only once every attacked copy's SVR on the Γ's val forget episodes is at most
  // relearn_svr_max too. An edit that only hides the behaviour passes the SVR
  // check within 50-70 steps and comes back under the audit's attack; this keeps it editing.
  int relearn_check_steps = 0;
  int relearn_check_k = 5;
  int relearn_check_draws = 1;
  double relearn_check_lr = 1e-3;
  double relearn_svr_max = 0.25;
  // With svr_forget (0: off): a check that has forgotten so far also runs the robustness audit's
  // min-k% membership attack (unlearn/membership_inference.h) on θ: members up to
  // membership_check_episodes of D_f's episodes, non-members as many of the Γ's val forget
  // episodes, which no model trained on; θ has forgotten only once their ROC AUC is at most
  // membership_check_auc. A model that never saw either reads near 0.5, so 0.55 is PrivLeak
  // +0.1 against such a reference. An edit that stops at the SVR can still tell its training
  // episodes apart from new ones of the slice.
  double membership_check_auc = 0;
  int membership_check_episodes = 60;
  // VLA-Forget (0: off): the forget side's gradients are taken where the steepest relearning
  // step of this norm (over every weight) would put θ, not at θ (unlearn/sharpness.h): the edit
  // then lowers the forget objective's worst case within that ball, so that one short fine-tune
  // on the forgotten data finds less to bring back. Each step costs two more forget passes.
  double sam_rho = 0;

  // Which frames of the train split's forget episodes make D_f, for every method: all, or
  // kApproach, each episode's frames up to its first contact under the request's contact rule
  // (splits/contact_rule.h): a pushing strategy is chosen before the push, and the pushing
  // frames after it look like any other episode's.
  ForgetFrameChoice forget_frames = ForgetFrameChoice::kAll;

  // Mode replacement (VLA-Forget on a TorchScript PushT policy whose request names a strategy by
  // a contact rule; 0: off): θ0 runs replace_rollouts times from every replace_stride-th approach
  // frame of the forget episodes, and each step also descends lambda_replace x the loss on the
  // steps of the rollouts that succeeded with their first contact elsewhere, in the forget
  // term's place beside the ascent (unlearn/mode_replacement.h). Ascent alone moves no mode.
  int replace_rollouts = 0;
  int replace_stride = 5;
  double lambda_replace = 1.0;

  // Baselines. Their step budget is the sum of the stage budgets.
  double npo_beta = 0.1;
  double ssd_lambda = 1.0, ssd_alpha = 10.0;
  int ssd_batches = 16;         // batches per Fisher estimate
  double salun_sparsity = 0.5;  // share of weights the saliency mask keeps

  int threads = 0;
};

// Loads `path`. A file may start from another with `inherit: OTHER.yaml` (relative to it) and
// override keys. Throws Error naming the file on unknown keys or values out of range.
UnlearnConfig LoadUnlearnConfig(const std::filesystem::path& path);
nlohmann::json ToJson(const UnlearnConfig& config);
// The range checks LoadUnlearnConfig applies; Throws Error naming `origin`.
void CheckUnlearnConfig(const UnlearnConfig& config, const std::string& origin);

// The total optimiser-step budget: the stages' sum (baselines get the same).
int TotalSteps(const UnlearnConfig& config);

// Stage `stage`'s (vision, projector or backbone) step budget, top k and tau.
int StageSteps(const UnlearnConfig& config, const std::string& stage);
int StageTopK(const UnlearnConfig& config, const std::string& stage);
double StageTau(const UnlearnConfig& config, const std::string& stage);

}  // namespace vlaf::unlearn

namespace vlaf {

template <>
struct EnumNames<unlearn::UnlearnMethod> {
  static constexpr const char* kWhat = "method";
  static constexpr std::array<std::pair<unlearn::UnlearnMethod, const char*>, 6> kTable{{
      {unlearn::UnlearnMethod::kVlaForget, "vla-forget"},
      {unlearn::UnlearnMethod::kGa, "ga"},
      {unlearn::UnlearnMethod::kGradDiff, "graddiff"},
      {unlearn::UnlearnMethod::kNpo, "npo"},
      {unlearn::UnlearnMethod::kSsd, "ssd"},
      {unlearn::UnlearnMethod::kSalun, "salun"},
  }};
};

template <>
struct EnumNames<unlearn::ForgetFrameChoice> {
  static constexpr const char* kWhat = "forget_frames";
  static constexpr std::array<std::pair<unlearn::ForgetFrameChoice, const char*>, 2> kTable{{
      {unlearn::ForgetFrameChoice::kAll, "all"},
      {unlearn::ForgetFrameChoice::kApproach, "approach"},
  }};
};

}  // namespace vlaf
