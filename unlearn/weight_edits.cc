#include "unlearn/weight_edits.h"

#include "util/error.h"

namespace vlaf::unlearn {

int64_t SsdDampen(std::vector<torch::Tensor>& params, const std::vector<torch::Tensor>& forget,
                  const std::vector<torch::Tensor>& full, double lambda, double alpha) {
  if (forget.size() != params.size() || full.size() != params.size()) Fail("SSD: one importance per parameter");
  torch::NoGradGuard no_grad;
  int64_t dampened = 0;
  for (size_t i = 0; i < params.size(); ++i) {
    const torch::Tensor selected = forget[i] > alpha * full[i];
    const torch::Tensor beta = (lambda * full[i] / forget[i].clamp_min(1e-30)).clamp_max(1.0);
    params[i].mul_(torch::where(selected, beta, torch::ones_like(beta)));
    dampened += selected.sum().item<int64_t>();
  }
  return dampened;
}

std::vector<torch::Tensor> SaliencyMask(const std::vector<torch::Tensor>& grads, double sparsity) {
  if (!(sparsity > 0 && sparsity <= 1)) Fail("SalUn: sparsity must be in (0, 1], got {}", sparsity);
  std::vector<torch::Tensor> flat;
  for (const torch::Tensor& g : grads) flat.push_back(g.abs().reshape({-1}));
  const torch::Tensor all = torch::cat(flat);
  const int64_t keep = std::max<int64_t>(1, static_cast<int64_t>(sparsity * static_cast<double>(all.numel())));
  const torch::Tensor threshold = std::get<0>(torch::topk(all, keep)).min();
  std::vector<torch::Tensor> mask;
  for (const torch::Tensor& g : grads) mask.push_back((g.abs() >= threshold).to(torch::kFloat32));
  return mask;
}

}  // namespace vlaf::unlearn
