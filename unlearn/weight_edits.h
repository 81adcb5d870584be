// The two baselines' weight-level rules, on plain tensors so they can be checked by hand.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <vector>

namespace vlaf::unlearn {

// The batch keys of the estimates behind the two edits (SSD's importances, SalUn's mask): from
// here on, disjoint from every step's key, so estimating draws none of the steps' batches.
inline constexpr uint64_t kEstimateKey = uint64_t{1} << 41;

// SSD (Foster et al. 2024, selective synaptic dampening): for each weight whose forget-set
// importance exceeds alpha times its full-data importance, multiply it by
// min(lambda * I_D / I_f, 1). `forget` and `full` hold the importances (diagonal Fisher) of
// each tensor in `params`, same shapes. Edits `params` in place; returns how many weights were
// dampened.
int64_t SsdDampen(std::vector<torch::Tensor>& params, const std::vector<torch::Tensor>& forget,
                  const std::vector<torch::Tensor>& full, double lambda, double alpha);

// SalUn's saliency mask (Fan et al. 2024): 1 where |g| is among the `sparsity` share of largest
// magnitudes over all tensors together (ties at the threshold kept), else 0; float tensors of
// the gradients' shapes. Requires sparsity in (0, 1].
std::vector<torch::Tensor> SaliencyMask(const std::vector<torch::Tensor>& grads, double sparsity);

}  // namespace vlaf::unlearn
