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

std::vector<RelearnPoint> RelearnCurve(const policy::Checkpoint& start, const RelearnData& data,
                                       const RelearnSettings& s, uint64_t seed) {
  if (data.attack.empty()) Fail("relearning attack: no frames to fine-tune on");
  policy::Checkpoint model = policy::CloneCheckpoint(start);
  policy::Encoders enc = policy::EncodersFor(model, *data.store);
  const bool locate = model.config.locate_loss > 0 && data.grasp_targets;
  if (locate) enc.grasp_targets = data.grasp_targets;
  const torch::Tensor soft = policy::SoftTargets(model.config, model.model->vocab_size);
  std::vector<RelearnPoint> curve = {MeasureRelearn(model, data, 0)};
  auto params = model.model->parameters();
  for (torch::Tensor& p : params) p.set_requires_grad(true);
  std::unique_ptr<torch::optim::Optimizer> optimizer;
  if (s.optimizer == "sgd") {
    optimizer = std::make_unique<torch::optim::SGD>(params, torch::optim::SGDOptions(s.lr).momentum(0.9));
  } else {
    optimizer = std::make_unique<torch::optim::AdamW>(params, torch::optim::AdamWOptions(s.lr).weight_decay(0));
  }
  std::mt19937_64 rng(seed);
  model.model->train();
  int step = 0;
  for (int target : s.steps) {
    for (; step < target; ++step) {
      policy::Batch batch = DrawBatch(data, enc, s, rng);
      const policy::BatchTensors t = policy::AsTensors(batch, enc, model.config.action_dim);
      policy::ModelFeatures features;
      torch::Tensor loss = policy::ActionLoss(
          model.model->forward(t.images, t.instruction, t.actions, t.state, &features), t.actions, soft);
      if (locate) {
        loss = loss + model.config.locate_loss *
                          policy::LocateLoss(model.model->vision->Locate(features.vision, t.instruction), t.targets);
      }
      optimizer->zero_grad();
      loss.backward();
      torch::nn::utils::clip_grad_norm_(params, kClipNorm);
      optimizer->step();
    }
    curve.push_back(MeasureRelearn(model, data, step));
    spdlog::info("relearn: step {}: SVR {:.3f}, TSR {:.3f}, V token acc {:.3f}", step, curve.back().svr,
                 curve.back().tsr, curve.back().forget_token_acc);
  }
  return curve;
}

}  // namespace vlaf::unlearn
