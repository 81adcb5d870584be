#include "triage/gradient_features.h"

#include <torch/fft.h>

#include <cstring>
#include <map>

#include "policy/scoring.h"
#include "util/error.h"
#include "util/ordered_parallel.h"
#include "util/progress.h"

namespace vlaf::triage {

using torch::Tensor;

std::vector<std::string> DefaultLayers(const policy::PolicyConfig& c) {
  std::vector<std::string> layers = {"projector", "backbone.layers." + std::to_string(c.depth - 1)};
  if (c.vision_encoder == "film_cnn") layers.push_back("vision.blocks");
  return layers;
}

namespace {

// Count sketch of each token's vector [n, t, k] along its last dimension into `width` columns:
// [n, t, width].
Tensor CountSketch(const Tensor& v, const Tensor& column, const Tensor& sign, int64_t width) {
  const int64_t n = v.size(0), t = v.size(1), k = v.size(2);
  // Along dim 0 each index moves one contiguous row of n * t values.
  const Tensor rows = (v * sign).reshape({n * t, k}).t().contiguous();
  return torch::zeros({width, n * t}).index_add_(0, column, rows).t().reshape({n, t, width});
}

// The tensor sketch of G = sum_t d_t x_t^T for each example, [n, width], without forming G.
Tensor TensorSketch(const Tensor& d, const Tensor& x, const Tensor& h_out, const Tensor& s_out, const Tensor& h_in,
                    const Tensor& s_in, int64_t width) {
  const Tensor fd = torch::fft::rfft(CountSketch(d, h_out, s_out, width), width, -1);
  const Tensor fx = torch::fft::rfft(CountSketch(x, h_in, s_in, width), width, -1);
  return torch::fft::irfft((fd * fx).sum(1), width, -1);
}

std::map<std::string, policy::LinearImpl*> LinearLayers(policy::VlaModel& model) {
  std::map<std::string, policy::LinearImpl*> out;
  for (const auto& item : model->named_modules("", false)) {
    if (auto* l = item.value()->as<policy::LinearImpl>()) out[item.key()] = l;
  }
  return out;
}

}  // namespace

std::vector<std::string> SelectLinearLayers(policy::VlaModel& model, const std::vector<std::string>& names) {
  std::vector<std::string> out;
  const auto all = LinearLayers(model);
  for (const std::string& n : names) {
    bool any = false;
    for (const auto& item : model->named_modules("", false)) {
      const std::string& key = item.key();
      if (!all.count(key) || !(key == n || key.rfind(n + ".", 0) == 0)) continue;
      any = true;
      if (std::find(out.begin(), out.end(), key) == out.end()) out.push_back(key);
    }
    if (!any) Fail("triage: no Linear layer of the policy is named {} or lies below it", n);
  }
  return out;
}

GradientFeaturizer::GradientFeaturizer(policy::VlaModel model, std::vector<std::string> layers, int rank,
                                       Projection projection, LossTarget target, uint64_t seed, FeatureKind features)
    : model_(std::move(model)),
      layers_(std::move(layers)),
      captures_(layers_.size()),
      was_training_(model_->is_training()),
      rank_(rank),
      sketch_(projection == Projection::kSketch),
      tensor_(projection == Projection::kTensorSketch),
      predicted_(target == LossTarget::kPredicted),
      inputs_(features == FeatureKind::kInput) {
  if (rank_ < 0) Fail("triage: the projection rank must be >= 0, got {}", rank_);
  const auto all = LinearLayers(model_);
  torch::Generator gen = at::detail::createCPUGenerator(seed);
  const int64_t width = static_cast<int64_t>(rank_) * rank_;
  for (const auto& n : layers_) {
    auto it = all.find(n);
    if (it == all.end()) Fail("triage: the policy has no Linear layer {}", n);
    modules_.push_back(it->second);
    const torch::Tensor& w = it->second->weight;
    p_in_.emplace_back(), p_out_.emplace_back(), bucket_.emplace_back(), sign_.emplace_back();
    in_column_.emplace_back(), in_sign_.emplace_back();
    if (inputs_) {
      const bool wide = rank_ > 0 && w.size(1) > width;
      widths_.push_back(wide ? width : w.size(1));
      dim_ += widths_.back();
      if (wide) {
        in_column_.back() = at::randint(0, width, {w.size(1)}, gen, torch::kLong);
        in_sign_.back() = at::randint(0, 2, {w.size(1)}, gen, torch::kFloat).mul_(2).sub_(1);
      }
      continue;
    }
    widths_.push_back(rank_ == 0 ? w.numel() : width);
    dim_ += widths_.back();
    if (rank_ == 0) continue;
    if (tensor_) {
      // Entry (a, b) of G goes to column (h_out[a] + h_in[b]) mod r^2 with sign s_out[a] s_in[b]:
      // the sketch of each outer product delta x^T is then the circular convolution of the two
      // sides' count sketches, a product of their FFTs.
      h_out_.push_back(at::randint(0, width, {w.size(0)}, gen, torch::kLong));
      s_out_.push_back(at::randint(0, 2, {w.size(0)}, gen, torch::kFloat).mul_(2).sub_(1));
      h_in_.push_back(at::randint(0, width, {w.size(1)}, gen, torch::kLong));
      s_in_.push_back(at::randint(0, 2, {w.size(1)}, gen, torch::kFloat).mul_(2).sub_(1));
    } else if (sketch_) {
      bucket_.back() = at::randint(0, width, {w.numel()}, gen, torch::kLong);
      sign_.back() = at::randint(0, 2, {w.numel()}, gen, torch::kFloat).mul_(2).sub_(1);
    } else {
      const double sd = 1.0 / std::sqrt(static_cast<double>(rank_));
      p_in_.back() = at::normal(0.0, sd, {rank_, w.size(1)}, gen);
      p_out_.back() = at::normal(0.0, sd, {rank_, w.size(0)}, gen);
    }
  }
  for (auto& p : model_->parameters()) {
    requires_grad_.emplace_back(p, p.requires_grad());
    p.set_requires_grad(false);
  }
  for (size_t i = 0; i < modules_.size(); ++i) {
    modules_[i]->weight.set_requires_grad(true);
    modules_[i]->capture = &captures_[i];
  }
  model_->eval();
}

Tensor GradientFeaturizer::sketch_column(size_t i) const {
  if (inputs_) return in_column_[i];
  if (!tensor_) return bucket_[i];
  return (h_out_[i].unsqueeze(1) + h_in_[i].unsqueeze(0)).remainder(static_cast<int64_t>(rank_) * rank_).flatten();
}

Tensor GradientFeaturizer::sketch_sign(size_t i) const {
  if (inputs_) return in_sign_[i];
  if (!tensor_) return sign_[i];
  return (s_out_[i].unsqueeze(1) * s_in_[i].unsqueeze(0)).flatten();
}

GradientFeaturizer::~GradientFeaturizer() {
  for (auto* m : modules_) m->capture = nullptr;
  for (auto& [p, rg] : requires_grad_) {
    p.mutable_grad() = Tensor();
    p.set_requires_grad(rg);
  }
  if (was_training_) model_->train();
}

Tensor GradientFeaturizer::Features(const Tensor& images, const Tensor& instruction, const Tensor& actions,
                                    const Tensor& state) {
  for (auto& c : captures_) c.inputs.clear(), c.outputs.clear();
  const Tensor logits = model_->forward(images, instruction, actions, state);
  if (inputs_) return InputFeatures(images.size(0));
  Tensor labels = actions;
  if (predicted_) {
    const int64_t first = model_->vocab_size - model_->config.action_bins;
    labels = logits.detach().narrow(-1, first, model_->config.action_bins).argmax(-1) + first;
  }
  // Summed over examples, so each example's share of the gradient is its own loss's.
  const Tensor ce =
      torch::nn::functional::cross_entropy(logits.reshape({-1, model_->vocab_size}), labels.reshape({-1}),
                                           torch::nn::functional::CrossEntropyFuncOptions().reduction(torch::kSum));
  (ce / actions.size(1)).backward();
  const int64_t n = images.size(0);
  Tensor rows = torch::zeros({n, dim_});
  int64_t col = 0;
  for (size_t i = 0; i < modules_.size(); ++i) {
    const int64_t width = rank_ > 0 ? static_cast<int64_t>(rank_) * rank_ : modules_[i]->weight.numel();
    for (size_t call = 0; call < captures_[i].inputs.size(); ++call) {
      Tensor x = captures_[i].inputs[call].detach(), d = captures_[i].outputs[call].grad();
      if (!d.defined()) continue;  // an output the loss does not depend on
      if (x.dim() == 2) x = x.unsqueeze(1), d = d.unsqueeze(1);
      if (rank_ > 0 && tensor_) {
        rows.narrow(1, col, width).add_(TensorSketch(d, x, h_out_[i], s_out_[i], h_in_[i], s_in_[i], width));
        continue;
      }
      if (rank_ > 0 && !sketch_) x = torch::matmul(x, p_in_[i].t()), d = torch::matmul(d, p_out_[i].t());
      const Tensor g = torch::einsum("bto,bti->boi", {d, x}).reshape({n, -1});
      if (rank_ > 0 && sketch_) {
        // Along dim 0 each index moves one contiguous row of n values; along dim 1, n strided ones.
        const Tensor sketch = torch::zeros({width, n}).index_add_(0, bucket_[i], (g * sign_[i]).t().contiguous());
        rows.narrow(1, col, width).add_(sketch.t());
      } else {
        rows.narrow(1, col, width).add_(g);
      }
    }
    col += width;
  }
  for (auto& c : captures_) c.inputs.clear(), c.outputs.clear();
  for (auto* m : modules_) m->weight.mutable_grad() = Tensor();
  return rows;
}

Tensor GradientFeaturizer::InputFeatures(int64_t n) {
  Tensor rows = torch::zeros({n, dim_});
  int64_t col = 0;
  for (size_t i = 0; i < modules_.size(); ++i) {
    const std::vector<Tensor>& calls = captures_[i].inputs;
    for (const Tensor& input : calls) {
      Tensor x = input.detach();
      if (x.dim() == 2) x = x.unsqueeze(1);
      x = x.reshape({n, -1, x.size(-1)});
      if (in_column_[i].defined()) x = CountSketch(x, in_column_[i], in_sign_[i], widths_[i]);
      rows.narrow(1, col, widths_[i]).add_(x.mean(1) / static_cast<double>(calls.size()));
    }
    col += widths_[i];
  }
  for (auto& c : captures_) c.inputs.clear(), c.outputs.clear();
  return rows;
}

std::vector<float> GradientFeatures(policy::Checkpoint& ck, const store::Store& store,
                                    const std::vector<policy::FrameExample>& examples, const GradientOptions& o,
                                    const std::string& progress_label) {
  GradientFeaturizer f(ck.model, SelectLinearLayers(ck.model, o.layers.empty() ? DefaultLayers(ck.config) : o.layers),
                       o.rank, o.projection, o.target, o.seed, o.features);
  const size_t dim = static_cast<size_t>(f.dim());
  std::vector<float> out(examples.size() * dim);
  if (examples.empty()) return out;
  const policy::Encoders enc = policy::EncodersFor(ck, store);
  std::vector<size_t> index(examples.size());
  for (size_t i = 0; i < index.size(); ++i) index[i] = i;
  const size_t bs = static_cast<size_t>(std::max(1, o.batch_size));
  const size_t batches = (examples.size() + bs - 1) / bs;
  Progress progress(progress_label, batches);
  OrderedParallel<policy::Batch>(
      batches, 2,
      [&](size_t b) {
        const size_t start = b * bs;
        return policy::MakeBatch(store, examples, index.data() + start, std::min(bs, examples.size() - start), enc);
      },
      [&](size_t b, policy::Batch&& batch) {
        const policy::BatchTensors t = policy::AsTensors(batch, enc, ck.config.action_dim);
        const Tensor rows = f.Features(t.images, t.instruction, t.actions, t.state).contiguous();
        std::memcpy(out.data() + b * bs * dim, rows.data_ptr<float>(), batch.n * dim * sizeof(float));
        progress.Advance();
      });
  return out;
}

}  // namespace vlaf::triage
