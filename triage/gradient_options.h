// What triage's gradient features are taken of and how they are projected (torch-free, so that
// triage/triage.h is; triage/gradient_features.h computes them).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "util/enum_names.h"

namespace vlaf::triage {

// How a per-example gradient is projected (triage/gradient_features.h); ignored with rank 0.
enum class Projection { kTensorSketch, kSketch, kLogra };
// Whose action tokens the loss is taken against (GradientOptions::target).
enum class LossTarget { kPredicted, kDemonstration };
// What a frame's feature is (GradientOptions::features).
enum class FeatureKind { kGradient, kInput };

struct GradientOptions {
  // Module names of the Linear layers to take gradients of ("projector.fc1", ...); a name that
  // is a prefix selects every Linear below it ("backbone.layers.2"). Empty: DefaultLayers().
  std::vector<std::string> layers;
  int rank = 16;  // r; 0: exact per-example gradients (small models only)
  Projection projection = Projection::kTensorSketch;
  // Whose action tokens the loss is taken against. kPredicted (the default): the policy's own
  // most likely tokens, the gradient embedding of BADGE. kDemonstration: the recorded ones,
  // TracIn's loss gradient. A policy that fits its demonstrations leaves little in (p - y) but
  // their label noise (2 mm per step on the tabletop, several action bins), different for every
  // frame, which drowns what a slice's frames share; the predicted tokens carry none of it
  // (docs/results/2026-12-18-triage-target-rule.md). A weak policy's large, systematic residuals
  // are what kDemonstration sees. With autoregressive decoding each predicted token is the most likely one after the
  // demonstration's earlier tokens, as training sees them.
  LossTarget target = LossTarget::kPredicted;
  // What a frame's feature is. kGradient: the per-example gradients above. kInput: each chosen
  // layer's input, averaged over the example's tokens (count-sketched to rank^2 floats when it is
  // wider): the input-side factor of the gradient a Linear layer's weight gets, without the loss's
  // side; the policy's own representation (triage's "representation" method). Forward only.
  FeatureKind features = FeatureKind::kGradient;
  int batch_size = 64;
  // A TorchScript policy's episode row is the gradient (or features) of its mean loss over this
  // many of the episode's frames, evenly spaced, in one pass (0: every frame).
  int frames = 16;
  uint64_t seed = 0;  // of the projection matrices
};

}  // namespace vlaf::triage

namespace vlaf {

template <>
struct EnumNames<triage::Projection> {
  static constexpr const char* kWhat = "gradient projection";
  static constexpr std::array<std::pair<triage::Projection, const char*>, 3> kTable{{
      {triage::Projection::kTensorSketch, "tensor_sketch"},
      {triage::Projection::kSketch, "sketch"},
      {triage::Projection::kLogra, "logra"},
  }};
};

template <>
struct EnumNames<triage::LossTarget> {
  static constexpr const char* kWhat = "target";
  static constexpr std::array<std::pair<triage::LossTarget, const char*>, 2> kTable{{
      {triage::LossTarget::kPredicted, "predicted"},
      {triage::LossTarget::kDemonstration, "demonstration"},
  }};
};

template <>
struct EnumNames<triage::FeatureKind> {
  static constexpr const char* kWhat = "features";
  static constexpr std::array<std::pair<triage::FeatureKind, const char*>, 2> kTable{{
      {triage::FeatureKind::kGradient, "gradient"},
      {triage::FeatureKind::kInput, "input"},
  }};
};

}  // namespace vlaf
