// What triage's gradient features are taken of and how they are projected (torch-free, so that
// triage/triage.h is; triage/gradient_features.h computes them).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace vlaf::triage {

struct GradientOptions {
  // Module names of the Linear layers to take gradients of ("projector.fc1", ...); a name that
  // is a prefix selects every Linear below it ("backbone.layers.2"). Empty: DefaultLayers().
  std::vector<std::string> layers;
  int rank = 16;  // r; 0: exact per-example gradients (small models only)
  // "tensor_sketch", "sketch" or "logra" (triage/gradient_features.h); ignored with rank 0
  std::string projection = "tensor_sketch";
  // Whose action tokens the loss is taken against. "predicted" (the default): the policy's own
  // most likely tokens, the gradient embedding of BADGE. "demonstration": the recorded ones,
  // TracIn's loss gradient. A policy that fits its demonstrations leaves little in (p - y) but
  // their label noise (2 mm per step on the tabletop, several action bins), different for every
  // frame, which drowns what a slice's frames share; the predicted tokens carry none of it
  // (docs/results/2026-12-18-triage-target-rule.md). A weak policy's large, systematic residuals
  // are what "demonstration" sees. With autoregressive decoding each predicted token is the most likely one after the
  // demonstration's earlier tokens, as training sees them.
  std::string target = "predicted";
  // What a frame's feature is. "gradient": the per-example gradients above. "input": each chosen
  // layer's input, averaged over the example's tokens (count-sketched to rank^2 floats when it is
  // wider): the input-side factor of the gradient a Linear layer's weight gets, without the loss's
  // side; the policy's own representation (triage's "representation" method). Forward only.
  std::string features = "gradient";
  int batch_size = 64;
  // A TorchScript policy's episode row is the gradient (or features) of its mean loss over this
  // many of the episode's frames, evenly spaced, in one pass (0: every frame).
  int frames = 16;
  uint64_t seed = 0;  // of the projection matrices
};

}  // namespace vlaf::triage
