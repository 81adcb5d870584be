// The policy's Linear layer: torch::nn::Linear's maths, parameters ("weight" [out, in], "bias"
// [out]) and initialisation, plus a capture point for per-example gradients. LibTorch's C++
// modules have no forward hooks, and triage needs each selected layer's input and output to
// form per-example gradients from one batched backward pass (LoGra).
#pragma once

#include <torch/torch.h>

#include <vector>

namespace vlaf::policy {

// What a capturing layer records, in forward-call order. The caller owns it, attaches it with
// LinearImpl::capture, and detaches and clears it; outputs have retain_grad() set, so after a
// backward pass outputs[i].grad() is the loss's gradient with respect to that output.
struct LinearCapture {
  std::vector<torch::Tensor> inputs, outputs;
};

struct LinearImpl : torch::nn::Module {
  LinearImpl(int in, int out, bool bias = true);
  // x [..., in] -> [..., out].
  torch::Tensor forward(const torch::Tensor& x);

  torch::Tensor weight, bias;  // bias undefined when built without one
  LinearCapture* capture = nullptr;
};
TORCH_MODULE(Linear);

}  // namespace vlaf::policy
