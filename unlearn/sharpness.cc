#include "unlearn/sharpness.h"

#include <cmath>

#include "util/error.h"

namespace vlaf::unlearn {

using torch::Tensor;

namespace {

// The gradient of `loss` over every one of `params`, each one's requires_grad put back after.
std::vector<Tensor> AllGradients(std::vector<Tensor>& params, const std::function<Tensor()>& loss) {
  std::vector<bool> had;
  for (Tensor& p : params) {
    had.push_back(p.requires_grad());
    p.requires_grad_(true);
  }
  auto reset = [&] {
    for (size_t i = 0; i < params.size(); ++i) params[i].requires_grad_(had[i]);
  };
  std::vector<Tensor> g;
  try {
    g = torch::autograd::grad({loss()}, params, {}, false, false, true);
  } catch (...) {
    reset();
    throw;
  }
  reset();
  return g;
}

}  // namespace

RelearnShift::RelearnShift(policy::VlaModel& model, double rho, const std::function<Tensor()>& relearn)
    : params_(model->parameters()) {
  if (!(rho > 0)) Fail("sharpness: rho {} is not positive", rho);
  const std::vector<Tensor> grads = AllGradients(params_, relearn);
  double sq = 0;
  for (const Tensor& g : grads) {
    if (g.defined()) sq += g.pow(2).sum().item<double>();
  }
  if (sq == 0) return;
  const double scale = -rho / std::sqrt(sq);
  torch::NoGradGuard no_grad;
  for (size_t i = 0; i < params_.size(); ++i) {
    before_.push_back(params_[i].clone());
    if (grads[i].defined()) params_[i].add_(grads[i], scale);
  }
  norm_ = rho;
}

RelearnShift::~RelearnShift() {
  torch::NoGradGuard no_grad;
  for (size_t i = 0; i < before_.size(); ++i) params_[i].copy_(before_[i]);
}

}  // namespace vlaf::unlearn
