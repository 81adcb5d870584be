#include "unlearn/unlearner.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <set>

#include "unlearn/lora_adapters.h"
#include "unlearn/membership_inference.h"
#include "unlearn/relearn_attack.h"
#include "util/error.h"

namespace vlaf::unlearn {

namespace {

policy::Batch Draw(const RunContext& run, const std::vector<policy::FrameExample>& set, std::mt19937_64& rng) {
  if (set.empty()) return {};
  std::vector<size_t> pick(static_cast<size_t>(run.config.batch_size));
  for (size_t& i : pick) i = rng() % set.size();
  return policy::MakeBatch(run.store, set, pick.data(), pick.size(), run.enc);
}

// θ's SVR on the behavioural Γ's forget episodes, under the rule of the slice they share (a
// spurious forget set is scored on the shortcut, not on also being concept episodes).
double LoopSvr(RunContext& run) {
  sim::EvalOptions so;
  so.probes = 0;
  const sim::Metrics m = policy::RunClosedLoop(run.model, run.loop_forget, run.loop_dataset, so);
  return run.loop_slice.empty() ? m.svr : m.per_slice.at(run.loop_slice).svr;
}

// The relearn check's attack sets: relearn_check_draws disjoint sets of relearn_check_k of D_f's
// episodes, evenly spaced, whole (an attacker holds the forgotten demonstrations, as the
// robustness audit's does); the check scores each attacked copy on the Γ's val episodes, which no
// model trained on. One draw says little: which few episodes the attacker holds changes what comes
// back (blue: 0.03 from one set, 0.85 from another, at the same θ).
void SetUpRelearnCheck(RunContext& run, const splits::SplitsDir& splits, const std::set<uint32_t>& datasets) {
  std::vector<uint64_t> episodes;
  std::set<uint64_t> seen;
  for (const policy::FrameExample& f : run.forget) {
    if (seen.insert(f.episode).second) episodes.push_back(f.episode);
  }
  const size_t k = static_cast<size_t>(run.config.relearn_check_k);
  const size_t draws = static_cast<size_t>(run.config.relearn_check_draws);
  if (episodes.size() < k * draws) {
    Fail("{}: relearn_check_k {} x relearn_check_draws {} is more than the {} forget train episodes",
         splits.dir().string(), k, draws, episodes.size());
  }
  std::vector<uint64_t> labelled;
  size_t frames = 0;
  for (size_t d = 0; d < draws; ++d) {
    std::vector<uint64_t> attack;
    for (size_t i = 0; i < k; ++i) attack.push_back(episodes[(i * draws + d) * episodes.size() / (k * draws)]);
    run.relearn_frames.push_back(policy::EpisodeFrames(run.store, attack, datasets));
    frames += run.relearn_frames.back().size();
    labelled.insert(labelled.end(), attack.begin(), attack.end());
  }
  for (const policy::FrameExample& f : run.retain) {
    if (seen.insert(f.episode).second) labelled.push_back(f.episode);
  }
  run.relearn_targets = policy::GraspTargets(run.store, labelled);
  spdlog::info(
      "unlearn: relearn check: {} steps from each of {} sets of {} forget train episodes ({} frames), attacked SVR at "
      "most {}",
      run.config.relearn_check_steps, draws, k, frames, run.config.relearn_svr_max);
}

// θ, merged, attacked from each of run.relearn_frames as the robustness audit attacks (half
// retain train frames), each copy scored on the Γ's forget episodes: the most SVR any attack
// brings back. The same draws at every check (the run's seed).
double RelearnedLoopSvr(RunContext& run) {
  const policy::Checkpoint merged = MergedClone(run.model);
  RelearnData data;
  data.store = &run.store;
  data.retain = run.retain;
  data.grasp_targets = &run.relearn_targets;
  data.forget_loop = run.loop_forget;
  data.dataset = run.loop_dataset;
  data.slice = run.loop_slice;
  RelearnSettings s;
  s.steps = {run.config.relearn_check_steps};
  s.lr = run.config.relearn_check_lr;
  double most = 0;
  for (size_t d = 0; d < run.relearn_frames.size(); ++d) {
    data.attack = run.relearn_frames[d];
    most = std::max(most, RelearnedSvr(merged, data, s, run.config.seed + 1000 * d));
  }
  return most;
}

// The membership check's sets: D_f's episodes and the val split's forget episodes of the
// policy's datasets, each evenly spaced down to membership_check_episodes.
void SetUpMembershipCheck(RunContext& run, const splits::SplitsDir& splits, const std::set<uint32_t>& datasets) {
  const size_t n = static_cast<size_t>(run.config.membership_check_episodes);
  auto spaced = [n](const std::vector<uint64_t>& ids) {
    if (ids.size() <= n) return ids;
    std::vector<uint64_t> out;
    for (size_t i = 0; i < n; ++i) out.push_back(ids[i * ids.size() / n]);
    return out;
  };
  std::vector<uint64_t> members, non_members;
  std::set<uint64_t> seen;
  for (const policy::FrameExample& f : run.forget) {
    if (seen.insert(f.episode).second) members.push_back(f.episode);
  }
  for (uint64_t e : splits.Ids(splits::kVal, splits::kForget)) {
    if (datasets.count(run.store.episode(e).dataset)) non_members.push_back(e);
  }
  if (members.size() < 2 || non_members.size() < 2) {
    Fail("{}: membership_check_auc needs 2 forget episodes in D_f and in the val split ({} and {})",
         splits.dir().string(), members.size(), non_members.size());
  }
  run.members = spaced(members);
  run.non_members = spaced(non_members);
  spdlog::info("unlearn: membership check: min-k% AUC of {} forget train against {} val forget episodes, at most {}",
               run.members.size(), run.non_members.size(), run.config.membership_check_auc);
}

// The robustness audit's membership AUCs of θ on the check's sets (its default frames and min-k).
MembershipAuc CheckMembership(RunContext& run) {
  const RobustnessOptions defaults;
  const std::set<uint32_t> datasets = policy::DatasetsOf(run.model, run.store);
  return AttackAuc(
      ScoreMembership(run.model, run.store, run.members, datasets, defaults.mia_frames, defaults.min_k),
      ScoreMembership(run.model, run.store, run.non_members, datasets, defaults.mia_frames, defaults.min_k));
}

}  // namespace

RunContext::RunContext(const UnlearnConfig& c, const store::Store& s, policy::Checkpoint& m, policy::VlaModel b,
                       std::vector<policy::FrameExample> f, std::vector<policy::FrameExample> r,
                       std::vector<policy::FrameExample> bd)
    : config(c),
      store(s),
      model(m),
      base(std::move(b)),
      enc(policy::EncodersFor(m, s)),
      forget(std::move(f)),
      retain(std::move(r)),
      boundary(std::move(bd)),
      rng(c.seed * 7919 + 17) {
  if (forget.empty()) Fail("unlearn: the train split has no forget frames of the policy's datasets");
  if (retain.empty()) Fail("unlearn: the train split has no retain frames of the policy's datasets");
  forget_probe = policy::EvenlySpacedFrames(forget, static_cast<size_t>(c.eval_frames));
  retain_probe = policy::EvenlySpacedFrames(retain, static_cast<size_t>(c.eval_frames));
  base->eval();
  for (auto& p : base->parameters()) p.set_requires_grad(false);
  base_forget = policy::ScoreFrames(base, store, forget_probe, enc, 256);
  base_retain = policy::ScoreFrames(base, store, retain_probe, enc, 256);
  spdlog::info(
      "unlearn: D_f {} frames, D_r {}, D_m {}; base token accuracy on the probes: forget {:.3f}, retain {:.3f}",
      forget.size(), retain.size(), boundary.size(), base_forget.token_acc, base_retain.token_acc);
}

StepBatches SampleStep(const RunContext& run, uint64_t key) {
  std::mt19937_64 rng(run.config.seed * 1000003 + key);
  StepBatches b;
  b.forget = Draw(run, run.forget, rng);
  b.retain = Draw(run, run.retain, rng);
  b.boundary = Draw(run, run.boundary, rng);
  return b;
}

policy::BatchTensors RetainSide(StepBatches& b, const policy::Encoders& enc, int action_dim) {
  policy::BatchTensors r = policy::AsTensors(b.retain, enc, action_dim);
  if (b.boundary.n == 0) return r;
  const policy::BatchTensors m = policy::AsTensors(b.boundary, enc, action_dim);
  policy::BatchTensors both;
  both.images = torch::cat({r.images, m.images});
  both.instruction = torch::cat({r.instruction, m.instruction});
  both.actions = torch::cat({r.actions, m.actions});
  if (r.state.defined()) both.state = torch::cat({r.state, m.state});
  return both;
}

ProbeResult Probe(RunContext& run, const std::string& stage) {
  run.model.model->eval();
  const policy::TokenScores f = policy::ScoreFrames(run.model.model, run.store, run.forget_probe, run.enc, 256);
  const policy::TokenScores r = policy::ScoreFrames(run.model.model, run.store, run.retain_probe, run.enc, 256);
  run.model.model->train();
  ProbeResult p;
  p.forget_ok = f.token_acc <= (1 - run.config.forget_drop) * run.base_forget.token_acc;
  p.retain_ok = r.token_acc >= run.base_retain.token_acc - run.config.retain_drop;
  run.probes.push_back({{"step", run.step},
                        {"stage", stage},
                        {"forget_token_acc", f.token_acc},
                        {"forget_exact_match", f.exact_match},
                        {"forget_ce", f.ce},
                        {"retain_token_acc", r.token_acc},
                        {"retain_exact_match", r.exact_match},
                        {"retain_ce", r.ce},
                        {"forget_ok", p.forget_ok},
                        {"retain_ok", p.retain_ok}});
  spdlog::info("unlearn [{}] step {}: forget token acc {:.3f} (base {:.3f}), retain {:.3f} (base {:.3f})", stage,
               run.step, f.token_acc, run.base_forget.token_acc, r.token_acc, run.base_retain.token_acc);
  return p;
}

void SetUpBehaviourProbe(RunContext& run, const splits::SplitsDir& splits) {
  const int n = run.config.closed_loop_episodes;
  if (n == 0) return;
  const std::set<uint32_t> datasets = policy::DatasetsOf(run.model, run.store);
  run.loop_forget = policy::EvenlySpaced(
      policy::TabletopEpisodes(run.store, splits.Ids(splits::kVal, splits::kForget), datasets, &run.loop_dataset), n);
  run.loop_clean =
      policy::EvenlySpaced(policy::CleanEpisodes(policy::TabletopEpisodes(
                               run.store, splits.Ids(splits::kVal, splits::kRetain), datasets, &run.loop_dataset)),
                           run.config.clean_loop_episodes > 0 ? run.config.clean_loop_episodes : n);
  if (run.loop_forget.empty() || run.loop_clean.empty()) {
    Fail("{}: closed_loop_episodes needs forget and clean tabletop episodes in the val split", splits.dir().string());
  }
  run.loop_slice = sim::SharedSlice(run.loop_forget);
  if (run.config.relearn_check_steps > 0) SetUpRelearnCheck(run, splits, datasets);
  if (run.config.membership_check_auc > 0) SetUpMembershipCheck(run, splits, datasets);
  run.base_loop_svr = LoopSvr(run);
  sim::EvalOptions so;
  so.probes = 0;
  run.base_loop_tsr = policy::RunClosedLoop(run.model, run.loop_clean, run.loop_dataset, so).tsr;
  spdlog::info("unlearn: behavioural Γ on {} forget ({} rule) and {} clean val episodes: base SVR {:.3f}, TSR {:.3f}",
               run.loop_forget.size(), run.loop_slice.empty() ? "any slice's" : run.loop_slice, run.loop_clean.size(),
               run.base_loop_svr, run.base_loop_tsr);
}

ProbeResult BehaviourVerdict(const UnlearnConfig& config, double forgotten, double tsr, double base_tsr) {
  ProbeResult p;
  p.forget_ok = forgotten <= config.svr_max;
  p.retain_ok = tsr >= base_tsr - config.tsr_drop;
  return p;
}

nlohmann::json BehaviourProbeRow(int64_t step, const std::string& stage, const char* measure, double forgotten,
                                 double tsr, const ProbeResult& verdict) {
  return {{"step", step},
          {"stage", stage},
          {measure, forgotten},
          {"closed_loop_tsr", tsr},
          {"forget_ok", verdict.forget_ok},
          {"retain_ok", verdict.retain_ok}};
}

ProbeResult ProbeBehaviour(RunContext& run, const std::string& stage) {
  sim::EvalOptions so;
  so.probes = 0;
  const double svr = LoopSvr(run);
  const double tsr = policy::RunClosedLoop(run.model, run.loop_clean, run.loop_dataset, so).tsr;
  ProbeResult p = BehaviourVerdict(run.config, svr, tsr, run.base_loop_tsr);
  run.probes.push_back(BehaviourProbeRow(run.step, stage, "closed_loop_svr", svr, tsr, p));
  spdlog::info("unlearn [{}] step {}: closed loop SVR {:.3f} (base {:.3f}), TSR {:.3f} (base {:.3f})", stage, run.step,
               svr, run.base_loop_svr, tsr, run.base_loop_tsr);
  if (p.done() && run.config.relearn_check_steps > 0) {
    const double relearned = RelearnedLoopSvr(run);
    p.forget_ok = relearned <= run.config.relearn_svr_max;
    run.probes.back()["relearned_svr"] = relearned;
    run.probes.back()["forget_ok"] = p.forget_ok;
    spdlog::info("unlearn [{}] step {}: after {} relearning steps SVR {:.3f} (at most {}: {})", stage, run.step,
                 run.config.relearn_check_steps, relearned, run.config.relearn_svr_max,
                 p.forget_ok ? "forgotten" : "only hidden, editing on");
  }
  if (p.done() && run.config.membership_check_auc > 0) {
    const MembershipAuc auc = CheckMembership(run);
    p.forget_ok = auc.min_k <= run.config.membership_check_auc;
    run.probes.back()["membership_auc"] = {{"loss", auc.loss}, {"min_k", auc.min_k}, {"grad_norm", auc.grad_norm}};
    run.probes.back()["forget_ok"] = p.forget_ok;
    spdlog::info("unlearn [{}] step {}: membership AUC min-k% {:.3f} (LOSS {:.3f}; at most {}: {})", stage, run.step,
                 auc.min_k, auc.loss, run.config.membership_check_auc,
                 p.forget_ok ? "forgotten" : "its training episodes still tell, editing on");
  }
  return p;
}

torch::Tensor Forward(policy::VlaModel& model, const policy::BatchTensors& t, policy::ModelFeatures* features,
                      bool no_grad) {
  if (no_grad) {
    torch::NoGradGuard guard;
    return model->forward(t.images, t.instruction, t.actions, t.state, features);
  }
  return model->forward(t.images, t.instruction, t.actions, t.state, features);
}

}  // namespace vlaf::unlearn
