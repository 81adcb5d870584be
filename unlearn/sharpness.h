// Sharpness-aware forgetting (Fan et al. 2025, "Towards LLM unlearning resilient to relearning
// attacks: a sharpness-aware minimization perspective"), torch-side and internal to unlearn/.
// An edit that only hides a behaviour sits where one short fine-tune on the forgotten data
// brings it back. Taking the forget terms' gradient at θ + ε, where ε is the first-order
// relearning step of norm ρ, instead of at θ, makes the edit lower the forget objective's worst
// case over that ball: min_θ max_{|ε| <= ρ} L_forget(θ + ε).
#pragma once

#include <torch/torch.h>

#include <functional>
#include <vector>

#include "policy/model.h"

namespace vlaf::unlearn {

// While alive, every parameter of `model` (the frozen ones too: a relearning attacker
// fine-tunes them all) is moved by ε = -ρ ∇relearn / |∇relearn|, the steepest first-order
// step of norm ρ down `relearn`, a loss that relearning lowers (on a forget batch: the forget
// CE and the mismatch KL to θ0). `relearn` computes that loss from the model's current weights;
// it is called once, with every parameter requiring gradients, and each parameter's
// requires_grad is put back before the move. The destructor puts back copies of the weights
// taken before the move, so θ is bit for bit what it was. Requires rho > 0 (Throws Error). A
// zero gradient moves nothing. Not thread-safe; nothing else may write the model's parameters
// while this is alive.
class RelearnShift {
 public:
  RelearnShift(policy::VlaModel& model, double rho, const std::function<torch::Tensor()>& relearn);
  ~RelearnShift();
  RelearnShift(const RelearnShift&) = delete;
  RelearnShift& operator=(const RelearnShift&) = delete;

  // |ε|: rho, or 0 when the gradient was zero.
  double norm() const { return norm_; }

 private:
  std::vector<torch::Tensor> params_, before_;
  double norm_ = 0;
};

}  // namespace vlaf::unlearn
