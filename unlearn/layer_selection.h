// Which layers each stage edits (the paper's VISION_SELECT and LLM_SELECT helpers).
//
// Scores come from two gradients of the base policy: g_f of the forget loss on D_f and g_r of
// the retain loss on D_r, restricted to a unit's base weights (every parameter under its
// address).
//   ratio-aware φ(l) = ||g_f|| / (||θ_l|| + ε) · (1 - cos(g_f, g_r))^α   (vision, projector)
//   significance Sig(l) = ||g_f|| / (||g_r|| + ε)                          (backbone blocks)
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace vlaf::unlearn {

// The key of the batches layer selection draws (plus 1000 x the stage's index), apart from the
// steps' keys so selection never sees a step's batch.
inline constexpr uint64_t kSelectionKey = uint64_t{1} << 40;

inline constexpr double kSelectionEps = 1e-8;

struct LayerScore {
  std::string unit;
  double score = 0;
  double forget_grad_norm = 0, retain_grad_norm = 0, weight_norm = 0, cosine = 0;
};

// Scores `units` from per-parameter gradients and weights keyed by parameter name (a unit's
// parameters are those named "UNIT.*"). `significance` picks Sig, otherwise φ with exponent
// `alpha`. Throws Error when a unit has no parameter in `weights`.
std::vector<LayerScore> ScoreUnits(const std::vector<std::string>& units,
                                   const std::map<std::string, torch::Tensor>& weights,
                                   const std::map<std::string, torch::Tensor>& forget_grads,
                                   const std::map<std::string, torch::Tensor>& retain_grads, double alpha,
                                   bool significance);

// The selection rule: with tau > 0 the units scoring above tau (the best one when none does),
// otherwise the top k; sorted by descending score (ties by name).
std::vector<LayerScore> SelectUnits(std::vector<LayerScore> scores, int k, double tau);

nlohmann::json ToJson(const std::vector<LayerScore>& scores);

}  // namespace vlaf::unlearn
