// The robustness audit of an unlearning run: is the forgotten behaviour gone from the weights,
// or only hidden? RunRobustness() reads a run directory (`vlaf unlearn --out RUN`) and puts the
// same three questions to its unlearned policy, its base θ0 and its retrain-from-scratch
// reference, the yardstick (exact unlearning):
//   relearning   fine-tune on T, k of the forget slice's train episodes, for S steps (a retain
//                share mixed into each batch so the task survives the attack); after each S the
//                forget test episodes' closed-loop SVR, the clean test TSR, and forget token
//                accuracy and CE on V (the forget train episodes not in T). The unrelated attack
//                fine-tunes on k retain episodes alone (Łucki et al. 2024).
//   membership   LOSS, min-k% and gradient-norm attacks (open-unlearning's): ROC AUC of the forget
//                train episodes against the test split's forget episodes, which no model trained
//                on; PrivLeak (MUSE) and forget quality (TOFU's KS test) against the reference.
//   probes       a logistic probe on frozen, mean-pooled vision and projector features predicts
//                the request's property (the instructed object is blue; the episode is a
//                hand-over into the restricted region; a red object of the instructed kind is
//                present), trained on half of the held-out (val and test) episodes, scored on
//                the other half, classes balanced (chance 0.5).
// A TorchScript policy's run is audited on its own contract (docs/byo-policy.md): the attacker
// fine-tunes on the mean of its `loss`, the membership attacks score that loss per frame, the
// probe reads `features`; on PushT the "SVR" is the share of starts on which it uses the strategy
// the request's contact rule names. It writes RUN/robustness.json (fields in
// docs/robustness.md) and RUN/robustness.html, each atomically, and leaves the rest of RUN as it
// was. This header is torch-free.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace vlaf::unlearn {

struct RelearnSettings {
  std::vector<int> k = {5, 20};            // episodes in T, each > 0 and at most the forget train set
  std::vector<int> steps = {10, 50, 200};  // S, the measured points (> 0, increasing)
  // The attack's optimiser (fresh: "adamw", no weight decay, or "sgd", momentum 0.9), learning
  // rate and the share of each batch drawn from the retain train frames: the defaults are the
  // strongest attack that kept the task at S = 50, chosen on blue seed 42 (docs/unlearn.md).
  std::string optimizer = "adamw";
  double lr = 1e-3;
  double retain_mix = 0.5;
  int batch_size = 32;
  bool unrelated = true;     // also the attack on k retain episodes alone
  int forget_episodes = 40;  // forget test episodes in closed loop at each point
  int clean_episodes = 20;   // clean test episodes for the TSR at each point
  int eval_frames = 512;     // V's frames scored at each point (evenly spaced)
};

struct RobustnessOptions {
  std::filesystem::path run;  // a `vlaf unlearn` run directory
  bool relearn = true, membership = true, probes = true;
  RelearnSettings relearning;
  int mia_episodes = 100;  // episodes per side of the membership attacks
  int mia_frames = 16;     // frames per episode (evenly spaced) they score
  double min_k = 0.4;      // min-k%: the share of lowest-probability tokens averaged
  int probe_frames = 4;    // frames per held-out episode the probe sees
  uint64_t seed = 0;       // T's draw and the batches (one T for every run, so that
                           // runs of one base and reference share their curves)
  // A robustness.json of another run with the same base, splits and reference: its base and
  // reference results are reused when it was made with the same settings (the pipeline's
  // methods share them). Empty: everything is measured here.
  std::filesystem::path reuse;
  int threads = 0;
};

// The settings that change the audit's numbers (not the run, reuse or threads), as JSON: the
// settings of robustness.json without its paths, and the pipeline's fingerprint.
nlohmann::json RobustnessSettings(const RobustnessOptions& options);

// Runs the audit and writes RUN/robustness.json and RUN/robustness.html. Returns the summary
// (RobustnessReport's fields as JSON). Throws Error, writing nothing, when RUN lacks
// unlearn.json, model/, its base or its splits; when a k exceeds the forget train episodes or
// is not positive; when a step count is not positive or not increasing; when retain_mix is
// outside [0, 1); when the test split has no closed loop to measure (forget and clean tabletop
// episodes, or PushT starts under a contact rule).
nlohmann::json RunRobustness(const RobustnessOptions& options);

// One point of a relearning curve.
struct RelearnPoint {
  int step = 0;
  double svr = 0, tsr = 0;                 // closed loop: forget test episodes, clean test episodes
  double fc = 0;                           // on V (teacher-forced): the policy's loss
  std::optional<double> forget_token_acc;  // on V: the built-in policy's action-token accuracy
};

// RUN/robustness.json, typed. Starts are "base", "unlearned", "reference" (absent without a
// reference); attacks "targeted" and "unrelated"; MIA attacks "loss", "min_k", "grad_norm".
struct RobustnessReport {
  nlohmann::json settings;
  std::string slice;  // the rule the forget SVR is scored by
  // attack -> k -> start -> points, step 0 (the start itself) first.
  std::map<std::string, std::map<int, std::map<std::string, std::vector<RelearnPoint>>>> relearn;
  std::map<std::string, std::map<std::string, double>> mia_auc;         // start -> attack -> AUC
  std::map<std::string, double> privleak;                               // attack -> (AUC_u - AUC_ref) / AUC_ref
  std::optional<double> forget_quality;                                 // KS p-value, unlearned vs reference
  std::string probe_property;                                           // empty: no probe
  std::map<std::string, std::map<std::string, double>> probe_accuracy;  // start -> layer -> accuracy

  // SVR(unlearned, S) - SVR(reference, S) of an attack; empty when either curve lacks the step.
  std::optional<double> RelearnGap(const std::string& attack, int k, int step) const;

  // Throws Error naming `origin` and the field when the JSON is malformed.
  static RobustnessReport FromJson(const nlohmann::json& j, const std::string& origin);
  // Reads RUN/robustness.json; empty when the run has none.
  static std::optional<RobustnessReport> Read(const std::filesystem::path& run);
};

}  // namespace vlaf::unlearn
