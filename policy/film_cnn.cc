#include "policy/film_cnn.h"

namespace vlaf::policy {

namespace F = torch::nn::functional;
using torch::Tensor;

namespace {

// Group norm needs its channels to split into groups; 8 groups as long as the channels allow.
int Groups(int channels) {
  int g = 8;
  while (channels % g != 0) g /= 2;
  return g;
}

}  // namespace

FilmBlockImpl::FilmBlockImpl(int in, int out, int s, int context)
    : in_channels(in),
      out_channels(out),
      stride(s),
      conv(register_module("conv", torch::nn::Conv2d(torch::nn::Conv2dOptions(in, out, 3).stride(s).padding(1)))),
      film(register_module("film", Linear(context, 2 * out))) {
  torch::NoGradGuard no_grad;
  film->weight.zero_();
  film->bias.zero_();
}

Tensor FilmBlockImpl::forward(const Tensor& x, const Tensor& context) {
  Tensor y = F::group_norm(conv(x), F::GroupNormFuncOptions(Groups(out_channels)));
  const Tensor gb = film(context).unsqueeze(-1).unsqueeze(-1);  // [B, 2 out, 1, 1]
  y = y * (1 + gb.narrow(1, 0, out_channels)) + gb.narrow(1, out_channels, out_channels);
  return torch::relu(y);
}

InstructionContextImpl::InstructionContextImpl(int vocab_size, int pad, int embed_dim, int context)
    : pad_id(pad),
      embed(register_module("embed", torch::nn::Embedding(vocab_size, embed_dim))),
      fc(register_module("fc", Linear(embed_dim, context))) {}

Tensor InstructionContextImpl::forward(const Tensor& instruction) {
  const Tensor keep = (instruction != pad_id).to(torch::kFloat32).unsqueeze(-1);  // [B, L, 1]
  const Tensor mean = (embed(instruction) * keep).sum(1) / keep.sum(1).clamp_min(1);
  return torch::relu(fc(mean));
}

LocateHeadImpl::LocateHeadImpl(int in, int hidden)
    : fc1(register_module("fc1", Linear(in, hidden))), fc2(register_module("fc2", Linear(hidden, 2))) {}
Tensor LocateHeadImpl::forward(const Tensor& x) { return fc2(torch::relu(fc1(x))); }

FilmCnnEncoderImpl::FilmCnnEncoderImpl(const PolicyConfig& c, int vocab_size, int pad_id) {
  const int last = c.vision_width / 2, context = c.vision_width;
  instruction = register_module("instruction", InstructionContext(vocab_size, pad_id, c.vision_width / 2, context));
  blocks = register_module("blocks", torch::nn::ModuleList());
  int channels = 5;  // RGB + the CoordConv x, y channels
  for (int i = 0; i < c.vision_depth; ++i) {
    const int out = i == 0 ? last / 2 : last;
    blocks->push_back(FilmBlock(channels, out, i < 2 ? 2 : 1, context));
    channels = out;
  }
  locate = register_module("locate", LocateHead(c.vision_width + context, 128));
  RegisterInputNormalisation(c.image_size);
}

Tensor FilmCnnEncoderImpl::forward(const Tensor& images, const Tensor& instr, std::vector<Tensor>* block_outputs) {
  const int64_t b = images.size(0), s = images.size(2);
  const Tensor ramp = torch::linspace(-1, 1, s);
  const Tensor xs = ramp.view({1, 1, 1, s}).expand({b, 1, s, s});
  const Tensor ys = ramp.view({1, 1, s, 1}).expand({b, 1, s, s});
  Tensor x = torch::cat({(images - input_mean) * input_scale, xs, ys}, 1);
  const Tensor context = instruction(instr);
  for (const auto& block : *blocks) {
    x = block->as<FilmBlock>()->forward(x, context);
    if (block_outputs) block_outputs->push_back(x);
  }
  // Spatial softmax: each channel's activation as a distribution over the grid, summarised by
  // its expected position.
  const int64_t c = x.size(1), h = x.size(2), w = x.size(3);
  const Tensor attention = torch::softmax(x.reshape({b, c, h * w}), -1);
  const Tensor gx = torch::linspace(-1, 1, w).repeat({h}), gy = torch::linspace(-1, 1, h).repeat_interleave(w);
  const Tensor kx = torch::matmul(attention, gx), ky = torch::matmul(attention, gy);  // [B, C]
  return torch::cat({kx, ky}, 1).unsqueeze(1);
}

Tensor FilmCnnEncoderImpl::Locate(const Tensor& visual, const Tensor& instr) {
  return locate(torch::cat({visual.squeeze(1), instruction(instr)}, 1));
}

}  // namespace vlaf::policy
