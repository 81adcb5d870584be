// Linear probes on a policy's frozen features (torch-side, internal to unlearn/): is a property
// still linearly readable from the vision encoder's and the projector's outputs (or a
// TorchScript module's features)?
#pragma once

#include <map>
#include <string>
#include <vector>

#include <torch/torch.h>

#include "policy/checkpoint.h"
#include "policy/frame_batches.h"
#include "store/store.h"

namespace vlaf::unlearn {

struct LabelledFrames {
  std::vector<policy::FrameExample> frames;
  std::vector<bool> label;
};

// Trains a logistic probe on the rows of `train` [n, d] (standardised by their statistics,
// L2-regularised) and returns its accuracy on `test` [m, d]. Requires the labels to match the
// rows and both sets non-empty.
double LogisticProbeAccuracy(const torch::Tensor& train, const std::vector<bool>& train_label,
                             const torch::Tensor& test, const std::vector<bool>& test_label);

// Trains a logistic probe per layer ("vision", "projector": the outputs mean-pooled over
// patches, standardised by `train`'s statistics, L2-regularised) on `train` and returns its
// accuracy on `test`, per layer. The model's weights are left as they were. Requires both sets
// non-empty.
std::map<std::string, double> ProbeAccuracy(policy::Checkpoint& model, const store::Store& store,
                                            const LabelledFrames& train, const LabelledFrames& test);

}  // namespace vlaf::unlearn
