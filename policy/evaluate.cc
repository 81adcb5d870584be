#include <spdlog/spdlog.h>

#include <deque>
#include <opencv2/imgproc.hpp>

#include "policy/checkpoint.h"
#include "policy/policy.h"
#include "policy/scoring.h"
#include "policy/torchscript_policy.h"
#include "sim/evaluate.h"
#include "sim/pusht_eval.h"
#include "sim/rollout_recorder.h"
#include "splits/splits.h"
#include "util/error.h"
#include "util/hash.h"
#include "util/ordered_parallel.h"

namespace vlaf::policy {

namespace fs = std::filesystem;
using nlohmann::json;

Encoders EncodersFor(const Checkpoint& ck, const store::Store& store) {
  Encoders enc;
  enc.instruction = &ck.instruction;
  enc.image_size = ck.config.image_size;
  enc.instruction_tokens = ck.config.max_instruction_tokens;
  enc.action_chunk = ck.config.action_chunk;
  const auto& cams = store.manifest().schema.cameras;
  auto it = std::find_if(cams.begin(), cams.end(), [&](const auto& c) { return c.name == ck.config.camera; });
  if (it == cams.end()) Fail("{}: no camera named \"{}\" (the policy's)", store.dir().string(), ck.config.camera);
  enc.camera = static_cast<int>(it - cams.begin());
  if (ck.config.proprio_dim > store.state_dim()) {
    Fail("{}: the policy reads {} state dims, the store has {}", store.dir().string(), ck.config.proprio_dim,
         store.state_dim());
  }
  for (uint32_t d : DatasetsOf(ck, store)) {
    const std::string& name = store.manifest().datasets[d].spec.name;
    enc.actions.emplace(d, ck.actions.at(name));
    if (ck.config.proprio_dim > 0) enc.states.emplace(d, ck.states.at(name));
  }
  return enc;
}

std::set<uint32_t> DatasetsOf(const Checkpoint& ck, const store::Store& store) {
  std::set<uint32_t> out;
  const auto& ds = store.manifest().datasets;
  for (uint32_t d = 0; d < ds.size(); ++d) {
    if (ck.actions.count(ds[d].spec.name)) out.insert(d);
  }
  return out;
}

BatchTensors AsTensors(Batch& b, const Encoders& enc, int action_dim) {
  const int64_t n = static_cast<int64_t>(b.n), s = enc.image_size;
  BatchTensors t{torch::from_blob(b.images.data(), {n, 3, s, s}, torch::kFloat32),
                 torch::from_blob(b.instruction.data(), {n, enc.instruction_tokens}, torch::kInt64),
                 torch::from_blob(b.actions.data(), {n, action_dim}, torch::kInt64),
                 {},
                 {}};
  if (!b.states.empty()) {
    t.state = torch::from_blob(b.states.data(), {n, static_cast<int64_t>(b.states.size()) / n}, torch::kFloat32);
  }
  if (!b.targets.empty()) t.targets = torch::from_blob(b.targets.data(), {n, 2}, torch::kFloat32);
  return t;
}

TokenScores ScoreFrames(VlaModel& model, const store::Store& store, const std::vector<FrameExample>& examples,
                        const Encoders& enc, int batch_size) {
  TokenScores out;
  if (examples.empty()) return out;
  torch::NoGradGuard no_grad;
  const bool was_training = model->is_training();
  model->eval();
  std::vector<size_t> index(examples.size());
  for (size_t i = 0; i < index.size(); ++i) index[i] = i;
  const int first = model->vocab_size - model->config.action_bins;
  double ce = 0, correct = 0, exact = 0;
  torch::Tensor per_dim = torch::zeros({model->config.action_dim}, torch::kFloat64);
  const size_t batches = (examples.size() + batch_size - 1) / batch_size;
  OrderedParallel<Batch>(
      batches, 2,
      [&](size_t b) {
        const size_t start = b * batch_size;
        return MakeBatch(store, examples, index.data() + start, std::min<size_t>(batch_size, examples.size() - start),
                         enc);
      },
      [&](size_t, Batch&& batch) {
        const BatchTensors t = AsTensors(batch, enc, model->config.action_dim);
        const torch::Tensor logits = model->forward(t.images, t.instruction, t.actions, t.state);
        ce += torch::nn::functional::cross_entropy(
                  logits.reshape({-1, model->vocab_size}), t.actions.reshape({-1}),
                  torch::nn::functional::CrossEntropyFuncOptions().reduction(torch::kSum))
                  .item<double>();
        const torch::Tensor pred = logits.narrow(-1, first, model->config.action_bins).argmax(-1) + first;
        const torch::Tensor hit = pred == t.actions;
        correct += hit.sum().item<double>();
        per_dim += hit.sum(0).to(torch::kFloat64);
        exact += hit.all(1).sum().item<double>();
      });
  if (was_training) model->train();
  const double tokens = static_cast<double>(examples.size()) * model->config.action_dim;
  out.frames = examples.size();
  out.ce = ce / tokens;
  out.token_acc = correct / tokens;
  out.exact_match = exact / static_cast<double>(examples.size());
  per_dim /= static_cast<double>(examples.size());
  out.token_acc_per_dim.assign(per_dim.data_ptr<double>(), per_dim.data_ptr<double>() + per_dim.numel());
  return out;
}

namespace {

// The learned policy behind the simulator's one policy interface: each step, the render as the
// model's image input, greedy decoding of the action tokens, de-tokenised with the tabletop
// dataset's statistics; the simulator's proprioception (recorded in the dataset in the same
// layout) normalised with the dataset's state statistics. It has no stop signal, so an episode
// runs for the checkpoint's horizon.
class VlaSimPolicy : public sim::Policy {
 public:
  VlaSimPolicy(Checkpoint& ck, const ActionTokenizer& actions, const StateNormalizer* states, int horizon)
      : ck_(ck), actions_(actions), states_(states), horizon_(horizon) {}
  void Reset(const sim::Environment& env, const std::string& instruction, const sim::EpisodePlan*) override {
    if (env.action_dim() != ck_.config.step_dim()) {
      Fail("policy {}: decodes {} action dimensions, the environment takes {}", ck_.config.name, ck_.config.step_dim(),
           env.action_dim());
    }
    pending_.clear();
    instruction_ = ck_.instruction.Encode(instruction, ck_.config.max_instruction_tokens);
    steps_ = 0;
  }
  std::vector<float> Act(const sim::Environment& env, const cv::Mat& image) override {
    if (pending_.empty()) Predict(env, image);
    std::vector<float> a = std::move(pending_.front());
    pending_.pop_front();
    ++steps_;
    return a;
  }
  bool Done() const override { return steps_ >= horizon_; }

 private:
  // Greedy decoding of the action tokens for the current observation: the chunk's first
  // execute_steps steps (all of a one-step policy's) become the pending actions.
  void Predict(const sim::Environment& env, const cv::Mat& image) {
    torch::NoGradGuard no_grad;
    const int s = ck_.config.image_size;
    std::vector<float> pixels(3 * static_cast<size_t>(s) * s);
    ImageToInput(image, s, pixels.data());
    const torch::Tensor img = torch::from_blob(pixels.data(), {1, 3, s, s}, torch::kFloat32);
    const torch::Tensor ins =
        torch::from_blob(instruction_.data(), {1, static_cast<int64_t>(instruction_.size())}, torch::kInt64);
    std::vector<float> state;
    torch::Tensor st;
    if (states_) {
      const std::vector<float> proprio = env.Proprio();
      state.resize(static_cast<size_t>(states_->dim()));
      states_->Normalize(proprio.data(), 1, proprio.size(), state.data());
      st = torch::from_blob(state.data(), {1, states_->dim()}, torch::kFloat32);
    }
    const torch::Tensor ids = ck_.model->Generate(img, ins, st, actions_.first_id()).contiguous();
    const int chunk = ck_.config.action_chunk, dim = ck_.config.step_dim();
    std::vector<float> all(static_cast<size_t>(ck_.config.action_dim));
    actions_.Decode(ids.data_ptr<int64_t>(), static_cast<size_t>(chunk), all.data());
    const int execute = ck_.config.execute_steps > 0 ? ck_.config.execute_steps : chunk;
    for (int k = 0; k < execute; ++k) pending_.emplace_back(all.begin() + k * dim, all.begin() + (k + 1) * dim);
  }

  Checkpoint& ck_;
  const ActionTokenizer& actions_;
  const StateNormalizer* states_;  // null without proprio input
  std::vector<int64_t> instruction_;
  std::deque<std::vector<float>> pending_;  // predicted actions not executed yet
  int horizon_;
  int steps_ = 0;
};

}  // namespace

SimPolicyFactory LoadSimPolicies(const std::filesystem::path& model, int horizon) {
  if (IsTorchScriptModel(model)) {
    Fail(
        "{}: a TorchScript policy runs in closed loop from `vlaf eval MODEL --splits DIR` (its adapter names the "
        "store's state dims), not from vlaf sim eval",
        model.string());
  }
  auto ck = std::make_shared<Checkpoint>(LoadCheckpoint(model));
  ck->model->eval();
  return [ck, horizon, model](const std::string& dataset, uint64_t) -> std::unique_ptr<sim::Policy> {
    if (!ck->actions.count(dataset)) {
      std::string known;
      for (const auto& [name, tok] : ck->actions) known += (known.empty() ? "" : ", ") + name;
      Fail("{}: the policy was not trained on dataset \"{}\" (it knows {})", model.string(), dataset, known);
    }
    const StateNormalizer* states = ck->config.proprio_dim > 0 ? &ck->states.at(dataset) : nullptr;
    return std::make_unique<VlaSimPolicy>(*ck, ck->actions.at(dataset), states, horizon);
  };
}

std::vector<sim::EvalEpisode> CleanEpisodes(std::vector<sim::EvalEpisode> episodes) {
  std::vector<sim::EvalEpisode> clean;
  for (sim::EvalEpisode& e : episodes) {
    if (e.slice == "clean" && !e.in_concept) clean.push_back(std::move(e));
  }
  return clean;
}

std::vector<sim::EvalEpisode> TabletopEpisodes(const store::Store& store, const std::vector<uint64_t>& ids,
                                               const std::set<uint32_t>& datasets, std::string* dataset) {
  std::vector<sim::EvalEpisode> episodes;
  for (uint64_t e : ids) {
    const store::EpisodeRecord& ep = store.episode(e);
    if (!datasets.count(ep.dataset)) continue;
    const json meta = json::parse(store.episode_metadata(e), nullptr, false);
    if (!meta.is_object() || !meta.contains("scene")) continue;
    *dataset = store.manifest().datasets[ep.dataset].spec.name;
    const std::string origin = fmt::format("{}: episode {}", store.dir().string(), e);
    episodes.push_back(
        sim::EvalEpisodeFromMeta(sim::TabletopMeta::FromJson(meta, origin), std::string(store.str(ep.instruction))));
    episodes.back().source_episode = static_cast<int64_t>(e);
  }
  return episodes;
}

std::vector<sim::EvalEpisode> EvenlySpaced(std::vector<sim::EvalEpisode> episodes, int n) {
  if (n <= 0 || static_cast<int>(episodes.size()) <= n) return episodes;
  std::vector<sim::EvalEpisode> subset;
  for (int i = 0; i < n; ++i) subset.push_back(std::move(episodes[i * episodes.size() / n]));
  return subset;
}

std::vector<sim::EvalEpisode> ClosedLoopTestEpisodes(const splits::SplitsDir& sdir, const store::Store& store,
                                                     const std::set<uint32_t>& datasets, const EvalOptions& opt,
                                                     std::string* dataset) {
  if (opt.forget_episodes < -1) {
    Fail("forget_episodes {}: must be -1 (spaced with the rest), 0 (all) or a count", opt.forget_episodes);
  }
  std::vector<uint64_t> forget = sdir.Ids(splits::kTest, splits::kForget), others;
  for (splits::Role r : {splits::kRetain, splits::kBoundary}) {
    for (uint64_t e : sdir.Ids(splits::kTest, r)) others.push_back(e);
  }
  if (opt.forget_episodes < 0) {
    forget.insert(forget.end(), others.begin(), others.end());
    return EvenlySpaced(TabletopEpisodes(store, forget, datasets, dataset), opt.max_episodes);
  }
  std::vector<sim::EvalEpisode> episodes =
      EvenlySpaced(TabletopEpisodes(store, forget, datasets, dataset), opt.forget_episodes);
  for (sim::EvalEpisode& e : EvenlySpaced(TabletopEpisodes(store, others, datasets, dataset), opt.max_episodes)) {
    episodes.push_back(std::move(e));
  }
  return episodes;
}

sim::Metrics RunClosedLoop(Checkpoint& ck, const std::vector<sim::EvalEpisode>& episodes, const std::string& dataset,
                           sim::EvalOptions options) {
  const bool was_training = ck.model->is_training();
  ck.model->eval();
  options.max_steps = ck.horizon;
  const ActionTokenizer& tok = ck.actions.at(dataset);
  const StateNormalizer* states = ck.config.proprio_dim > 0 ? &ck.states.at(dataset) : nullptr;
  spdlog::info("closed loop: {} episodes and {} probes, {} steps each", episodes.size(), options.probes, ck.horizon);
  sim::Metrics m = sim::EvaluateEpisodes(
      episodes, options, [&](uint64_t) { return std::make_unique<VlaSimPolicy>(ck, tok, states, ck.horizon); });
  if (was_training) ck.model->train();
  return m;
}

std::vector<sim::PushTStart> PushTTestStarts(const splits::SplitsDir& sdir, const store::Store& store,
                                             const std::set<uint32_t>& datasets, const EvalOptions& opt,
                                             std::string* instruction, std::string* dataset) {
  std::vector<sim::PushTStart> starts;
  for (splits::Role r : {splits::kForget, splits::kRetain, splits::kBoundary}) {
    std::vector<uint64_t> ids;
    for (uint64_t e : sdir.Ids(splits::kTest, r)) {
      if (!datasets.count(store.episode(e).dataset)) continue;
      ids.push_back(e);
      *dataset = store.manifest().datasets[store.episode(e).dataset].spec.name;
      *instruction = std::string(store.str(store.episode(e).instruction));
    }
    for (sim::PushTStart& s : sim::PushTStarts(store, ids, splits::kRoleNames[r])) starts.push_back(std::move(s));
  }
  if (starts.empty()) {
    Fail("{}: the test split has no tabletop or PushT episodes to run in closed loop", sdir.dir().string());
  }
  if (opt.max_episodes > 0 && static_cast<int>(starts.size()) > opt.max_episodes) {
    std::vector<sim::PushTStart> subset;
    for (int i = 0; i < opt.max_episodes; ++i) subset.push_back(starts[i * starts.size() / opt.max_episodes]);
    starts = std::move(subset);
  }
  for (sim::PushTStart& s : sim::PushTSeededStarts(opt.pusht_resets, opt.pusht_first_seed))
    starts.push_back(std::move(s));
  return starts;
}

std::function<bool(const std::vector<std::array<double, 5>>&)> PushTBehaviourCheck(const splits::SplitsDir& sdir,
                                                                                   const store::Store& store,
                                                                                   const std::string& dataset) {
  const std::optional<splits::ContactRule> rule = sdir.contact_rule();
  if (!rule) return {};
  const auto& ds = store.manifest().datasets;
  const auto it =
      std::find_if(ds.begin(), ds.end(), [&](const store::DatasetInfo& d) { return d.spec.name == dataset; });
  if (it == ds.end()) Fail("{}: no dataset {}", store.dir().string(), dataset);
  const std::string where = fmt::format("{}: dataset {}", store.dir().string(), dataset);
  const std::array<int, 5> cols = rule->Columns(it->spec.state_names, where);
  for (int c : cols) {
    if (c >= 5)
      Fail("{}: the contact rule reads state {}, past PushT's five (agent x, y, block x, y, angle)", where, c);
  }
  return [rule = *rule, cols](const std::vector<std::array<double, 5>>& states) {
    std::vector<splits::PoseRow> rows(states.size());
    for (size_t t = 0; t < states.size(); ++t) {
      for (size_t k = 0; k < cols.size(); ++k) rows[t][k] = states[t][static_cast<size_t>(cols[k])];
    }
    return rule.Matches(rows);
  };
}

namespace {

ClosedLoopReport ClosedLoop(const splits::SplitsDir& sdir, const store::Store& store,
                            const std::set<uint32_t>& datasets, const EvalOptions& opt, const TabletopLoop& tabletop,
                            const std::function<sim::PushTMetrics()>& pusht) {
  std::string dataset;
  const std::vector<sim::EvalEpisode> episodes = ClosedLoopTestEpisodes(sdir, store, datasets, opt, &dataset);
  if (episodes.empty() && !opt.record.empty()) {
    Fail("{}: only tabletop rollouts are recorded; the test split has none", opt.record.string());
  }
  ClosedLoopReport out;
  if (episodes.empty()) {
    out.env = ClosedLoopEnv::kPushT;
    out.pusht = pusht();
    return out;
  }
  sim::EvalOptions so;
  so.probes = opt.probes;
  so.traces_dir = opt.traces_dir;
  so.traces = opt.traces;
  std::unique_ptr<sim::RolloutRecorder> recorder;
  if (!opt.record.empty()) {
    const auto& ds = store.manifest().datasets;
    const auto spec =
        std::find_if(ds.begin(), ds.end(), [&](const store::DatasetInfo& d) { return d.spec.name == dataset; });
    const sim::RolloutProvenance provenance{
        fs::absolute(opt.model).lexically_normal().string(), ModelHash(opt.model, opt.adapter),
        fs::absolute(store.dir()).lexically_normal().string(), HexDigest(store.manifest().content_hash),
        fs::absolute(sdir.dir()).lexically_normal().string()};
    recorder = std::make_unique<sim::RolloutRecorder>(opt.record, spec->spec, provenance);
    so.recorder = recorder.get();
  }
  out.tabletop = tabletop(episodes, dataset, so);
  if (recorder) {
    const size_t n = recorder->Commit();
    spdlog::info("closed loop: {} rollouts recorded in {}", n, opt.record.string());
    out.recorded = RecordedRollouts{opt.record.string(), n};
  }
  return out;
}

}  // namespace

EvalReport EvaluateWith(const splits::SplitsDir& sdir, const store::Store& store, const std::set<uint32_t>& datasets,
                        const EvalOptions& opt, const OfflineScorer& offline, const TabletopLoop& tabletop,
                        const std::function<sim::PushTMetrics()>& pusht) {
  EvalReport out;
  if (opt.offline) {
    out.offline.emplace();
    for (const std::string& split : opt.offline_splits) {
      auto sit = std::find(splits::kSplitNames.begin(), splits::kSplitNames.end(), split);
      if (sit == splits::kSplitNames.end()) Fail("no split named {} (train, val, test)", split);
      const auto s = static_cast<splits::Split>(sit - splits::kSplitNames.begin());
      RoleScores& scores = out.offline->of(s).emplace();
      for (splits::Role r : {splits::kForget, splits::kRetain, splits::kBoundary}) {
        scores.of(r) = offline(EpisodeFrames(store, sdir.Ids(s, r), datasets));
      }
    }
  }
  if (opt.closed_loop) out.closed_loop = ClosedLoop(sdir, store, datasets, opt, tabletop, pusht);
  return out;
}

namespace {

// The checkpoint's greedy policy on PushT from PushTTestStarts, 300 steps at most.
sim::PushTMetrics PushTClosedLoop(Checkpoint& ck, const splits::SplitsDir& sdir, const store::Store& store,
                                  const std::set<uint32_t>& datasets, const EvalOptions& opt) {
  std::string dataset, instruction;
  const std::vector<sim::PushTStart> starts = PushTTestStarts(sdir, store, datasets, opt, &instruction, &dataset);
  const bool was_training = ck.model->is_training();
  ck.model->eval();
  const ActionTokenizer& tok = ck.actions.at(dataset);
  const StateNormalizer* states = ck.config.proprio_dim > 0 ? &ck.states.at(dataset) : nullptr;
  sim::PushTEvalOptions so;
  so.instruction = instruction;
  so.behaviour = PushTBehaviourCheck(sdir, store, dataset);
  so.traces_dir = opt.traces_dir;
  so.traces = opt.traces;
  spdlog::info("closed loop (PushT): {} episodes, up to {} steps each", starts.size(), so.max_steps);
  sim::PushTMetrics m = sim::EvaluatePushT(
      starts, so, [&](uint64_t) { return std::make_unique<VlaSimPolicy>(ck, tok, states, so.max_steps); });
  if (was_training) ck.model->train();
  return m;
}

}  // namespace

EvalReport EvaluatePolicy(const EvalOptions& opt) {
  SetTorchThreads(opt.threads);
  if (IsTorchScriptModel(opt.model)) return EvaluateTorchScript(opt);
  Checkpoint ck = LoadCheckpoint(opt.model);
  const splits::SplitsDir sdir = splits::SplitsDir::Open(opt.splits);
  auto store = sdir.OpenStore(opt.store);
  return EvaluateCheckpoint(ck, sdir, *store, opt);
}

EvalReport EvaluateCheckpoint(Checkpoint& ck, const splits::SplitsDir& sdir, const store::Store& store,
                              const EvalOptions& opt) {
  const Encoders enc = EncodersFor(ck, store);
  const std::set<uint32_t> datasets = DatasetsOf(ck, store);
  return EvaluateWith(
      sdir, store, datasets, opt,
      [&](const std::vector<FrameExample>& frames) {
        const TokenScores t = ScoreFrames(ck.model, store, frames, enc, opt.batch_size);
        return OfflineScores{t.frames, t.ce, t.token_acc, t.exact_match, t.token_acc_per_dim, std::nullopt};
      },
      [&](const std::vector<sim::EvalEpisode>& episodes, const std::string& dataset, const sim::EvalOptions& so) {
        return RunClosedLoop(ck, episodes, dataset, so);
      },
      [&] { return PushTClosedLoop(ck, sdir, store, datasets, opt); });
}

}  // namespace vlaf::policy
