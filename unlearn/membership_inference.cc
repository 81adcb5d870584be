#include "unlearn/membership_inference.h"

#include <algorithm>
#include <cmath>

#include "policy/frame_batches.h"
#include "policy/scoring.h"
#include "unlearn/objectives.h"
#include "util/error.h"
#include "util/rank_statistics.h"

namespace vlaf::unlearn {

MembershipScores ScoreMembership(policy::Checkpoint& model, const store::Store& store,
                                 const std::vector<uint64_t>& episodes, const std::set<uint32_t>& datasets, int frames,
                                 double min_k) {
  if (!(min_k > 0 && min_k <= 1)) Fail("membership inference: min_k {} is not in (0, 1]", min_k);
  const policy::Encoders enc = policy::EncodersFor(model, store);
  const bool was_training = model.model->is_training();
  model.model->eval();
  auto params = model.model->parameters();
  std::vector<bool> required;
  for (torch::Tensor& p : params) required.push_back(p.requires_grad()), p.set_requires_grad(true);
  MembershipScores s;
  for (uint64_t e : episodes) {
    const std::vector<policy::FrameExample> all = policy::EpisodeFrames(store, {e}, datasets);
    if (all.empty()) Fail("{}: episode {} has no frames of the policy's datasets", store.dir().string(), e);
    const std::vector<policy::FrameExample> ex = policy::EvenlySpacedFrames(all, static_cast<size_t>(frames));
    std::vector<size_t> index(ex.size());
    for (size_t i = 0; i < ex.size(); ++i) index[i] = i;
    policy::Batch batch = policy::MakeBatch(store, ex, index.data(), ex.size(), enc);
    const policy::BatchTensors t = policy::AsTensors(batch, enc, model.config.action_dim);
    const torch::Tensor ce =
        TokenCrossEntropy(model.model->forward(t.images, t.instruction, t.actions, t.state), t.actions).reshape({-1});
    const torch::Tensor mean = ce.mean();
    const auto grads = torch::autograd::grad({mean}, params, {}, false, false, true);
    double squared = 0;
    for (const torch::Tensor& g : grads) {
      if (g.defined()) squared += g.pow(2).sum().item<double>();
    }
    // min-k%: the lowest log-probabilities are the highest cross-entropies.
    const int64_t kept = std::max<int64_t>(1, static_cast<int64_t>(std::ceil(min_k * static_cast<double>(ce.numel()))));
    const double lowest = std::get<0>(torch::topk(ce.detach(), kept)).mean().item<double>();
    s.mean_ce.push_back(mean.item<double>());
    s.loss.push_back(-s.mean_ce.back());
    s.min_k.push_back(-lowest);
    s.grad_norm.push_back(-std::sqrt(squared));
  }
  for (size_t i = 0; i < params.size(); ++i) params[i].set_requires_grad(required[i]);
  if (was_training) model.model->train();
  return s;
}

MembershipAuc AttackAuc(const MembershipScores& members, const MembershipScores& non_members) {
  auto auc = [&](const std::vector<double>& m, const std::vector<double>& n) {
    std::vector<double> score = m;
    score.insert(score.end(), n.begin(), n.end());
    std::vector<bool> label(score.size(), false);
    std::fill(label.begin(), label.begin() + static_cast<std::ptrdiff_t>(m.size()), true);
    return RocAuc(score, label);
  };
  return {auc(members.loss, non_members.loss), auc(members.min_k, non_members.min_k),
          auc(members.grad_norm, non_members.grad_norm)};
}

}  // namespace vlaf::unlearn
