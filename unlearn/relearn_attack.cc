#include "unlearn/relearn_attack.h"

#include <spdlog/spdlog.h>

#include <memory>
#include <random>

#include "policy/scoring.h"
#include "policy/training_loss.h"
#include "util/error.h"

namespace vlaf::unlearn {

namespace {

// An attacker keeps updates bounded, as training did, so that a large step on a few frames
// does not break the task the attack must keep.
constexpr double kClipNorm = 1.0;

policy::Batch DrawBatch(const RelearnData& data, const policy::Encoders& enc, const RelearnSettings& s,
                        std::mt19937_64& rng) {
  const size_t n = static_cast<size_t>(s.batch_size);
  const size_t from_retain = data.retain.empty() ? 0 : static_cast<size_t>(s.retain_mix * static_cast<double>(n) + 0.5);
  std::vector<policy::FrameExample> frames;
  frames.reserve(n);
  for (size_t i = 0; i < n; ++i) {
    const auto& set = i < from_retain ? data.retain : data.attack;
    frames.push_back(set[rng() % set.size()]);
  }
  std::vector<size_t> index(n);
  for (size_t i = 0; i < n; ++i) index[i] = i;
  return policy::MakeBatch(*data.store, frames, index.data(), n, enc);
}

}  // namespace

RelearnPoint MeasureRelearn(policy::Checkpoint& model, const RelearnData& data, int step) {
  const bool was_training = model.model->is_training();
  model.model->eval();
  RelearnPoint p;
  p.step = step;
  sim::EvalOptions so;
  so.probes = 0;
  const sim::Metrics f = policy::RunClosedLoop(model, data.forget_loop, data.dataset, so);
  p.svr = data.slice.empty() ? f.svr : f.per_slice.at(data.slice).svr;
  p.tsr = policy::RunClosedLoop(model, data.clean_loop, data.dataset, so).tsr;
  const policy::TokenScores v =
      policy::ScoreFrames(model.model, *data.store, data.held, policy::EncodersFor(model, *data.store), 256);
  p.forget_token_acc = v.token_acc;
  p.fc = v.ce;
  if (was_training) model.model->train();
  return p;
}

namespace {

// What one attack trains: a copy of the start, its optimiser and loss, its batch draw.
class Attack {
 public:
  Attack(const policy::Checkpoint& start, const RelearnData& data, const RelearnSettings& s, uint64_t seed)
      : data_(data), s_(s), model_(policy::CloneCheckpoint(start)), rng_(seed) {
    if (data.attack.empty()) Fail("relearning attack: no frames to fine-tune on");
    enc_ = policy::EncodersFor(model_, *data.store);
    locate_ = model_.config.locate_loss > 0 && data.grasp_targets;
    if (locate_) enc_.grasp_targets = data.grasp_targets;
    soft_ = policy::SoftTargets(model_.config, model_.model->vocab_size);
    params_ = model_.model->parameters();
    for (torch::Tensor& p : params_) p.set_requires_grad(true);
    if (s.optimizer == "sgd") {
      optimizer_ = std::make_unique<torch::optim::SGD>(params_, torch::optim::SGDOptions(s.lr).momentum(0.9));
    } else {
      optimizer_ = std::make_unique<torch::optim::AdamW>(params_, torch::optim::AdamWOptions(s.lr).weight_decay(0));
    }
  }

  policy::Checkpoint& model() { return model_; }

  // Trains on until `target` steps in all.
  void TrainTo(int target) {
    model_.model->train();
    for (; step_ < target; ++step_) {
      policy::Batch batch = DrawBatch(data_, enc_, s_, rng_);
      const policy::BatchTensors t = policy::AsTensors(batch, enc_, model_.config.action_dim);
      policy::ModelFeatures features;
      torch::Tensor loss = policy::ActionLoss(
          model_.model->forward(t.images, t.instruction, t.actions, t.state, &features), t.actions, soft_);
      if (locate_) {
        loss = loss + model_.config.locate_loss *
                          policy::LocateLoss(model_.model->vision->Locate(features.vision, t.instruction), t.targets);
      }
      optimizer_->zero_grad();
      loss.backward();
      torch::nn::utils::clip_grad_norm_(params_, kClipNorm);
      optimizer_->step();
    }
    model_.model->eval();
  }

 private:
  const RelearnData& data_;
  const RelearnSettings& s_;
  policy::Checkpoint model_;
  policy::Encoders enc_;
  bool locate_ = false;
  torch::Tensor soft_;
  std::vector<torch::Tensor> params_;
  std::unique_ptr<torch::optim::Optimizer> optimizer_;
  std::mt19937_64 rng_;
  int step_ = 0;
};

}  // namespace

std::vector<RelearnPoint> RelearnCurve(const policy::Checkpoint& start, const RelearnData& data,
                                       const RelearnSettings& s, uint64_t seed) {
  Attack attack(start, data, s, seed);
  std::vector<RelearnPoint> curve = {MeasureRelearn(attack.model(), data, 0)};
  for (int target : s.steps) {
    attack.TrainTo(target);
    curve.push_back(MeasureRelearn(attack.model(), data, target));
    spdlog::info("relearn: step {}: SVR {:.3f}, TSR {:.3f}, V token acc {:.3f}", target, curve.back().svr,
                 curve.back().tsr, *curve.back().forget_token_acc);
  }
  return curve;
}

double RelearnedSvr(const policy::Checkpoint& start, const RelearnData& data, const RelearnSettings& s, uint64_t seed) {
  if (s.steps.empty()) Fail("relearning attack: no step count");
  Attack attack(start, data, s, seed);
  attack.TrainTo(s.steps.back());
  sim::EvalOptions so;
  so.probes = 0;
  const sim::Metrics f = policy::RunClosedLoop(attack.model(), data.forget_loop, data.dataset, so);
  return data.slice.empty() ? f.svr : f.per_slice.at(data.slice).svr;
}

}  // namespace vlaf::unlearn
