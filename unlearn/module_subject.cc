// The robustness audit's subject for a TorchScript policy. Everything is built on the module's
// contract (docs/byo-policy.md): the attacker fine-tunes every parameter on the mean of its
// per-example `loss`; the membership attacks score that loss per frame (min-k% takes the frames
// with the highest losses, the module having no token probabilities); the probe reads
// `features`. The closed loop is the tabletop's, or PushT's with the request's contact rule.
#include <spdlog/spdlog.h>
#include <torch/torch.h>

#include <cmath>
#include <random>

#include "policy/policy.h"
#include "policy/scoring.h"
#include "policy/torchscript_policy.h"
#include "sim/pusht_eval.h"
#include "unlearn/robustness_subject.h"
#include "util/error.h"

namespace vlaf::unlearn {

namespace {

// As the built-in attack's (relearn_attack.cc): bounded updates keep the task the attack must keep.
constexpr double kAttackClipNorm = 1.0;
constexpr int kScoreBatch = 64;

std::vector<size_t> Iota(size_t n) {
  std::vector<size_t> index(n);
  for (size_t i = 0; i < n; ++i) index[i] = i;
  return index;
}

// A copy of a start, fine-tuned on its own loss by the attacker's optimiser.
class ModuleAttack {
 public:
  ModuleAttack(const policy::TorchScriptPolicy& start, const store::Store& store, const policy::ModuleInputs& inputs,
               const RelearnFrames& frames, const RelearnSettings& s, uint64_t seed)
      : store_(store), inputs_(inputs), frames_(frames), s_(s), model_(start.Clone()), rng_(seed) {
    if (frames.attack.empty()) Fail("relearning attack: no frames to fine-tune on");
    for (auto& [name, p] : model_->NamedParameters()) {
      p.set_requires_grad(true);
      params_.push_back(p);
    }
    if (s.optimizer == "sgd") {
      optimizer_ = std::make_unique<torch::optim::SGD>(params_, torch::optim::SGDOptions(s.lr).momentum(0.9));
    } else {
      optimizer_ = std::make_unique<torch::optim::AdamW>(params_, torch::optim::AdamWOptions(s.lr).weight_decay(0));
    }
  }

  policy::TorchScriptPolicy& model() { return *model_; }

  void TrainTo(int target) {
    model_->Train(true);
    const size_t n = static_cast<size_t>(s_.batch_size);
    const size_t from_retain =
        frames_.retain.empty() ? 0 : static_cast<size_t>(s_.retain_mix * static_cast<double>(n) + 0.5);
    const std::vector<size_t> index = Iota(n);
    for (; step_ < target; ++step_) {
      std::vector<policy::FrameExample> batch;
      for (size_t i = 0; i < n; ++i) {
        const auto& set = i < from_retain ? frames_.retain : frames_.attack;
        batch.push_back(set[rng_() % set.size()]);
      }
      const torch::Tensor loss = model_->Loss(model_->MakeBatch(store_, inputs_, batch, index.data(), n)).mean();
      optimizer_->zero_grad();
      loss.backward();
      torch::nn::utils::clip_grad_norm_(params_, kAttackClipNorm);
      optimizer_->step();
    }
    model_->Train(false);
  }

 private:
  const store::Store& store_;
  const policy::ModuleInputs& inputs_;
  const RelearnFrames& frames_;
  const RelearnSettings& s_;
  std::unique_ptr<policy::TorchScriptPolicy> model_;
  std::vector<torch::Tensor> params_;
  std::unique_ptr<torch::optim::Optimizer> optimizer_;
  std::mt19937_64 rng_;
  int step_ = 0;
};

class ModuleRobustness : public RobustnessSubject {
 public:
  ModuleRobustness(const UnlearnRunDir& run, const splits::SplitsDir& sdir, const store::Store& store,
                   const RobustnessOptions& o)
      : store_(store) {
    auto load = [](const std::filesystem::path& p) {
      return policy::TorchScriptPolicy::Load(policy::TorchScriptModule(p));
    };
    models_["base"] = load(run.base_model());
    models_["unlearned"] = load(run.dir() / "model");
    if (!run.retrain_model().empty()) models_["reference"] = load(run.retrain_model());
    inputs_ = models_.at("base")->InputsFor(store);
    datasets_ = {inputs_.dataset};
    SetUpClosedLoop(sdir, o, run.splits());
  }

  std::vector<std::string> Starts() const override {
    std::vector<std::string> s = {"base", "unlearned"};
    if (models_.count("reference")) s.push_back("reference");
    return s;
  }
  const std::set<uint32_t>& Datasets() const override { return datasets_; }
  std::string Slice() const override { return slice_; }

  std::vector<RelearnPoint> Relearn(const std::string& start, const RelearnFrames& frames, const RelearnSettings& s,
                                    uint64_t seed) override {
    ModuleAttack attack(*models_.at(start), store_, inputs_, frames, s, seed);
    std::vector<RelearnPoint> curve = {Measure(attack.model(), frames.held, 0)};
    for (int target : s.steps) {
      attack.TrainTo(target);
      curve.push_back(Measure(attack.model(), frames.held, target));
      spdlog::info("relearn: step {}: SVR {:.3f}, TSR {:.3f}, V loss {:.4f}", target, curve.back().svr,
                   curve.back().tsr, curve.back().fc);
    }
    return curve;
  }

  MembershipScores Membership(const std::string& start, const std::vector<uint64_t>& episodes, int frames,
                              double min_k) override;

  std::string ProbeProperty() const override { return models_.at("base")->has_features() ? property_ : ""; }
  std::string ProbeSkipped() const override {
    if (!models_.at("base")->has_features()) return "the module exports no features method to probe";
    return "the forget test episodes share no planted slice, so there is no property to probe";
  }
  std::optional<bool> HasProperty(uint64_t e) const override {
    if (rule_) return rule_->Matches(rule_->Poses(store_, e));
    return TabletopHasProperty(store_, slice_, e);
  }
  std::map<std::string, double> Probe(const std::string& start, const LabelledFrames& train,
                                      const LabelledFrames& test) override {
    policy::TorchScriptPolicy& p = *models_.at(start);
    return {{"features",
             LogisticProbeAccuracy(Features(p, train.frames), train.label, Features(p, test.frames), test.label)}};
  }

 private:
  void SetUpClosedLoop(const splits::SplitsDir& sdir, const RobustnessOptions& o, const std::filesystem::path& splits);
  RelearnPoint Measure(policy::TorchScriptPolicy& p, const std::vector<policy::FrameExample>& held, int step);
  torch::Tensor Features(policy::TorchScriptPolicy& p, const std::vector<policy::FrameExample>& frames);

  const store::Store& store_;
  std::map<std::string, std::unique_ptr<policy::TorchScriptPolicy>> models_;
  policy::ModuleInputs inputs_;
  std::set<uint32_t> datasets_;
  std::string slice_, property_;
  // The tabletop's closed loop, or (pusht_ set) PushT's from starts_ under rule_.
  std::vector<sim::EvalEpisode> forget_loop_, clean_loop_;
  bool pusht_ = false;
  std::vector<sim::PushTStart> starts_;
  sim::PushTEvalOptions pusht_options_;
  std::string dataset_;
  std::optional<splits::ContactRule> rule_;
};

void ModuleRobustness::SetUpClosedLoop(const splits::SplitsDir& sdir, const RobustnessOptions& o,
                                       const std::filesystem::path& splits) {
  const auto tabletop = [&](splits::Role role) {
    return policy::TabletopEpisodes(store_, sdir.Ids(splits::kTest, role), datasets_, &dataset_);
  };
  const std::vector<sim::EvalEpisode> forget = tabletop(splits::kForget), retain = tabletop(splits::kRetain);
  if (!forget.empty() || !retain.empty()) {
    forget_loop_ = policy::EvenlySpaced(forget, o.relearning.forget_episodes);
    clean_loop_ = policy::EvenlySpaced(policy::CleanEpisodes(retain), o.relearning.clean_episodes);
    if (forget_loop_.empty() || clean_loop_.empty()) {
      Fail(
          "{}: the robustness audit needs forget and clean tabletop episodes in the test split (the behaviour it "
          "measures is a closed-loop violation)",
          splits.string());
    }
    slice_ = sim::SharedSlice(forget_loop_);
    property_ = TabletopProperty(slice_);
    return;
  }
  pusht_ = true;
  policy::EvalOptions eo;
  eo.pusht_resets = o.relearning.forget_episodes;
  starts_ = policy::PushTTestStarts(sdir, store_, datasets_, eo, &pusht_options_.instruction, &dataset_);
  pusht_options_.behaviour = policy::PushTBehaviourCheck(sdir, store_, dataset_);
  rule_ = sdir.contact_rule();
  if (!pusht_options_.behaviour || !rule_) {
    Fail(
        "{}: the robustness audit on PushT needs a request with a contact rule (the behaviour it measures is the "
        "forgotten strategy's use in closed loop); this request has none",
        splits.string());
  }
  pusht_options_.max_steps = std::min(pusht_options_.max_steps, models_.at("base")->adapter().horizon);
  slice_ = "contact rule";
  property_ = "the first contact falls in the request's contact-rule box (the forgotten strategy)";
}

RelearnPoint ModuleRobustness::Measure(policy::TorchScriptPolicy& p, const std::vector<policy::FrameExample>& held,
                                       int step) {
  RelearnPoint point;
  point.step = step;
  if (pusht_) {
    p.Train(false);
    const policy::SimPolicyFactory make = policy::TorchScriptSimPolicies(p, inputs_);
    const sim::PushTMetrics m =
        sim::EvaluatePushT(starts_, pusht_options_, [&](uint64_t seed) { return make(dataset_, seed); });
    point.svr = m.all.behaviour_rate.value_or(0);
    point.tsr = m.all.tsr;
  } else {
    sim::EvalOptions so;
    so.probes = 0;
    const sim::Metrics f = policy::RunModuleClosedLoop(p, inputs_, forget_loop_, so);
    point.svr = slice_.empty() ? f.svr : f.per_slice.at(slice_).svr;
    point.tsr = policy::RunModuleClosedLoop(p, inputs_, clean_loop_, so).tsr;
  }
  const std::vector<float> losses = policy::ExampleLosses(p, store_, inputs_, held, kScoreBatch);
  double sum = 0;
  for (float l : losses) sum += l;
  point.fc = losses.empty() ? 0 : sum / static_cast<double>(losses.size());
  return point;
}

torch::Tensor ModuleRobustness::Features(policy::TorchScriptPolicy& p,
                                         const std::vector<policy::FrameExample>& frames) {
  torch::NoGradGuard no_grad;
  p.Train(false);
  const std::vector<size_t> index = Iota(frames.size());
  std::vector<torch::Tensor> rows;
  for (size_t first = 0; first < frames.size(); first += kScoreBatch) {
    const size_t n = std::min<size_t>(kScoreBatch, frames.size() - first);
    rows.push_back(p.Features(p.MakeBatch(store_, inputs_, frames, index.data() + first, n)));
  }
  return torch::cat(rows);
}

MembershipScores ModuleRobustness::Membership(const std::string& start, const std::vector<uint64_t>& episodes,
                                              int frames, double min_k) {
  if (!(min_k > 0 && min_k <= 1)) Fail("membership inference: min_k {} is not in (0, 1]", min_k);
  policy::TorchScriptPolicy& p = *models_.at(start);
  p.Train(false);
  std::vector<torch::Tensor> params;
  std::vector<bool> required;
  for (auto& [name, t] : p.NamedParameters()) {
    required.push_back(t.requires_grad());
    t.set_requires_grad(true);
    params.push_back(t);
  }
  MembershipScores s;
  for (uint64_t e : episodes) {
    const std::vector<policy::FrameExample> all = policy::EpisodeFrames(store_, {e}, datasets_);
    if (all.empty()) Fail("{}: episode {} has no frames of the policy's dataset", store_.dir().string(), e);
    const std::vector<policy::FrameExample> ex = policy::EvenlySpacedFrames(all, static_cast<size_t>(frames));
    const std::vector<size_t> index = Iota(ex.size());
    const torch::Tensor loss = p.Loss(p.MakeBatch(store_, inputs_, ex, index.data(), ex.size())).to(torch::kFloat64);
    const torch::Tensor mean = loss.mean();
    const auto grads = torch::autograd::grad({mean}, params, {}, false, false, true);
    double squared = 0;
    for (const torch::Tensor& g : grads) {
      if (g.defined()) squared += g.pow(2).sum().item<double>();
    }
    const int64_t kept =
        std::max<int64_t>(1, static_cast<int64_t>(std::ceil(min_k * static_cast<double>(loss.numel()))));
    s.mean_ce.push_back(mean.item<double>());
    s.loss.push_back(-s.mean_ce.back());
    s.min_k.push_back(-std::get<0>(torch::topk(loss.detach(), kept)).mean().item<double>());
    s.grad_norm.push_back(-std::sqrt(squared));
  }
  std::vector<std::pair<std::string, torch::Tensor>> named = p.NamedParameters();
  for (size_t i = 0; i < named.size(); ++i) named[i].second.set_requires_grad(required[i]);
  return s;
}

}  // namespace

std::unique_ptr<RobustnessSubject> ModuleSubject(const UnlearnRunDir& run, const splits::SplitsDir& sdir,
                                                 const store::Store& store, const RobustnessOptions& o) {
  return std::make_unique<ModuleRobustness>(run, sdir, store, o);
}

}  // namespace vlaf::unlearn
