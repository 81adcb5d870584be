#include "policy/linear.h"

#include <cmath>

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
  if (capture && y.requires_grad()) {
    y.retain_grad();
    capture->inputs.push_back(x);
    capture->outputs.push_back(y);
  }
  return y;
}

}  // namespace vlaf::policy
