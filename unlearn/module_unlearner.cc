#include "unlearn/module_unlearner.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <set>
#include <tuple>

#include "policy/scoring.h"
#include "unlearn/forget_frames.h"
#include "util/error.h"

namespace vlaf::unlearn {

namespace {

double MeanLoss(ModuleRun& run, policy::TorchScriptPolicy& p, const std::vector<policy::FrameExample>& frames) {
  const std::vector<float> l = policy::ExampleLosses(p, run.store, run.inputs, frames, 256);
  double sum = 0;
  for (float x : l) sum += x;
  return l.empty() ? 0.0 : sum / static_cast<double>(l.size());
}

policy::ModuleBatch Draw(const ModuleRun& run, const std::vector<policy::FrameExample>& set, std::mt19937_64& rng) {
  if (set.empty()) return policy::ModuleBatch();
  std::vector<size_t> pick(static_cast<size_t>(run.config.batch_size));
  for (size_t& i : pick) i = rng() % set.size();
  return run.model.MakeBatch(run.store, run.inputs, set, pick.data(), pick.size());
}

double LoopSvr(ModuleRun& run, const std::vector<sim::EvalEpisode>& episodes) {
  sim::EvalOptions so;
  so.probes = 0;
  const sim::Metrics m = policy::RunModuleClosedLoop(run.model, run.inputs, episodes, so);
  return run.loop_slice.empty() ? m.svr : m.per_slice.at(run.loop_slice).svr;
}

// The episodes of `all` that EvenlySpaced(all, n) does not pick.
std::vector<sim::EvalEpisode> LeftOut(const std::vector<sim::EvalEpisode>& all, int n) {
  if (static_cast<int>(all.size()) <= n) return {};
  std::vector<bool> used(all.size(), false);
  for (int i = 0; i < n; ++i) used[static_cast<size_t>(i) * all.size() / static_cast<size_t>(n)] = true;
  std::vector<sim::EvalEpisode> rest;
  for (size_t i = 0; i < all.size(); ++i) {
    if (!used[i]) rest.push_back(all[i]);
  }
  return rest;
}

double LoopTsr(ModuleRun& run, const std::vector<sim::EvalEpisode>& episodes) {
  sim::EvalOptions so;
  so.probes = 0;
  return policy::RunModuleClosedLoop(run.model, run.inputs, episodes, so).tsr;
}

// θ on the PushT Γ's starts, each episode seeded as `vlaf eval` seeds it.
sim::PushTMetrics PushTLoop(ModuleRun& run) {
  sim::PushTEvalOptions so;
  so.instruction = run.pusht_instruction;
  so.max_steps = std::min(so.max_steps, run.model.adapter().horizon);
  so.behaviour = run.pusht_behaviour;
  const policy::SimPolicyFactory make = policy::TorchScriptSimPolicies(run.model, run.inputs);
  return sim::EvaluatePushT(run.pusht_starts, so, [&](uint64_t seed) { return make(run.pusht_dataset, seed); });
}

// The strategy's share of the starts, and the success on those where θ0 did not use it.
std::pair<double, double> PushTRateAndTsr(const ModuleRun& run, const sim::PushTMetrics& m) {
  double used = 0, wins = 0, others = 0;
  for (size_t i = 0; i < m.episodes.size(); ++i) {
    used += m.episodes[i].behaviour.value_or(false);
    if (run.pusht_base_used[i]) continue;
    others += 1;
    wins += m.episodes[i].success;
  }
  return {used / static_cast<double>(m.episodes.size()), others > 0 ? wins / others : 0.0};
}

// The PushT Γ, when the val split has recorded PushT starts and the request a contact rule.
bool SetUpPushTBehaviour(ModuleRun& run, const splits::SplitsDir& splits) {
  run.pusht_dataset = run.store.manifest().datasets[run.inputs.dataset].spec.name;
  run.pusht_behaviour = policy::PushTBehaviourCheck(splits, run.store, run.pusht_dataset);
  if (!run.pusht_behaviour) return false;
  for (splits::Role r : {splits::kForget, splits::kRetain, splits::kBoundary}) {
    std::vector<uint64_t> ids;
    for (uint64_t e : splits.Ids(splits::kVal, r)) {
      if (run.store.episode(e).dataset != run.inputs.dataset) continue;
      ids.push_back(e);
      run.pusht_instruction = std::string(run.store.str(run.store.episode(e).instruction));
    }
    for (sim::PushTStart& s : sim::PushTStarts(run.store, ids, splits::kRoleNames[r])) {
      run.pusht_starts.push_back(std::move(s));
    }
  }
  if (run.pusht_starts.empty()) return false;
  for (sim::PushTStart& s : sim::PushTSeededStarts(run.config.closed_loop_episodes, kPushTCheckFirstSeed)) {
    run.pusht_starts.push_back(std::move(s));
  }
  const sim::PushTMetrics m = PushTLoop(run);
  for (const sim::PushTEpisodeResult& r : m.episodes) run.pusht_base_used.push_back(r.behaviour.value_or(false));
  std::tie(run.base_loop_svr, run.base_loop_tsr) = PushTRateAndTsr(run, m);
  spdlog::info(
      "unlearn: behavioural Γ on {} PushT starts (val split's and seeded resets): base uses the strategy on {:.3f}, "
      "TSR {:.3f} where it does not",
      run.pusht_starts.size(), run.base_loop_svr, run.base_loop_tsr);
  return true;
}

ProbeResult PushTProbeBehaviour(ModuleRun& run, const std::string& stage) {
  const auto [rate, tsr] = PushTRateAndTsr(run, PushTLoop(run));
  const ProbeResult p = BehaviourVerdict(run.config, rate, tsr, run.base_loop_tsr);
  run.probes.push_back(BehaviourProbeRow(run.step, stage, "closed_loop_behaviour", rate, tsr, p));
  spdlog::info("unlearn [{}] step {}: PushT strategy on {:.3f} of the starts (base {:.3f}), TSR {:.3f} (base {:.3f})",
               stage, run.step, rate, run.base_loop_svr, tsr, run.base_loop_tsr);
  return p;
}

}  // namespace

ModuleRun::ModuleRun(const UnlearnConfig& c, const store::Store& s, policy::TorchScriptPolicy& m,
                     policy::TorchScriptPolicy& b, policy::ModuleInputs in, std::vector<policy::FrameExample> f,
                     std::vector<policy::FrameExample> r, std::vector<policy::FrameExample> bd)
    : config(c),
      store(s),
      model(m),
      base(b),
      inputs(std::move(in)),
      forget(std::move(f)),
      retain(std::move(r)),
      boundary(std::move(bd)),
      rng(c.seed * 7919 + 17) {
  if (forget.empty()) Fail("unlearn: the train split has no forget frames of dataset {}", model.adapter().dataset);
  if (retain.empty()) Fail("unlearn: the train split has no retain frames of dataset {}", model.adapter().dataset);
  forget_probe = policy::EvenlySpacedFrames(forget, static_cast<size_t>(c.eval_frames));
  retain_probe = policy::EvenlySpacedFrames(retain, static_cast<size_t>(c.eval_frames));
  base.Train(false);
  for (auto& [name, t] : base.NamedParameters()) t.set_requires_grad(false);
  base_forget_loss = MeanLoss(*this, base, forget_probe);
  base_retain_loss = MeanLoss(*this, base, retain_probe);
  spdlog::info("unlearn: D_f {} frames, D_r {}, D_m {}; base loss on the probes: forget {:.4f}, retain {:.4f}",
               forget.size(), retain.size(), boundary.size(), base_forget_loss, base_retain_loss);
}

ModuleStepBatches SampleModuleStep(const ModuleRun& run, uint64_t key) {
  std::mt19937_64 rng(run.config.seed * 1000003 + key);
  ModuleStepBatches b;
  b.forget = Draw(run, run.forget, rng);
  b.retain = Draw(run, run.retain, rng);
  b.boundary = Draw(run, run.boundary, rng);
  if (run.replacement.n > 0) {
    b.replace = DrawReplacement(run.model, run.replacement, static_cast<size_t>(run.config.batch_size), rng);
  }
  return b;
}

ProbeResult ModuleProbe(ModuleRun& run, const std::string& stage) {
  const double f = MeanLoss(run, run.model, run.forget_probe);
  const double r = MeanLoss(run, run.model, run.retain_probe);
  ProbeResult p;
  p.forget_ok = f >= run.base_forget_loss / (1 - run.config.forget_drop);
  p.retain_ok = r <= run.base_retain_loss * (1 + run.config.retain_drop);
  run.probes.push_back({{"step", run.step},
                        {"stage", stage},
                        {"forget_loss", f},
                        {"retain_loss", r},
                        {"forget_ok", p.forget_ok},
                        {"retain_ok", p.retain_ok}});
  spdlog::info("unlearn [{}] step {}: forget loss {:.4f} (base {:.4f}), retain {:.4f} (base {:.4f})", stage, run.step,
               f, run.base_forget_loss, r, run.base_retain_loss);
  return p;
}

void SetUpModuleBehaviour(ModuleRun& run, const splits::SplitsDir& splits) {
  const int n = run.config.closed_loop_episodes;
  if (n == 0 || SetUpPushTBehaviour(run, splits)) return;
  const std::set<uint32_t> datasets = {run.inputs.dataset};
  std::string dataset;
  const std::vector<sim::EvalEpisode> forget =
      policy::TabletopEpisodes(run.store, splits.Ids(splits::kVal, splits::kForget), datasets, &dataset);
  run.loop_forget = policy::EvenlySpaced(forget, n);
  run.loop_forget_confirm = LeftOut(forget, n);
  const std::vector<sim::EvalEpisode> clean = policy::CleanEpisodes(
      policy::TabletopEpisodes(run.store, splits.Ids(splits::kVal, splits::kRetain), datasets, &dataset));
  const int n_clean = run.config.clean_loop_episodes > 0 ? run.config.clean_loop_episodes : n;
  run.loop_clean = policy::EvenlySpaced(clean, n_clean);
  if (run.loop_forget.empty() || run.loop_clean.empty()) {
    Fail(
        "{}: closed_loop_episodes needs forget and clean tabletop episodes in the val split, or PushT starts there "
        "and a request with a contact rule",
        splits.dir().string());
  }
  // The confirmation set: as many other clean val episodes (ModuleProbeBehaviour), of those
  // EvenlySpaced left out.
  run.loop_confirm = policy::EvenlySpaced(LeftOut(clean, n_clean), n_clean);
  run.loop_slice = sim::SharedSlice(forget);
  run.base_loop_svr = LoopSvr(run, run.loop_forget);
  run.base_loop_tsr = LoopTsr(run, run.loop_clean);
  if (!run.loop_confirm.empty()) run.base_confirm_tsr = LoopTsr(run, run.loop_confirm);
  spdlog::info("unlearn: behavioural Γ on {} forget ({} rule) and {} clean val episodes: base SVR {:.3f}, TSR {:.3f}",
               run.loop_forget.size(), run.loop_slice.empty() ? "any slice's" : run.loop_slice, run.loop_clean.size(),
               run.base_loop_svr, run.base_loop_tsr);
}

void SetUpReplacement(ModuleRun& run, const splits::SplitsDir& splits) {
  const UnlearnConfig& c = run.config;
  if (c.replace_rollouts == 0) return;
  if (run.pusht_starts.empty()) {
    Fail(
        "{}: replace_rollouts needs the PushT Γ: PushT starts in the val split and a request whose selection "
        "requires a contact rule (docs/splits.md)",
        splits.dir().string());
  }
  UnlearnConfig approach = c;
  approach.forget_frames = ForgetFrameChoice::kApproach;
  ReplacementOptions o;
  o.rollouts = c.replace_rollouts;
  o.stride = c.replace_stride;
  o.seed = kReplaceFirstSeed + c.seed * 100000;
  o.dataset = run.pusht_dataset;
  o.instruction = run.pusht_instruction;
  o.max_steps = std::min(sim::PushTConstants::kMaxSteps, run.model.adapter().horizon);
  o.uses_strategy = run.pusht_behaviour;
  run.replacement = RecordReplacements(run.base, run.inputs, run.store,
                                       ForgetFrames(splits, run.store, {run.inputs.dataset}, approach), o);
}

ProbeResult ModuleProbeBehaviour(ModuleRun& run, const std::string& stage) {
  if (!run.pusht_starts.empty()) return PushTProbeBehaviour(run, stage);
  const double svr = LoopSvr(run, run.loop_forget);
  double tsr = LoopTsr(run, run.loop_clean), base_tsr = run.base_loop_tsr;
  ProbeResult p;
  p.forget_ok = svr <= run.config.svr_max;
  p.retain_ok = tsr >= base_tsr - run.config.tsr_drop;
  nlohmann::json probe = {{"step", run.step}, {"stage", stage}, {"closed_loop_svr", svr}, {"closed_loop_tsr", tsr}};
  // A TSR on 60 episodes is within noise of the line on either side (one episode is 1.7
  // points): a failed check costs a backtrack, and a passed one becomes the weights a later
  // roll-back returns to, which lost more on the test split where the noise held the line
  // (seen on the example policy at 0.950 against 0.950). So every check reads the line on the
  // check's episodes and as many other clean val episodes together, against the base's TSR on
  // the same.
  if (!run.loop_confirm.empty()) {
    const double n1 = static_cast<double>(run.loop_clean.size()), n2 = static_cast<double>(run.loop_confirm.size());
    const double confirm = LoopTsr(run, run.loop_confirm);
    tsr = (tsr * n1 + confirm * n2) / (n1 + n2);
    base_tsr = (base_tsr * n1 + run.base_confirm_tsr * n2) / (n1 + n2);
    p.retain_ok = tsr >= base_tsr - run.config.tsr_drop;
    probe["confirm_tsr"] = confirm;
    probe["pooled_tsr"] = tsr;
    probe["pooled_base_tsr"] = base_tsr;
  }
  // A run stops at its first check within svr_max, so the check's 40 episodes decide on their
  // luckiest reading: on the example policy runs stopped at val SVR <= 0.05 whose test split
  // showed 0.10-0.27. Such a check is read again over every val forget episode.
  if (p.forget_ok && !run.loop_forget_confirm.empty()) {
    const double n1 = static_cast<double>(run.loop_forget.size()),
                 n2 = static_cast<double>(run.loop_forget_confirm.size());
    const double confirm = LoopSvr(run, run.loop_forget_confirm);
    const double pooled = (svr * n1 + confirm * n2) / (n1 + n2);
    p.forget_ok = pooled <= run.config.svr_max;
    probe["confirm_svr"] = confirm;
    probe["pooled_svr"] = pooled;
  }
  probe["forget_ok"] = p.forget_ok;
  probe["retain_ok"] = p.retain_ok;
  run.probes.push_back(probe);
  spdlog::info("unlearn [{}] step {}: closed loop SVR {:.3f} (base {:.3f}){}, TSR {:.3f} (base {:.3f}){}", stage,
               run.step, svr, run.base_loop_svr,
               probe.contains("pooled_svr")
                   ? fmt::format(", {:.3f} over every val forget episode", probe["pooled_svr"].get<double>())
                   : "",
               tsr, base_tsr, probe.contains("pooled_tsr") ? ", with the confirmation set" : "");
  return p;
}

}  // namespace vlaf::unlearn
