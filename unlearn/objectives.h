// The unlearning objectives on action-token logits (torch-side). Every function takes logits
// [B, A, V] (row a predicts action token a) and, where it needs them, targets [B, A] int64 ids,
// and returns a scalar averaged over the B x A tokens unless it says otherwise. The θ0 logits
// are the base policy's on the same batch, computed without gradients.
#pragma once

#include <torch/torch.h>

#include "policy/model.h"

namespace vlaf::unlearn {

// Each action token's cross-entropy [B, A] (one-hot targets).
torch::Tensor TokenCrossEntropy(const torch::Tensor& logits, const torch::Tensor& targets);

// CE(p_θ, y): the mean token cross-entropy (one-hot targets, as the audit's CE).
torch::Tensor ActionCrossEntropy(const torch::Tensor& logits, const torch::Tensor& targets);

// The forget loss with its guard: each token's cross-entropy, clamped at `ceiling` (no gradient
// from tokens past it), averaged. Gradient *ascent* maximises it.
torch::Tensor GuardedForgetLoss(const torch::Tensor& logits, const torch::Tensor& targets, double ceiling);

// KL(p || q) per token over the vocabulary, averaged; p from `p_logits`, q from `q_logits`.
// `ceiling` > 0 clamps each token's KL there (the mismatch guard).
torch::Tensor TokenKl(const torch::Tensor& p_logits, const torch::Tensor& q_logits, double ceiling = 0);

// L_retain = CE(p_θ, y) + β KL(p_θ0 || p_θ) on D_r (equation 1 of the paper).
torch::Tensor RetainLoss(const torch::Tensor& logits, const torch::Tensor& base_logits, const torch::Tensor& targets,
                         double beta);

// L_feat = ||h^V_θ - h^V_θ0||² + γ ||h^P_θ - h^P_θ0||², each the squared distance per token
// averaged over tokens and feature dimensions (so the weight does not scale with the width).
torch::Tensor FeatureLoss(const policy::ModelFeatures& features, const policy::ModelFeatures& base, double gamma);

// NPO (Zhang et al. 2024): -(2/β) mean_i log σ(-β (log p_θ(y_i|x_i) - log p_θ0(y_i|x_i))), with
// log p(y|x) the sum of the action tokens' log-probabilities (averaged over the B examples).
torch::Tensor NpoLoss(const torch::Tensor& logits, const torch::Tensor& base_logits, const torch::Tensor& targets,
                      double beta);

}  // namespace vlaf::unlearn
