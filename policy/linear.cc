#include "policy/linear.h"

#include <cmath>

#include "util/error.h"

namespace vlaf::policy {

LinearImpl::LinearImpl(int in, int out, bool with_bias) {
  weight = register_parameter("weight", torch::empty({out, in}));
  // torch::nn::Linear's default: kaiming_uniform_(a = sqrt(5)), i.e. U(-1/sqrt(in), 1/sqrt(in)),
  // and the same bound for the bias.
  const double bound = 1.0 / std::sqrt(static_cast<double>(in));
  torch::NoGradGuard no_grad;
  torch::nn::init::kaiming_uniform_(weight, std::sqrt(5.0));
  if (with_bias) bias = register_parameter("bias", torch::empty({out}).uniform_(-bound, bound));
}

torch::Tensor LinearImpl::forward(const torch::Tensor& x) {
  torch::Tensor y = torch::nn::functional::linear(x, weight, bias);
  if (lora_a.defined()) {
    const torch::Tensor in = is_training() && lora_dropout > 0 ? torch::dropout(x, lora_dropout, true) : x;
    y = y + lora_scale * torch::nn::functional::linear(torch::nn::functional::linear(in, lora_a), lora_b);
  }
  if (capture && y.requires_grad()) {
    y.retain_grad();
    capture->inputs.push_back(x);
    capture->outputs.push_back(y);
  }
  return y;
}

void LinearImpl::AddLora(const LoraOptions& o) {
  if (lora_a.defined()) Fail("policy: the layer already has a LoRA adapter");
  if (o.rank < 1) Fail("policy: LoRA rank must be at least 1, got {}", o.rank);
  torch::NoGradGuard no_grad;
  lora_a = torch::empty({o.rank, weight.size(1)});
  torch::nn::init::kaiming_uniform_(lora_a, std::sqrt(5.0));
  lora_a.set_requires_grad(true);
  lora_b = torch::zeros({weight.size(0), o.rank}).set_requires_grad(true);
  lora_scale = o.alpha / o.rank;
  lora_dropout = o.dropout;
}

void LinearImpl::MergeLora() {
  if (!lora_a.defined()) Fail("policy: no LoRA adapter to merge");
  {
    torch::NoGradGuard no_grad;
    weight.add_(lora_scale * torch::matmul(lora_b, lora_a));
  }
  lora_a = lora_b = torch::Tensor();
  lora_scale = lora_dropout = 0;
}

}  // namespace vlaf::policy
