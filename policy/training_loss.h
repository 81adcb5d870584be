// The base recipe's loss terms (torch-side): what `vlaf train` minimises, and what a
// relearning attacker who has the training code fine-tunes with.
#pragma once

#include <torch/torch.h>

#include "policy/config.h"

namespace vlaf::policy {

// The soft action targets of the recipe: one row per action bin over the `vocab` ids, a
// Gaussian of PolicyConfig::label_sigma_bins around the bin; undefined when that is 0 (one-hot).
torch::Tensor SoftTargets(const PolicyConfig& config, int vocab);

// Cross-entropy of the action logits [B, A, V] against the action ids [B, A], or against `soft`
// rows (one per action bin; PolicyConfig::label_sigma_bins) when it is defined.
torch::Tensor ActionLoss(const torch::Tensor& logits, const torch::Tensor& actions, const torch::Tensor& soft);

// Mean squared error of the located positions [B, 2] against the grasp targets [B, 2] over the
// rows that have a target (NaN rows have none); zero when none has (PolicyConfig::locate_loss).
torch::Tensor LocateLoss(const torch::Tensor& located, const torch::Tensor& targets);

}  // namespace vlaf::policy
