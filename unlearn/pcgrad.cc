#include "unlearn/pcgrad.h"

#include <algorithm>

#include "util/error.h"

namespace vlaf::unlearn {

using torch::Tensor;

Tensor PcGrad(const std::vector<Tensor>& tasks, std::mt19937_64& rng) {
  if (tasks.empty()) Fail("PCGrad: no task gradients");
  Tensor sum = torch::zeros_like(tasks[0]);
  for (size_t i = 0; i < tasks.size(); ++i) {
    std::vector<size_t> others;
    for (size_t j = 0; j < tasks.size(); ++j) {
      if (j != i) others.push_back(j);
    }
    std::shuffle(others.begin(), others.end(), rng);
    Tensor g = tasks[i].clone();
    for (size_t j : others) {
      const double dot = torch::dot(g, tasks[j]).item<double>();
      const double norm2 = torch::dot(tasks[j], tasks[j]).item<double>();
      if (dot < 0 && norm2 > 0) g -= (dot / norm2) * tasks[j];
    }
    sum += g;
  }
  return sum;
}

Tensor Flatten(const std::vector<Tensor>& grads, const std::vector<Tensor>& params) {
  std::vector<Tensor> parts;
  for (size_t i = 0; i < params.size(); ++i) {
    parts.push_back(grads[i].defined() ? grads[i].reshape({-1}) : torch::zeros({params[i].numel()}));
  }
  return torch::cat(parts);
}

void SetGradients(const std::vector<Tensor>& params, const Tensor& flat) {
  int64_t at = 0;
  for (const Tensor& p : params) {
    const Tensor slice = flat.narrow(0, at, p.numel()).view(p.sizes());
    if (p.grad().defined()) {
      p.mutable_grad().copy_(slice);
    } else {
      p.mutable_grad() = slice.clone();
    }
    at += p.numel();
  }
  if (at != flat.numel()) Fail("PCGrad: {} gradient values for {} parameter values", flat.numel(), at);
}

Tensor ObjectiveGradient(const Tensor& loss, const std::vector<Tensor>& params) {
  return Flatten(torch::autograd::grad({loss}, params, {}, true, false, true), params);
}

void CombinedGradientStep(const std::vector<Tensor>& tasks, const std::vector<Tensor>& params, bool pcgrad, double clip,
                          std::mt19937_64& rng, torch::optim::Optimizer& optimizer) {
  if (tasks.empty()) Fail("unlearn: every objective is switched off");
  Tensor g = tasks[0];
  if (pcgrad) {
    g = PcGrad(tasks, rng);
  } else {
    for (size_t i = 1; i < tasks.size(); ++i) g = g + tasks[i];
  }
  SetGradients(params, g);
  torch::nn::utils::clip_grad_norm_(params, clip);
  optimizer.step();
}

void CombinedStep(const std::vector<Tensor>& losses, const std::vector<Tensor>& params, bool pcgrad, double clip,
                  std::mt19937_64& rng, torch::optim::Optimizer& optimizer) {
  std::vector<Tensor> tasks;
  for (const Tensor& loss : losses) {
    if (loss.defined()) tasks.push_back(ObjectiveGradient(loss, params));
  }
  CombinedGradientStep(tasks, params, pcgrad, clip, rng, optimizer);
}

}  // namespace vlaf::unlearn
