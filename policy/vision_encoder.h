// The vision encoder θ_V's interface (torch-side): the ViT (policy/model.h) and the FiLM CNN
// (policy/film_cnn.h) both implement it, under the module name "vision", so layer selection,
// LoRA, triage's gradient features and quantization address either by the same names
// ("vision.blocks.N", ...).
#pragma once

#include <torch/torch.h>

#include <vector>

namespace vlaf::policy {

struct VisionEncoderImpl : torch::nn::Module {
  // images [B, 3, S, S] in [-1, 1], instruction [B, L] int64 (left-padded ids; an encoder that is
  // not conditioned on the instruction ignores it) -> visual features [B, P, vision_width]. With
  // `block_outputs`, also appends each block's output (the late visual features unlearning
  // preserves). Not thread-safe (a torch module).
  virtual torch::Tensor forward(const torch::Tensor& images, const torch::Tensor& instruction,
                                std::vector<torch::Tensor>* block_outputs = nullptr) = 0;
  // The auxiliary localisation head: visual features (forward's output) and the instruction ->
  // the predicted table position [B, 2] of the object to grasp; undefined when the encoder has
  // no such head.
  virtual torch::Tensor Locate(const torch::Tensor& visual, const torch::Tensor& instruction) {
    (void)visual, (void)instruction;
    return {};
  }

  // Input normalisation, set from the training images (buffers, saved with the weights): the
  // mean image [1, 3, S, S] and a per-channel scale [1, 3, 1, 1]. A tabletop image is mostly
  // the same table; subtracting the mean leaves the objects and the gripper, without which the
  // features barely differ between images and the policy ignores what it sees.
  torch::Tensor input_mean, input_scale;

 protected:
  void RegisterInputNormalisation(int image_size) {
    input_mean = register_buffer("input_mean", torch::zeros({1, 3, image_size, image_size}));
    input_scale = register_buffer("input_scale", torch::ones({1, 3, 1, 1}));
  }
};

}  // namespace vlaf::policy
