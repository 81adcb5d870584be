#include "unlearn/feature_probe.h"

#include "policy/scoring.h"
#include "util/error.h"

namespace vlaf::unlearn {

namespace {

constexpr int kIterations = 300;
constexpr double kLearningRate = 0.05;
constexpr double kWeightDecay = 1e-3;

// [n, d] per layer: the features of `frames`, mean-pooled over patches.
std::map<std::string, torch::Tensor> PooledFeatures(policy::Checkpoint& model, const store::Store& store,
                                                    const std::vector<policy::FrameExample>& frames) {
  const policy::Encoders enc = policy::EncodersFor(model, store);
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> vision, projector;
  std::vector<size_t> index(frames.size());
  for (size_t i = 0; i < index.size(); ++i) index[i] = i;
  for (size_t first = 0; first < frames.size(); first += 128) {
    const size_t n = std::min<size_t>(128, frames.size() - first);
    policy::Batch batch = policy::MakeBatch(store, frames, index.data() + first, n, enc);
    const policy::BatchTensors t = policy::AsTensors(batch, enc, model.config.action_dim);
    policy::ModelFeatures f;
    model.model->forward(t.images, t.instruction, t.actions, t.state, &f);
    vision.push_back(f.vision.mean(1));
    projector.push_back(f.projector.mean(1));
  }
  return {{"vision", torch::cat(vision)}, {"projector", torch::cat(projector)}};
}

torch::Tensor Labels(const std::vector<bool>& label) {
  std::vector<float> y(label.begin(), label.end());
  return torch::tensor(y);
}

double Accuracy(const torch::Tensor& logits, const torch::Tensor& y) {
  return ((logits > 0).to(torch::kFloat) == y).to(torch::kFloat).mean().item<double>();
}

}  // namespace

double LogisticProbeAccuracy(const torch::Tensor& train, const std::vector<bool>& train_label,
                             const torch::Tensor& test, const std::vector<bool>& test_label) {
  if (train.size(0) == 0 || test.size(0) == 0) Fail("feature probe: no frames to train or test it on");
  const torch::Tensor x = train.to(torch::kFloat32), ytrain = Labels(train_label), ytest = Labels(test_label);
  const torch::Tensor mean = x.mean(0), sd = x.std(0).clamp_min(1e-6);
  const torch::Tensor a = (x - mean) / sd, b = (test.to(torch::kFloat32) - mean) / sd;
  torch::Tensor w = torch::zeros({a.size(1)}, torch::requires_grad());
  torch::Tensor bias = torch::zeros({1}, torch::requires_grad());
  torch::optim::Adam opt({w, bias}, torch::optim::AdamOptions(kLearningRate));
  for (int i = 0; i < kIterations; ++i) {
    const torch::Tensor loss =
        torch::binary_cross_entropy_with_logits(a.matmul(w) + bias, ytrain) + kWeightDecay * w.pow(2).sum();
    opt.zero_grad();
    loss.backward();
    opt.step();
  }
  torch::NoGradGuard no_grad;
  return Accuracy(b.matmul(w) + bias, ytest);
}

std::map<std::string, double> ProbeAccuracy(policy::Checkpoint& model, const store::Store& store,
                                            const LabelledFrames& train, const LabelledFrames& test) {
  if (train.frames.empty() || test.frames.empty()) Fail("feature probe: no frames to train or test it on");
  const bool was_training = model.model->is_training();
  model.model->eval();
  const auto xtrain = PooledFeatures(model, store, train.frames), xtest = PooledFeatures(model, store, test.frames);
  if (was_training) model.model->train();
  std::map<std::string, double> out;
  for (const auto& [layer, x] : xtrain) out[layer] = LogisticProbeAccuracy(x, train.label, xtest.at(layer), test.label);
  return out;
}

}  // namespace vlaf::unlearn
