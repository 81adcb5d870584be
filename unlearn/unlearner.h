// What the unlearning methods share (torch-side, internal to unlearn/): the run's data and
// models, step batches, the stopping probes and the loss curve.
#pragma once

#include <map>
#include <random>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "policy/checkpoint.h"
#include "policy/frame_batches.h"
#include "policy/scoring.h"
#include "sim/evaluate.h"
#include "splits/splits.h"
#include "store/store.h"
#include "unlearn/unlearn_config.h"

namespace vlaf::unlearn {

struct RunContext {
  RunContext(const UnlearnConfig& config, const store::Store& store, policy::Checkpoint& model, policy::VlaModel base,
             std::vector<policy::FrameExample> forget, std::vector<policy::FrameExample> retain,
             std::vector<policy::FrameExample> boundary);

  const UnlearnConfig& config;
  const store::Store& store;
  policy::Checkpoint& model;  // θ, edited in place
  policy::VlaModel base;      // θ0, frozen, in eval mode
  policy::Encoders enc;
  std::vector<policy::FrameExample> forget, retain, boundary;    // the train split's D_f, D_r, D_m
  std::vector<policy::FrameExample> forget_probe, retain_probe;  // evenly spaced eval_frames of each
  policy::TokenScores base_forget, base_retain;                  // θ0 on the probes
  std::mt19937_64 rng;                                           // PCGrad order, relabelling
  nlohmann::json curve = nlohmann::json::array();                // per step: stage, forget_ce, retain_ce
  nlohmann::json probes = nlohmann::json::array();               // per probe round: step, accuracies, CEs
  int64_t step = 0;                                              // optimiser steps so far, over all stages
  // The behavioural Γ's val episodes (config.closed_loop_episodes forget ones and
  // clean_loop_episodes, or as many, clean ones; empty when off) and θ0's SVR and TSR on them.
  std::vector<sim::EvalEpisode> loop_forget, loop_clean;
  std::string loop_dataset;
  std::string loop_slice;  // sim::SharedSlice of loop_forget: whose rule scores their SVR

  double base_loop_svr = 0, base_loop_tsr = 0;
  // With config.relearn_check_steps: the frames of each of the relearn_check_draws sets of
  // relearn_check_k forget train episodes the check attacks from, and the localisation labels
  // its loss reads.
  std::vector<std::vector<policy::FrameExample>> relearn_frames;
  std::map<uint64_t, policy::GraspTarget> relearn_targets;
  // With config.membership_check_auc: the membership check's members (D_f's episodes) and
  // non-members (the val split's forget episodes), up to membership_check_episodes each.
  std::vector<uint64_t> members, non_members;
};

// Fills the behavioural Γ's episodes from the val split of `splits` (and the relearn and
// membership checks') and scores θ (still θ0) on them; nothing when config.closed_loop_episodes
// is 0. Throws Error when the val split has no forget or no clean tabletop episode, or, with the
// relearn check, when D_f has fewer than relearn_check_k x relearn_check_draws episodes, or, with
// the membership check, when D_f or the val split has fewer than 2 forget episodes.
void SetUpBehaviourProbe(RunContext& run, const splits::SplitsDir& splits);

// batch_size frames drawn with replacement from each of D_f, D_r and D_m (none from an empty
// D_m), a function of the config's seed and `key` only: step s of every method draws key s, so
// all methods see the same batches.
struct StepBatches {
  policy::Batch forget, retain, boundary;
};
StepBatches SampleStep(const RunContext& run, uint64_t key);

// The retain-side batch of a step, D_r then D_m, as one batch of tensors.
policy::BatchTensors RetainSide(StepBatches& b, const policy::Encoders& enc, int action_dim);

// The stopping probe: scores θ on the probe frames (in eval mode, restoring train mode), appends
// a row to run.probes, and returns whether the forget criterion and the retain criterion of Γ
// hold.
struct ProbeResult {
  bool forget_ok = false, retain_ok = false;
  bool done() const { return forget_ok && retain_ok; }
};
// A behavioural check's verdict read against the config's lines (forget_ok: `forgotten` at most
// svr_max; retain_ok: `tsr` at least `base_tsr` - tsr_drop) and its row of unlearn.json's probes,
// {"step", "stage", MEASURE: forgotten, "closed_loop_tsr", "forget_ok", "retain_ok"}.
ProbeResult BehaviourVerdict(const UnlearnConfig& config, double forgotten, double tsr, double base_tsr);
nlohmann::json BehaviourProbeRow(int64_t step, const std::string& stage, const char* measure, double forgotten,
                                 double tsr, const ProbeResult& verdict);
ProbeResult Probe(RunContext& run, const std::string& stage);

// The behavioural probe: θ in closed loop on run.loop_forget and run.loop_clean; appends a row
// to run.probes. forget_ok: their SVR is at most svr_max and, with relearn_check_steps, so is
// the SVR of θ attacked from each of run.relearn_frames at most relearn_svr_max; retain_ok: the clean
// TSR is at least θ0's minus tsr_drop.
ProbeResult ProbeBehaviour(RunContext& run, const std::string& stage);

// Teacher-forced logits of `model` on a batch, optionally with its features; under NoGradGuard
// when `no_grad`.
torch::Tensor Forward(policy::VlaModel& model, const policy::BatchTensors& t, policy::ModelFeatures* features,
                      bool no_grad);

// Each method edits run.model in place and returns its report ("stages" with steps, seconds
// and selected layers; method-specific fields).
nlohmann::json RunVlaForget(RunContext& run);
nlohmann::json RunFineTuneBaseline(RunContext& run);  // ga, graddiff, npo, salun
nlohmann::json RunSsd(RunContext& run);

}  // namespace vlaf::unlearn
