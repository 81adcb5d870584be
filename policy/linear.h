// The policy's Linear layer: torch::nn::Linear's maths, parameters ("weight" [out, in], "bias"
// [out]) and initialisation, plus a capture point for per-example gradients and an optional
// LoRA adapter. LibTorch's C++ modules have no forward hooks, and triage needs each selected
// layer's input and output to form per-example gradients from one batched backward pass
// (LoGra); unlearning puts adapters on selected layers, as peft does in Python.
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

struct LoraOptions {
  int rank = 16;
  double alpha = 16;
  double dropout = 0.05;  // on the adapter's input, in training mode only
};

struct LinearImpl : torch::nn::Module {
  LinearImpl(int in, int out, bool bias = true);
  // x [..., in] -> [..., out]; with an adapter, x Wᵀ + b + (alpha / rank) dropout(x) Aᵀ Bᵀ.
  torch::Tensor forward(const torch::Tensor& x);

  // Adds a LoRA adapter (Hu et al. 2022): A [rank, in] drawn as peft draws it
  // (kaiming_uniform, a = sqrt(5)) from torch's generator, B [out, rank] zero, so the layer's
  // output is unchanged until B is trained. A and B require gradients. They are not registered
  // parameters: checkpoints keep the base weights only, and unlearn/ saves adapters apart.
  // Requires no adapter on the layer yet and rank >= 1.
  void AddLora(const LoraOptions& options);
  bool has_lora() const { return lora_a.defined(); }
  // Folds the adapter into the weight (W += (alpha / rank) B A) and removes it. The layer's
  // output is the adapter forward's (in eval mode) up to rounding. Requires an adapter.
  void MergeLora();

  torch::Tensor weight, bias;  // bias undefined when built without one
  LinearCapture* capture = nullptr;
  torch::Tensor lora_a, lora_b;  // undefined without an adapter
  double lora_scale = 0, lora_dropout = 0;
};
TORCH_MODULE(Linear);

}  // namespace vlaf::policy
