// The FiLM CNN vision encoder (torch-side), the inductive bias small-data behaviour cloning uses
// (RT-1, BC-Z): the image with two CoordConv position channels goes through 3x3 convolutions,
// each followed by a group norm, a FiLM modulation (1 + gamma, beta) computed from the
// instruction, and a ReLU; a spatial softmax turns the last block's channels into keypoints
// (the expected x, y of each channel's activation), one visual token of 2 x channels values.
//
// Modules: "vision.instruction.embed" (bag-of-words embedding of the instruction ids),
// "vision.instruction.fc" (Linear to the FiLM context), "vision.blocks.N.conv" (Conv2d 3x3),
// "vision.blocks.N.film" (Linear, zero-started: FiLM begins as the identity), and the
// localisation head "vision.locate.fc1", "fc2". LoRA and layer selection address a block by its
// Linear, the FiLM generator: what an adapter on "vision.blocks.N" changes is how the
// instruction modulates that block's channels. The convolutions are LibTorch's own Conv2d
// (quantization covers them): as unfold + Linear they ran 6x slower (LibTorch 1.13's CPU
// unfold alone took longer than the oneDNN convolution forward and backward).
#pragma once

#include <torch/torch.h>

#include "policy/config.h"
#include "policy/linear.h"
#include "policy/vision_encoder.h"

namespace vlaf::policy {

struct FilmBlockImpl : torch::nn::Module {
  FilmBlockImpl(int in, int out, int stride, int context);
  // x [B, in, H, W], context [B, context] -> [B, out, H / stride, W / stride].
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& context);
  int in_channels, out_channels, stride;
  torch::nn::Conv2d conv{nullptr};
  Linear film{nullptr};
};
TORCH_MODULE(FilmBlock);

struct InstructionContextImpl : torch::nn::Module {
  InstructionContextImpl(int vocab_size, int pad_id, int embed, int context);
  // instruction [B, L] -> [B, context]: ReLU(fc(mean embedding of the non-padding ids)).
  torch::Tensor forward(const torch::Tensor& instruction);
  int pad_id;
  torch::nn::Embedding embed{nullptr};
  Linear fc{nullptr};
};
TORCH_MODULE(InstructionContext);

struct LocateHeadImpl : torch::nn::Module {
  LocateHeadImpl(int in, int hidden);
  torch::Tensor forward(const torch::Tensor& x);  // [B, in] -> [B, 2]
  Linear fc1{nullptr}, fc2{nullptr};
};
TORCH_MODULE(LocateHead);

struct FilmCnnEncoderImpl : VisionEncoderImpl {
  FilmCnnEncoderImpl(const PolicyConfig& c, int vocab_size, int pad_id);
  // -> keypoints [B, 1, vision_width] in [-1, 1] (x then y of each channel).
  torch::Tensor forward(const torch::Tensor& images, const torch::Tensor& instruction,
                        std::vector<torch::Tensor>* block_outputs = nullptr) override;
  torch::Tensor Locate(const torch::Tensor& visual, const torch::Tensor& instruction) override;

  InstructionContext instruction{nullptr};
  torch::nn::ModuleList blocks;
  LocateHead locate{nullptr};
};

}  // namespace vlaf::policy
