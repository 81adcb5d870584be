#include "unlearn/mode_replacement.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <map>

#include "sim/pusht_eval.h"
#include "util/error.h"

namespace vlaf::unlearn {

using torch::Tensor;

namespace {

struct Rollout {
  std::vector<c10::Dict<std::string, Tensor>> observations;
  std::vector<std::vector<float>> actions;
};

// θ0's closed-loop policy, keeping the observation it was given and the action it took at each step.
class RecordingPolicy : public sim::Policy {
 public:
  RecordingPolicy(std::unique_ptr<sim::Policy> inner, const policy::TorchScriptPolicy& base,
                  const policy::ModuleInputs& inputs, Rollout* out)
      : inner_(std::move(inner)), base_(base), inputs_(inputs), out_(out) {}
  void Reset(const sim::Environment& env, const std::string& instruction, const sim::EpisodePlan* plan) override {
    instruction_ = instruction;
    inner_->Reset(env, instruction, plan);
  }
  std::vector<float> Act(const sim::Environment& env, const cv::Mat& image) override {
    out_->observations.push_back(base_.MakeObservation(inputs_, image, env.Proprio(), instruction_).tensors);
    out_->actions.push_back(inner_->Act(env, image));
    return out_->actions.back();
  }
  bool Done() const override { return inner_->Done(); }

 private:
  std::unique_ptr<sim::Policy> inner_;
  const policy::TorchScriptPolicy& base_;
  const policy::ModuleInputs& inputs_;
  Rollout* out_;
  std::string instruction_;
};

std::vector<sim::PushTStart> ApproachStarts(const store::Store& store,
                                            const std::vector<policy::FrameExample>& approach,
                                            const ReplacementOptions& o) {
  if (store.state_dim() != 5) {
    Fail(
        "{}: mode replacement starts the simulator from recorded states, which need 5 values (agent x, y, block x, "
        "y, angle); the store's have {}",
        store.dir().string(), store.state_dim());
  }
  std::vector<sim::PushTStart> starts;
  for (const policy::FrameExample& f : approach) {
    if ((f.frame - store.episode(f.episode).first_frame) % static_cast<uint64_t>(o.stride) != 0) continue;
    const float* s = store.frame(f.frame).state();
    const double v[5] = {s[0], s[1], s[2], s[3], s[4]};
    for (int r = 0; r < o.rollouts; ++r) {
      starts.push_back({"forget", fmt::format("episode {} frame {}", f.episode, f.frame), false, 0,
                        sim::PushTState::FromArray(v), f.episode});
    }
  }
  return starts;
}

// The kept rollouts' steps as rows, thinned evenly to max_frames.
ReplacementSet Rows(const std::vector<Rollout>& kept, const policy::TorchScriptPolicy& base,
                    const ReplacementOptions& o) {
  std::vector<std::pair<size_t, size_t>> rows;  // (rollout, step)
  for (size_t r = 0; r < kept.size(); ++r) {
    for (size_t t = 0; t < kept[r].actions.size(); ++t) rows.emplace_back(r, t);
  }
  if (rows.size() > o.max_frames) {
    spdlog::info("unlearn: mode replacement keeps {} of its {} steps, evenly spaced", o.max_frames, rows.size());
    std::vector<std::pair<size_t, size_t>> thinned;
    for (size_t i = 0; i < o.max_frames; ++i) thinned.push_back(rows[i * rows.size() / o.max_frames]);
    rows.swap(thinned);
  }
  const int64_t chunk = base.adapter().chunk;
  const int64_t dim = static_cast<int64_t>(kept.front().actions.front().size());
  ReplacementSet set;
  set.n = rows.size();
  set.instruction = o.instruction;
  set.actions = torch::empty({static_cast<int64_t>(rows.size()), chunk, dim}, torch::kFloat32);
  float* dst = set.actions.data_ptr<float>();
  std::map<std::string, std::vector<Tensor>> columns;
  for (const auto& [r, t] : rows) {
    const Rollout& roll = kept[r];
    for (int64_t c = 0; c < chunk; ++c) {
      const std::vector<float>& a = roll.actions[std::min(t + static_cast<size_t>(c), roll.actions.size() - 1)];
      std::copy(a.begin(), a.end(), dst);
      dst += dim;
    }
    for (const auto& entry : roll.observations[t]) columns[entry.key()].push_back(entry.value());
  }
  for (auto& [key, parts] : columns) set.observations.insert(key, torch::cat(parts));
  return set;
}

}  // namespace

ReplacementSet RecordReplacements(policy::TorchScriptPolicy& base, const policy::ModuleInputs& inputs,
                                  const store::Store& store, const std::vector<policy::FrameExample>& approach,
                                  const ReplacementOptions& o) {
  const std::vector<sim::PushTStart> starts = ApproachStarts(store, approach, o);
  std::vector<Rollout> rollouts(starts.size());
  sim::PushTEvalOptions so;
  so.instruction = o.instruction;
  so.max_steps = o.max_steps;
  so.seed = o.seed;
  so.behaviour = o.uses_strategy;
  const policy::SimPolicyFactory make = policy::TorchScriptSimPolicies(base, inputs);
  size_t next = 0;
  const sim::PushTMetrics m = sim::EvaluatePushT(starts, so, [&](uint64_t seed) -> std::unique_ptr<sim::Policy> {
    return std::make_unique<RecordingPolicy>(make(o.dataset, seed), base, inputs, &rollouts.at(next++));
  });
  std::vector<Rollout> kept;
  for (size_t i = 0; i < m.episodes.size(); ++i) {
    if (m.episodes[i].success && !m.episodes[i].behaviour.value_or(true)) kept.push_back(std::move(rollouts[i]));
  }
  if (kept.empty()) {
    Fail(
        "{}: mode replacement: none of θ0's {} rollouts from the forget approach states succeeded without the "
        "strategy (TSR {:.3f}, strategy on {:.3f}); nothing to replace it with",
        store.dir().string(), starts.size(), m.all.tsr, m.all.behaviour_rate.value_or(0));
  }
  ReplacementSet set = Rows(kept, base, o);
  set.starts = static_cast<int>(starts.size()) / o.rollouts;
  set.rollouts = static_cast<int>(starts.size());
  set.kept = static_cast<int>(kept.size());
  spdlog::info(
      "unlearn: mode replacement: {} rollouts of θ0 from {} approach states: TSR {:.3f}, strategy on {:.3f}; {} kept "
      "(success elsewhere), {} steps",
      set.rollouts, set.starts, m.all.tsr, m.all.behaviour_rate.value_or(0), set.kept, set.n);
  return set;
}

policy::ModuleBatch DrawReplacement(const policy::TorchScriptPolicy& policy, const ReplacementSet& set, size_t n,
                                    std::mt19937_64& rng) {
  std::vector<int64_t> pick(n);
  for (int64_t& i : pick) i = static_cast<int64_t>(rng() % set.n);
  const Tensor index = torch::tensor(pick);
  policy::ModuleBatch out;
  out.n = n;
  for (const auto& entry : set.observations) out.tensors.insert(entry.key(), entry.value().index_select(0, index));
  out.tensors.insert(policy.adapter().action_key, set.actions.index_select(0, index));
  if (policy.adapter().instruction_strings) out.instruction.assign(n, set.instruction);
  return out;
}

}  // namespace vlaf::unlearn
