// LoRA on a TorchScript module's weights (torch-side, internal to unlearn/): each adapted weight
// W (a Linear's [out, in], or any weight of two or more dimensions taken as [out, in·k·k], as
// PEFT's convolution LoRA does) is set to W0 + (α / r) B A on the scripted module before each
// forward, so gradients reach A and B while every original parameter stays frozen. Merge()
// leaves the module with plain merged weights, its parameter names unchanged.
#pragma once

#include <torch/script.h>
#include <torch/torch.h>

#include <filesystem>
#include <string>
#include <vector>

namespace vlaf::unlearn {

class ModuleLora {
 public:
  // Adapters on `module` (borrowed; it must outlive this) of rank `rank`, scale alpha / rank.
  ModuleLora(torch::jit::Module& module, int rank, double alpha);

  // Adds an adapter to the parameter `name` (a state-dict name, two or more dimensions) unless
  // it has one: A [r, in] uniform in ±1/sqrt(in) (PEFT's Kaiming start), B [out, r] zero, so the
  // module is unchanged until B moves. Returns its A and B (the existing ones when it had an
  // adapter), which require gradients. Throws Error when `name` is not such a parameter.
  std::vector<torch::Tensor> Attach(const std::string& name);
  // Sets every adapted weight to W0 + scale · B A, in the autograd graph.
  void Apply();
  // Sets every adapted weight to its merged value, detached (the module then trains no more
  // through A and B, and saves as plain weights).
  void Merge();
  // Copies of every adapter's A and B, and back (adapters attached after the snapshot return to
  // their start). Requires a snapshot of this object.
  std::vector<torch::Tensor> Snapshot() const;
  void Restore(const std::vector<torch::Tensor>& snapshot);
  bool empty() const { return entries_.empty(); }

  // Writes the adapters in PEFT's layout: "UNIT.lora_A.weight" / "UNIT.lora_B.weight" (UNIT: the
  // parameter's module path), [r, in] / [out, r] for a Linear, [r, in, k, k] / [out, r, 1, 1] for
  // a convolution, with metadata lora_rank and lora_alpha. Atomic.
  void Save(const std::filesystem::path& path) const;

 private:
  struct Entry {
    std::string name, attr;
    torch::jit::Module owner;
    torch::Tensor w0, a, b;
    size_t attached_at = 0;  // snapshot length when attached
  };
  torch::Tensor Merged(const Entry& e) const;

  torch::jit::Module& module_;
  int rank_;
  double alpha_;
  std::vector<Entry> entries_;
};

}  // namespace vlaf::unlearn
