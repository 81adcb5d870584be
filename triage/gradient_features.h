// Per-example gradient features of a policy's action-token loss (torch-side).
//
// For a Linear layer y = W x, the per-example gradient is G = sum_t delta_t x_t^T over the
// example's tokens t, with delta_t = dL/dy_t. LoGra never forms G: it projects the input and
// the output gradient separately, with fixed Gaussian matrices P_in [r, in] and P_out [r, out],
// and keeps P_out G P_in^T = sum_t (P_out delta_t)(P_in x_t)^T, an r x r matrix, from one
// batched backward pass. A frame's feature is the concatenation over the chosen layers
// (r * r floats each); rank 0 keeps the exact G instead (for checking the projection).
//
// The "sketch" projection trades LoGra's thrift for faithfulness: it forms each example's G
// (out x in per layer, one batch at a time) and count-sketches it into the same r * r floats,
// every entry of G hashed to one column with a random sign, as TRAK's random projection of
// the full gradient would. LoGra's factored projection is only as accurate as an r-dimensional
// projection of each side, the sketch as an r^2-dimensional one of G
// (docs/results/2026-12-16-triage-weak-base.md measures both against exact gradients).
//
// The "tensor_sketch" projection (the default) is a count sketch of G too, but with the hash of
// entry (a, b) the sum of a hash of a and one of b (mod r^2) and its sign their product, so that
// the sketch of each outer product delta_t x_t^T is the circular convolution of the count
// sketches of delta_t and x_t (Pham and Pagh's tensor sketch), computed by FFT: G is never formed,
// so it costs about as little as LoGra while keeping an r^2-dimensional sketch of G.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "policy/checkpoint.h"
#include "triage/gradient_options.h"
#include "policy/frame_batches.h"
#include "store/store.h"

namespace vlaf::triage {

// The projector and the last backbone block, where OpenVLA-style policies turn visual features
// into action tokens (the parameter groups the unlearner edits last), and with the FiLM CNN
// encoder its FiLM generators ("vision.blocks"), where the instruction decides what the policy
// looks at: a slice defined by what an instruction names (a colour, a paraphrase) shows there
// and hardly in the action layers (docs/results/2026-12-18-triage-target-rule.md).
std::vector<std::string> DefaultLayers(const policy::PolicyConfig& config);

// The Linear layers `names` select, by full module name, in the model's order. Throws Error
// naming a pattern that selects nothing.
std::vector<std::string> SelectLinearLayers(policy::VlaModel& model, const std::vector<std::string>& names);

// Per-example gradient features of one model, batch by batch. While it lives, only the chosen
// layers' weights require gradients (backward stops below the lowest one) and those layers
// capture their inputs and outputs; the destructor restores both. One at a time per model.
class GradientFeaturizer {
 public:
  // `layers` as SelectLinearLayers returns them; `projection` "tensor_sketch", "sketch" or
  // "logra", `target`
  // "demonstration" or "predicted", `features` "gradient" or "input" (GradientOptions; else
  // Error); projections drawn from `seed`.
  GradientFeaturizer(policy::VlaModel model, std::vector<std::string> layers, int rank, Projection projection,
                     LossTarget target, uint64_t seed, FeatureKind features = FeatureKind::kGradient);
  ~GradientFeaturizer();
  GradientFeaturizer(const GradientFeaturizer&) = delete;
  GradientFeaturizer& operator=(const GradientFeaturizer&) = delete;

  const std::vector<std::string>& layers() const { return layers_; }
  // Feature width: rank^2 per layer, or out * in with rank 0; with features "input", the layer's
  // input width, at most rank^2 (unless rank is 0).
  int64_t dim() const { return dim_; }
  // How many of a row's columns are layer i's (of layers()); its columns follow those of layers
  // 0 .. i-1.
  int64_t width(size_t i) const { return widths_.at(i); }
  // LoGra: layer i's projections, [rank, in] and [rank, out], N(0, 1/rank) so that projected
  // inner products estimate the exact ones. Sketch and tensor sketch: the column [out * in]
  // (int64, < rank^2) and sign (+-1 float) of each entry of the row-major G; with features
  // "input", of each entry of a sketched input [in]. Undefined otherwise.
  const torch::Tensor& input_projection(size_t i) const { return p_in_[i]; }
  const torch::Tensor& output_projection(size_t i) const { return p_out_[i]; }
  torch::Tensor sketch_column(size_t i) const;
  torch::Tensor sketch_sign(size_t i) const;

  // [B, dim()] features of a batch (the model's forward inputs): row b is layer by layer
  // P_out G_b P_in^T (or G_b) flattened row-major, G_b the gradient of example b's mean
  // action-token cross-entropy (against `actions`, or against the model's own most likely
  // action tokens with target "predicted") with respect to the layer's weight [out, in]. With
  // features "input", layer by layer the mean over example b's tokens (and calls) of the layer's
  // input, count-sketched into rank^2 columns when wider.
  torch::Tensor Features(const torch::Tensor& images, const torch::Tensor& instruction, const torch::Tensor& actions,
                         const torch::Tensor& state);

 private:
  // Features "input": the captured inputs of the forward pass just run, [n, dim()].
  torch::Tensor InputFeatures(int64_t n);

  policy::VlaModel model_;
  std::vector<std::string> layers_;
  std::vector<policy::LinearImpl*> modules_;
  std::vector<policy::LinearCapture> captures_;
  std::vector<torch::Tensor> p_in_, p_out_, bucket_, sign_;
  std::vector<torch::Tensor> h_out_, s_out_, h_in_, s_in_;  // the tensor sketch's factors
  std::vector<std::pair<torch::Tensor, bool>> requires_grad_;
  bool was_training_;
  int rank_;
  bool sketch_;
  bool tensor_;
  bool predicted_;
  bool inputs_;
  std::vector<torch::Tensor> in_column_, in_sign_;  // features "input": the count sketch of a wide input
  int64_t dim_ = 0;
  std::vector<int64_t> widths_;
};

// Row-major examples.size() x GradientFeaturizer::dim() features of each frame's loss (the mean
// cross-entropy of its action tokens) at the checkpoint's weights, computed in batches; the
// model's parameters are left unchanged and without gradients. Progress goes to stderr under
// `progress_label`.
std::vector<float> GradientFeatures(policy::Checkpoint& checkpoint, const store::Store& store,
                                    const std::vector<policy::FrameExample>& examples, const GradientOptions& options,
                                    const std::string& progress_label);

}  // namespace vlaf::triage
