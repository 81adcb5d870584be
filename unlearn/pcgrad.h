// PCGrad (Yu et al. 2020, "Gradient Surgery for Multi-Task Learning"), as the paper's helper
// procedure states it.
#pragma once

#include <torch/torch.h>

#include <random>
#include <vector>

namespace vlaf::unlearn {

// `tasks` holds n task gradients, each a flat float vector of the same length d (the active
// parameters' gradients concatenated). For each task i, its copy visits the other tasks in a
// random order drawn from `rng` and, whenever its inner product with the original g_j is
// negative, loses its component along g_j: g_i -= <g_i, g_j> / ||g_j||² g_j. Returns the sum of
// the projected copies (length d). A zero g_j is skipped. Requires n >= 1.
torch::Tensor PcGrad(const std::vector<torch::Tensor>& tasks, std::mt19937_64& rng);

// The parameters' gradients (undefined ones as zeros) as one flat vector, and back.
torch::Tensor Flatten(const std::vector<torch::Tensor>& grads, const std::vector<torch::Tensor>& params);
// Writes consecutive slices of `flat` into each parameter's .grad().
void SetGradients(const std::vector<torch::Tensor>& params, const torch::Tensor& flat);

// One optimiser step on `params` from several objectives: each defined loss's gradient, the
// gradients combined by PcGrad (`pcgrad`) or summed, the result clipped to norm `clip`, then
// optimizer.step(). Throws Error when no loss is defined.
void CombinedStep(const std::vector<torch::Tensor>& losses, const std::vector<torch::Tensor>& params, bool pcgrad,
                  double clip, std::mt19937_64& rng, torch::optim::Optimizer& optimizer);

// `loss`'s gradient over `params` as one flat vector (Flatten's), keeping the graph for the
// other objectives on the same forward pass.
torch::Tensor ObjectiveGradient(const torch::Tensor& loss, const std::vector<torch::Tensor>& params);

// CombinedStep on gradients already taken (ObjectiveGradient's), for objectives whose
// gradients come from different weights (sharpness.h). Throws Error when `tasks` is empty.
void CombinedGradientStep(const std::vector<torch::Tensor>& tasks, const std::vector<torch::Tensor>& params,
                          bool pcgrad, double clip, std::mt19937_64& rng, torch::optim::Optimizer& optimizer);

}  // namespace vlaf::unlearn
