// LoRA adapters on the policy's named layers (torch-side): attach to every Linear under a
// module address, save apart from the base weights, load, and merge into a plain checkpoint.
// A unit is a module address ("vision.blocks.2", "projector.fc1", "backbone.layers.1",
// "backbone.lm_head"); its Linears are the module itself if it is one and every Linear below it.
//
// Adapter files are safetensors with peft's key names, "NAME.lora_A.weight" [r, in] and
// "NAME.lora_B.weight" [out, r], and metadata lora_rank, lora_alpha, lora_dropout.
#pragma once

#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "policy/checkpoint.h"
#include "policy/model.h"

namespace vlaf::unlearn {

// The Linear layers of `unit` by full name, in module order. Throws Error when the unit names
// no module or has no Linear.
std::vector<std::pair<std::string, policy::Linear>> LinearsOf(policy::VlaModel& model, const std::string& unit);

// Adds an adapter to every Linear of `unit` that has none yet (see
// policy::LinearImpl::AddLora). Returns the new adapter tensors (A and B of each layer), which
// require gradients.
std::vector<torch::Tensor> AttachLora(policy::VlaModel& model, const std::string& unit,
                                      const policy::LoraOptions& options);

// The adapter tensors attached so far and their values when attached (B is zero then, so an
// adapter at its initial values changes nothing): θ can go back to any earlier snapshot, the
// adapters attached since then reset. Holds the tensors, not copies; not thread-safe.
class LoraHistory {
 public:
  // Records `tensors` (AttachLora's result) with their current values.
  void Attached(const std::vector<torch::Tensor>& tensors);
  // Copies of the current values of every tensor attached so far.
  std::vector<torch::Tensor> Snapshot() const;
  // Requires a snapshot of this history. Sets each tensor to its value in `snapshot`, and those
  // attached after it to their initial values.
  void Restore(const std::vector<torch::Tensor>& snapshot);

 private:
  std::vector<torch::Tensor> tensors_, initial_;
};

// Writes every adapter of `model` to `path` atomically. Throws Error when all layers share no
// single rank and alpha, or when there is none.
void SaveAdapters(policy::VlaModel& model, const std::filesystem::path& path);

// Adds the adapters of the file to the model. Throws Error naming the file when a layer does
// not exist, already has an adapter, or a shape differs.
void LoadAdapters(policy::VlaModel& model, const std::filesystem::path& path);

// Folds every adapter into its layer's weight; afterwards the model has none. Returns how many
// layers were merged.
int MergeAdapters(policy::VlaModel& model);

// An independent copy of `c` (policy::CloneCheckpoint) with every adapter folded into its
// layer's weight: what MergeAdapters would make of `c`, leaving `c` and its adapters as they are.
policy::Checkpoint MergedClone(const policy::Checkpoint& c);

}  // namespace vlaf::unlearn
