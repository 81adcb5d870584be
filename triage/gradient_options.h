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
  int rank = 16;       // r; 0: exact per-example gradients (small models only)
  std::string projection = "sketch";  // "sketch" or "logra" (see above); ignored with rank 0
  int batch_size = 64;
  uint64_t seed = 0;   // of the projection matrices
};

}  // namespace vlaf::triage
