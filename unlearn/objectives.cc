#include "unlearn/objectives.h"

namespace vlaf::unlearn {

namespace F = torch::nn::functional;
using torch::Tensor;

Tensor TokenCrossEntropy(const Tensor& logits, const Tensor& targets) {
  const int64_t vocab = logits.size(-1);
  return F::cross_entropy(logits.reshape({-1, vocab}), targets.reshape({-1}),
                          F::CrossEntropyFuncOptions().reduction(torch::kNone))
      .reshape(targets.sizes());
}

Tensor ActionCrossEntropy(const Tensor& logits, const Tensor& targets) {
  return TokenCrossEntropy(logits, targets).mean();
}

Tensor GuardedForgetLoss(const Tensor& logits, const Tensor& targets, double ceiling) {
  return TokenCrossEntropy(logits, targets).clamp_max(ceiling).mean();
}

Tensor TokenKl(const Tensor& p_logits, const Tensor& q_logits, double ceiling) {
  const Tensor log_p = torch::log_softmax(p_logits, -1), log_q = torch::log_softmax(q_logits, -1);
  Tensor kl = (log_p.exp() * (log_p - log_q)).sum(-1);
  if (ceiling > 0) kl = kl.clamp_max(ceiling);
  return kl.mean();
}

Tensor RetainLoss(const Tensor& logits, const Tensor& base_logits, const Tensor& targets, double beta) {
  Tensor loss = ActionCrossEntropy(logits, targets);
  if (beta > 0) loss = loss + beta * TokenKl(base_logits, logits);
  return loss;
}

Tensor FeatureLoss(const policy::ModelFeatures& f, const policy::ModelFeatures& base, double gamma) {
  auto distance = [](const Tensor& a, const Tensor& b) { return (a - b).pow(2).mean(); };
  return distance(f.vision, base.vision) + gamma * distance(f.projector, base.projector);
}

Tensor NpoLoss(const Tensor& logits, const Tensor& base_logits, const Tensor& targets, double beta) {
  const int64_t b = targets.size(0);
  const Tensor lp = -TokenCrossEntropy(logits, targets).reshape({b, -1}).sum(1);
  const Tensor lp0 = -TokenCrossEntropy(base_logits, targets).reshape({b, -1}).sum(1);
  return -(2.0 / beta) * F::logsigmoid(-beta * (lp - lp0)).mean();
}

}  // namespace vlaf::unlearn
