// Round-to-nearest weight quantization, the audit's deployment check: does forgotten behaviour
// come back when the unlearned policy is quantized (Zhang et al. 2024, "Catastrophic failure
// of LLM unlearning via quantization")?
#pragma once

#include <torch/torch.h>

namespace vlaf::unlearn {

// Symmetric per-output-channel quantization of `w` (dim 0 is the channel: a Linear's output
// row, an embedding's token row, a convolution's output filter) to `bits` in [2, 16]: scale =
// max|w_channel| / (2^(bits-1) - 1), w' = round(w / scale) * scale. Returns the dequantized
// float tensor. A zero channel stays zero.
torch::Tensor QuantizeRtn(const torch::Tensor& w, int bits);

// Replaces every parameter named "weight" with two or more dimensions (Linear, embedding and
// convolution weights; not biases, norms, LoRA adapters or positions) by its QuantizeRtn. Returns how many were
// quantized.
int QuantizeWeights(torch::nn::Module& module, int bits);

}  // namespace vlaf::unlearn
