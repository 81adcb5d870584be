#include "policy/model.h"

#include <cmath>

#include <fmt/ranges.h>

#include "util/error.h"

namespace vlaf::policy {

namespace F = torch::nn::functional;
using torch::Tensor;

namespace {

Tensor RotateHalf(const Tensor& x) {
  const int64_t h = x.size(-1) / 2;
  return torch::cat({-x.narrow(-1, h, h), x.narrow(-1, 0, h)}, -1);
}

// 2-D sine-cosine positions [1, grid * grid, width] (MAE's): a quarter of the channels each for
// sin and cos of the row and of the column, at geometric frequencies. They start the learned
// positions: the policy must read *where* the instructed object is, and with the usual small
// random start (0.02) the position signal is drowned by the patch content for thousands of steps,
// so the action tokens learn the average reach instead.
Tensor SinCosPositions(int grid, int width) {
  const int64_t q = width / 4;
  const Tensor omega = 1.0 / torch::pow(10000.0, torch::arange(q, torch::kFloat64) / static_cast<double>(q));
  const Tensor idx = torch::arange(grid, torch::kFloat64);
  const Tensor rows = idx.repeat_interleave(grid), cols = idx.repeat({grid});
  auto enc = [&](const Tensor& v) {
    const Tensor a = torch::outer(v, omega);
    return torch::cat({a.sin(), a.cos()}, 1);
  };
  return torch::cat({enc(rows), enc(cols)}, 1).to(torch::kFloat32).unsqueeze(0);
}

}  // namespace

MlpImpl::MlpImpl(int in, int hidden)
    : fc1(register_module("fc1", Linear(in, hidden))), fc2(register_module("fc2", Linear(hidden, in))) {}
Tensor MlpImpl::forward(const Tensor& x) { return fc2(F::gelu(fc1(x))); }

VitAttentionImpl::VitAttentionImpl(int width, int h)
    : heads(h),
      qkv(register_module("qkv", Linear(width, 3 * width))),
      proj(register_module("proj", Linear(width, width))) {}

Tensor VitAttentionImpl::forward(const Tensor& x) {
  const int64_t b = x.size(0), t = x.size(1), d = x.size(2), dh = d / heads;
  auto parts = qkv(x).view({b, t, 3, heads, dh}).permute({2, 0, 3, 1, 4});
  const Tensor q = parts[0], k = parts[1], v = parts[2];
  const Tensor att = torch::softmax(torch::matmul(q, k.transpose(-2, -1)) / std::sqrt(static_cast<double>(dh)), -1);
  return proj(torch::matmul(att, v).transpose(1, 2).reshape({b, t, d}));
}

VitBlockImpl::VitBlockImpl(int width, int heads, int mlp_hidden)
    : norm1(register_module("norm1", torch::nn::LayerNorm(torch::nn::LayerNormOptions({width})))),
      norm2(register_module("norm2", torch::nn::LayerNorm(torch::nn::LayerNormOptions({width})))),
      attn(register_module("attn", VitAttention(width, heads))),
      mlp(register_module("mlp", Mlp(width, mlp_hidden))) {}

Tensor VitBlockImpl::forward(const Tensor& x) {
  Tensor y = x + attn(norm1(x));
  return y + mlp(norm2(y));
}

VitEncoderImpl::VitEncoderImpl(const PolicyConfig& c) {
  stem = register_module("stem", torch::nn::ModuleList());
  int channels = 3;
  for (int i = 0; i < c.vision_stem; ++i) {
    const int out = c.vision_width >> (c.vision_stem - 1 - i);
    stem->push_back(torch::nn::Conv2d(torch::nn::Conv2dOptions(channels, out, 3).stride(2).padding(1)));
    channels = out;
  }
  const int span = c.patch_size >> c.vision_stem;
  patch_embed = register_module(
      "patch_embed", torch::nn::Conv2d(torch::nn::Conv2dOptions(channels, c.vision_width, span).stride(span)));
  pos_embed = register_parameter("pos_embed", SinCosPositions(c.image_size / c.patch_size, c.vision_width));
  RegisterInputNormalisation(c.image_size);
  blocks = register_module("blocks", torch::nn::ModuleList());
  for (int i = 0; i < c.vision_depth; ++i) blocks->push_back(VitBlock(c.vision_width, c.vision_heads, c.vision_mlp));
  norm = register_module("norm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({c.vision_width})));
}

Tensor VitEncoderImpl::forward(const Tensor& images, const Tensor&, std::vector<Tensor>* block_outputs) {
  Tensor x = (images - input_mean) * input_scale;
  for (const auto& conv : *stem) x = F::gelu(conv->as<torch::nn::Conv2d>()->forward(x));
  x = patch_embed(x).flatten(2).transpose(1, 2) + pos_embed;
  for (const auto& block : *blocks) {
    x = block->as<VitBlock>()->forward(x);
    if (block_outputs) block_outputs->push_back(x);
  }
  return norm(x);
}

ProjectorImpl::ProjectorImpl(const PolicyConfig& c) {
  if (c.projector_layers == 2) {
    fc1 = register_module("fc1", Linear(c.vision_width, c.projector_hidden));
    fc2 = register_module("fc2", Linear(c.projector_hidden, c.width));
  } else {
    fc1 = register_module("fc1", Linear(c.vision_width, c.projector_hidden));
    fc2 = register_module("fc2", Linear(c.projector_hidden, c.projector_hidden));
    fc3 = register_module("fc3", Linear(c.projector_hidden, c.width));
  }
}

Tensor ProjectorImpl::forward(const Tensor& x) {
  Tensor y = fc2(F::gelu(fc1(x)));
  return fc3 ? fc3(F::gelu(y)) : y;
}

RmsNormImpl::RmsNormImpl(int width, double e) : weight(register_parameter("weight", torch::ones({width}))), eps(e) {}
Tensor RmsNormImpl::forward(const Tensor& x) { return x * torch::rsqrt(x.pow(2).mean(-1, true) + eps) * weight; }

LlamaAttentionImpl::LlamaAttentionImpl(int width, int h)
    : heads(h),
      q_proj(register_module("q_proj", Linear(width, width, false))),
      k_proj(register_module("k_proj", Linear(width, width, false))),
      v_proj(register_module("v_proj", Linear(width, width, false))),
      o_proj(register_module("o_proj", Linear(width, width, false))) {}

Tensor LlamaAttentionImpl::forward(const Tensor& x, const Tensor& cos, const Tensor& sin, const Tensor& mask) {
  const int64_t b = x.size(0), t = x.size(1), d = x.size(2), dh = d / heads;
  auto split = [&](const Tensor& y) { return y.view({b, t, heads, dh}).transpose(1, 2); };
  Tensor q = split(q_proj(x)), k = split(k_proj(x)), v = split(v_proj(x));
  q = q * cos + RotateHalf(q) * sin;
  k = k * cos + RotateHalf(k) * sin;
  Tensor scores = torch::matmul(q, k.transpose(-2, -1)) / std::sqrt(static_cast<double>(dh)) + mask;
  return o_proj(torch::matmul(torch::softmax(scores, -1), v).transpose(1, 2).reshape({b, t, d}));
}

SwiGluImpl::SwiGluImpl(int width, int hidden)
    : gate_proj(register_module("gate_proj", Linear(width, hidden, false))),
      up_proj(register_module("up_proj", Linear(width, hidden, false))),
      down_proj(register_module("down_proj", Linear(hidden, width, false))) {}
Tensor SwiGluImpl::forward(const Tensor& x) { return down_proj(F::silu(gate_proj(x)) * up_proj(x)); }

DecoderLayerImpl::DecoderLayerImpl(int width, int heads, int hidden)
    : input_layernorm(register_module("input_layernorm", RmsNorm(width))),
      post_attention_layernorm(register_module("post_attention_layernorm", RmsNorm(width))),
      self_attn(register_module("self_attn", LlamaAttention(width, heads))),
      mlp(register_module("mlp", SwiGlu(width, hidden))) {}

Tensor DecoderLayerImpl::forward(const Tensor& x, const Tensor& cos, const Tensor& sin, const Tensor& mask) {
  Tensor y = x + self_attn(input_layernorm(x), cos, sin, mask);
  return y + mlp(post_attention_layernorm(y));
}

BackboneImpl::BackboneImpl(const PolicyConfig& c, int vocab_size)
    : rope_theta(c.rope_theta), head_dim(c.width / c.heads) {
  embed_tokens = register_module("embed_tokens", torch::nn::Embedding(vocab_size, c.width));
  torch::NoGradGuard no_grad;
  embed_tokens->weight.normal_(0, 0.02);
  if (c.action_decoding == "parallel") {
    action_queries = register_parameter("action_queries", torch::randn({c.action_dim, c.width}) * 0.02);
  }
  layers = register_module("layers", torch::nn::ModuleList());
  for (int i = 0; i < c.depth; ++i) layers->push_back(DecoderLayer(c.width, c.heads, c.mlp_hidden));
  norm = register_module("norm", RmsNorm(c.width));
  lm_head = register_module("lm_head", Linear(c.width, vocab_size, false));
}

Tensor BackboneImpl::forward(const Tensor& x, const Tensor& keep, int64_t first, int64_t count) {
  const int64_t t = x.size(1);
  const Tensor inv_freq =
      torch::pow(rope_theta, -torch::arange(0, head_dim, 2, torch::kFloat64) / head_dim).to(torch::kFloat32);
  const Tensor freqs = torch::outer(torch::arange(t, torch::kFloat32), inv_freq);
  const Tensor emb = torch::cat({freqs, freqs}, -1);
  const Tensor cos = emb.cos(), sin = emb.sin();
  const Tensor causal = torch::ones({t, t}, torch::kBool).tril();
  const Tensor allowed = causal.unsqueeze(0).unsqueeze(0) & keep.unsqueeze(1).unsqueeze(1);
  const Tensor mask = torch::zeros(allowed.sizes(), x.options()).masked_fill(allowed.logical_not(), -1e9);
  Tensor h = x;
  for (const auto& layer : *layers) h = layer->as<DecoderLayer>()->forward(h, cos, sin, mask);
  return lm_head(norm(h.narrow(1, first, count)));
}

VlaModelImpl::VlaModelImpl(const PolicyConfig& c, int vocab, int pad) : config(c), vocab_size(vocab), pad_id(pad) {
  if (c.vision_encoder == "film_cnn") {
    vision = register_module("vision", std::make_shared<FilmCnnEncoderImpl>(c, vocab, pad));
  } else {
    vision = register_module("vision", std::make_shared<VitEncoderImpl>(c));
  }
  projector = register_module("projector", Projector(c));
  backbone = register_module("backbone", Backbone(c, vocab));
  if (c.proprio_dim > 0) proprio = register_module("proprio", Linear(c.proprio_dim, c.width));
}

Tensor VlaModelImpl::Prefix(const Tensor& images, const Tensor& instruction, const Tensor& state,
                            ModelFeatures* features) {
  const Tensor patches = vision->forward(images, instruction);
  const Tensor visual = projector(patches);
  if (features) *features = {patches, visual};
  if (!proprio) return visual;
  if (!state.defined() || state.dim() != 2 || state.size(0) != images.size(0) || state.size(1) != config.proprio_dim) {
    Fail("policy: the model reads a [batch, {}] state, got {}", config.proprio_dim,
         state.defined() ? fmt::format("{}", fmt::join(state.sizes(), " x ")) : std::string("none"));
  }
  return torch::cat({visual, proprio(state).unsqueeze(1)}, 1);
}

Tensor VlaModelImpl::Logits(const Tensor& prefix, const Tensor& instruction, const Tensor& actions) {
  const int64_t b = prefix.size(0), p = prefix.size(1), l = instruction.size(1);
  const bool parallel = backbone->action_queries.defined();
  const int64_t a = parallel ? config.action_dim : actions.size(1);
  const Tensor queries =
      parallel ? backbone->action_queries.unsqueeze(0).expand({b, a, -1}) : backbone->embed_tokens(actions);
  const Tensor x = torch::cat({prefix, backbone->embed_tokens(instruction), queries}, 1);
  const Tensor keep =
      torch::cat({torch::ones({b, p}, torch::kBool), instruction != pad_id, torch::ones({b, a}, torch::kBool)}, 1);
  // Autoregressive: position p + l - 1 (the instruction's end marker) predicts the first action
  // token. Parallel: action query a predicts action token a.
  return parallel ? backbone(x, keep, p + l, a) : backbone(x, keep, p + l - 1, a + 1);
}

Tensor VlaModelImpl::forward(const Tensor& images, const Tensor& instruction, const Tensor& actions,
                             const Tensor& state, ModelFeatures* features) {
  const int64_t a = actions.size(1);
  return Logits(Prefix(images, instruction, state, features), instruction, actions.narrow(1, 0, a - 1));
}

Tensor VlaModelImpl::Generate(const Tensor& images, const Tensor& instruction, const Tensor& state,
                              int first_action_id) {
  const Tensor visual = Prefix(images, instruction, state);
  const int64_t b = images.size(0);
  auto best = [&](const Tensor& logits) {
    return logits.narrow(-1, first_action_id, vocab_size - first_action_id).argmax(-1) + first_action_id;
  };
  Tensor actions = torch::zeros({b, 0}, torch::kInt64);
  if (backbone->action_queries.defined()) return best(Logits(visual, instruction, actions));
  for (int a = 0; a < config.action_dim; ++a) {
    actions = torch::cat({actions, best(Logits(visual, instruction, actions).select(1, a)).unsqueeze(1)}, 1);
  }
  return actions;
}

}  // namespace vlaf::policy
