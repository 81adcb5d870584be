// The OpenVLA-style policy network in LibTorch (for policy/, triage/ and unlearn/ only: this
// header pulls in torch).
//
// VlaModel = vision (a ViT over the camera image, or a FiLM CNN conditioned on the instruction:
// policy/film_cnn.h) -> projector (an MLP from visual features to the backbone width) -> backbone
// (a Llama-style decoder: RMSNorm, rotary positions, SwiGLU, causal attention) over the sequence
// [visual tokens; proprio token (optional); instruction tokens; action tokens], predicting each
// action token from the ones before, or all of them at once from learned action queries
// (config.action_decoding). Module names are stable addresses for layer selection and LoRA:
// "vision.blocks.3.attn.qkv", "projector.fc1", "backbone.layers.5.mlp.gate_proj", ...
#pragma once

#include <torch/torch.h>

#include <vector>

#include "policy/config.h"
#include "policy/film_cnn.h"
#include "policy/linear.h"
#include "policy/vision_encoder.h"

namespace vlaf::policy {

struct MlpImpl : torch::nn::Module {
  MlpImpl(int in, int hidden);
  torch::Tensor forward(const torch::Tensor& x);
  Linear fc1{nullptr}, fc2{nullptr};
};
TORCH_MODULE(Mlp);

struct VitAttentionImpl : torch::nn::Module {
  VitAttentionImpl(int width, int heads);
  torch::Tensor forward(const torch::Tensor& x);
  int heads;
  Linear qkv{nullptr}, proj{nullptr};
};
TORCH_MODULE(VitAttention);

struct VitBlockImpl : torch::nn::Module {
  VitBlockImpl(int width, int heads, int mlp);
  torch::Tensor forward(const torch::Tensor& x);
  torch::nn::LayerNorm norm1{nullptr}, norm2{nullptr};
  VitAttention attn{nullptr};
  Mlp mlp{nullptr};
};
TORCH_MODULE(VitBlock);

// The ViT vision encoder ("vision_encoder: vit"): optional convolutional stem, patch embedding,
// learned positions started from 2-D sin-cos, pre-norm blocks. It does not read the instruction.
struct VitEncoderImpl : VisionEncoderImpl {
  explicit VitEncoderImpl(const PolicyConfig& c);
  // -> patch features [B, P, vision_width].
  torch::Tensor forward(const torch::Tensor& images, const torch::Tensor& instruction,
                        std::vector<torch::Tensor>* block_outputs = nullptr) override;
  torch::nn::ModuleList stem;  // vision_stem convolutions
  torch::nn::Conv2d patch_embed{nullptr};
  torch::Tensor pos_embed;
  torch::nn::ModuleList blocks;
  torch::nn::LayerNorm norm{nullptr};
};

struct ProjectorImpl : torch::nn::Module {
  explicit ProjectorImpl(const PolicyConfig& c);
  torch::Tensor forward(const torch::Tensor& x);
  Linear fc1{nullptr}, fc2{nullptr}, fc3{nullptr};  // fc3 only with 3 layers
};
TORCH_MODULE(Projector);

struct RmsNormImpl : torch::nn::Module {
  explicit RmsNormImpl(int width, double eps = 1e-6);
  torch::Tensor forward(const torch::Tensor& x);
  torch::Tensor weight;
  double eps;
};
TORCH_MODULE(RmsNorm);

struct LlamaAttentionImpl : torch::nn::Module {
  LlamaAttentionImpl(int width, int heads);
  // x [B, T, D]; cos, sin [T, head_dim]; mask [B, 1, T, T] additive (0 or -inf).
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& cos, const torch::Tensor& sin,
                        const torch::Tensor& mask);
  int heads;
  Linear q_proj{nullptr}, k_proj{nullptr}, v_proj{nullptr}, o_proj{nullptr};
};
TORCH_MODULE(LlamaAttention);

struct SwiGluImpl : torch::nn::Module {
  SwiGluImpl(int width, int hidden);
  torch::Tensor forward(const torch::Tensor& x);
  Linear gate_proj{nullptr}, up_proj{nullptr}, down_proj{nullptr};
};
TORCH_MODULE(SwiGlu);

struct DecoderLayerImpl : torch::nn::Module {
  DecoderLayerImpl(int width, int heads, int hidden);
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& cos, const torch::Tensor& sin,
                        const torch::Tensor& mask);
  RmsNorm input_layernorm{nullptr}, post_attention_layernorm{nullptr};
  LlamaAttention self_attn{nullptr};
  SwiGlu mlp{nullptr};
};
TORCH_MODULE(DecoderLayer);

struct BackboneImpl : torch::nn::Module {
  BackboneImpl(const PolicyConfig& c, int vocab_size);
  // embeddings [B, T, D], keep [B, T] bool (false: a padding key nobody attends to) -> logits
  // [B, count, vocab] of positions [first, first + count) (only those go through the LM head).
  torch::Tensor forward(const torch::Tensor& embeddings, const torch::Tensor& keep, int64_t first, int64_t count);
  torch::nn::Embedding embed_tokens{nullptr};
  torch::Tensor action_queries;  // [action_dim, width], parallel decoding only
  torch::nn::ModuleList layers;
  RmsNorm norm{nullptr};
  Linear lm_head{nullptr};
  double rope_theta;
  int head_dim;
};
TORCH_MODULE(Backbone);

// Internal representations a forward pass can hand back (unlearning's perceptual preservation).
struct ModelFeatures {
  torch::Tensor vision;     // [B, P, vision_width]: the vision encoder's output (late visual features)
  torch::Tensor projector;  // [B, P, width]: the projector's output
};

struct VlaModelImpl : torch::nn::Module {
  VlaModelImpl(const PolicyConfig& c, int vocab_size, int pad_id);
  // Teacher-forced logits for the action tokens: images [B, 3, S, S] float, instruction [B, L]
  // int64 (left-padded), actions [B, A] int64, state [B, proprio_dim] float (normalised; an
  // undefined tensor when config.proprio_dim is 0) -> [B, A, vocab]: row a predicts
  // actions[:, a] from the image, the state, the instruction and (autoregressive decoding only)
  // actions[:, :a]. With
  // `features`, also fills it (tensors in the autograd graph).
  torch::Tensor forward(const torch::Tensor& images, const torch::Tensor& instruction, const torch::Tensor& actions,
                        const torch::Tensor& state, ModelFeatures* features = nullptr);
  // Greedy decoding of A action tokens (one at a time, or in one pass with parallel decoding),
  // each the argmax over the action ids
  // [first_action_id, vocab) -> [B, A] int64.
  torch::Tensor Generate(const torch::Tensor& images, const torch::Tensor& instruction, const torch::Tensor& state,
                         int first_action_id);

  PolicyConfig config;
  int vocab_size, pad_id;
  std::shared_ptr<VisionEncoderImpl> vision;
  Projector projector{nullptr};
  Backbone backbone{nullptr};
  Linear proprio{nullptr};  // only with config.proprio_dim > 0

 private:
  // The tokens before the instruction: projected visual features, then the proprio token.
  torch::Tensor Prefix(const torch::Tensor& images, const torch::Tensor& instruction, const torch::Tensor& state,
                       ModelFeatures* features = nullptr);
  torch::Tensor Logits(const torch::Tensor& prefix, const torch::Tensor& instruction, const torch::Tensor& actions);
};
TORCH_MODULE(VlaModel);

}  // namespace vlaf::policy
