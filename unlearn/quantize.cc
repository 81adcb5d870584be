#include "unlearn/quantize.h"

#include <cmath>

#include "util/error.h"

namespace vlaf::unlearn {

torch::Tensor QuantizeRtn(const torch::Tensor& w, int bits) {
  if (bits < 2 || bits > 16) Fail("quantize: bits must be in [2, 16], got {}", bits);
  const double levels = std::pow(2.0, bits - 1) - 1;
  const torch::Tensor flat = w.detach().reshape({w.size(0), -1});
  const torch::Tensor scale = flat.abs().amax(1, true) / levels;
  const torch::Tensor safe = torch::where(scale > 0, scale, torch::ones_like(scale));
  return (torch::round(flat / safe).clamp(-levels, levels) * scale).reshape(w.sizes());
}

int QuantizeWeights(torch::nn::Module& module, int bits) {
  torch::NoGradGuard no_grad;
  int n = 0;
  for (auto& p : module.named_parameters()) {
    const std::string& name = p.key();
    const bool is_weight = name == "weight" || (name.size() > 7 && name.compare(name.size() - 7, 7, ".weight") == 0);
    if (!is_weight || p.value().dim() < 2) continue;
    p.value().copy_(QuantizeRtn(p.value(), bits));
    ++n;
  }
  return n;
}

}  // namespace vlaf::unlearn
