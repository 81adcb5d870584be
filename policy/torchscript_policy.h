// A user's own policy, exported from PyTorch with torch.jit.script or torch.jit.trace, behind
// the contract of docs/byo-policy.md (torch-side; for policy/, triage/ and unlearn/):
//   loss(batch[, instruction]) -> Tensor[B]     the per-example training loss (required)
//   act(obs[, instruction]) -> Tensor            [B, A] or [B, chunk, A] actions (required)
//   features(batch[, instruction]) -> [B, d]     a representation (optional)
// batch and obs are Dict[str, Tensor] built from store frames (or the simulator) as the
// ModuleAdapter says; instruction is a List[str] when the adapter gives raw strings.
//
// The module's own parameters are what triage and unlearning read and edit, under the module's
// own names, and Save writes them back as TorchScript and as safetensors.
#pragma once

#include <torch/script.h>
#include <torch/torch.h>

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "policy/frame_batches.h"
#include "policy/instruction_tokenizer.h"
#include "policy/module_adapter.h"
#include "policy/policy.h"
#include "sim/evaluate.h"
#include "splits/splits.h"
#include "store/store.h"

namespace vlaf::policy {

// One batch as the module takes it. `instruction` is empty when the adapter gives token ids
// (they are then under the instruction key of `tensors`).
struct ModuleBatch {
  c10::Dict<std::string, at::Tensor> tensors;
  std::vector<std::string> instruction;
  size_t n = 0;
};

// Where a store's frames feed the module: resolved once per store by TorchScriptPolicy::InputsFor.
struct ModuleInputs {
  uint32_t dataset = 0;         // the adapter's dataset, as a store index
  int camera = -1;              // store camera index; -1 without an image input
  std::vector<int> state_dims;  // store state columns, in the module's order
  int action_dim = 0;           // the dataset's own action width
};

class TorchScriptPolicy {
 public:
  // Loads `module` (a TorchScript .pt file) and `adapter` (its ModuleAdapter YAML; empty: the
  // adapter.yaml beside the module). Checks that the file's format version is one the linked
  // LibTorch reads, that loss and act exist and take (Dict[str, Tensor]) or (Dict[str, Tensor],
  // List[str]) as the adapter's instruction mode requires, and the same of features when present.
  // Throws Error naming the file and what is wrong; the module is in eval mode.
  static std::unique_ptr<TorchScriptPolicy> Load(const std::filesystem::path& module,
                                                 const std::filesystem::path& adapter = {});
  // An independent copy (parameters and buffers cloned): unlearning edits one, keeps the other.
  std::unique_ptr<TorchScriptPolicy> Clone() const;

  const ModuleAdapter& adapter() const { return adapter_; }
  const std::filesystem::path& path() const { return path_; }
  bool has_features() const { return has_features_; }

  // The store's indices for the adapter's dataset, camera and state names. Throws Error naming
  // the store when one is missing.
  ModuleInputs InputsFor(const store::Store& store) const;

  // The batch of examples[index[0..n)]: each frame's image, state, its action and the next
  // chunk - 1 (the episode's last repeated past its end), and instruction. Requires every example
  // to be of inputs.dataset. Throws Error naming the frame when its image is missing or does not
  // decode. Thread-safe.
  ModuleBatch MakeBatch(const store::Store& store, const ModuleInputs& inputs,
                        const std::vector<FrameExample>& examples, const size_t* index, size_t n) const;
  // An observation for act: one rendered image (BGR 8-bit, any size), the proprioception in the
  // dataset's state layout (read at inputs.state_dims), and the instruction.
  ModuleBatch MakeObservation(const ModuleInputs& inputs, const cv::Mat& bgr, const std::vector<float>& proprio,
                              const std::string& instruction) const;

  // `batch` with its instructions replaced by texts[0..n), the rest shared (tensors are not
  // copied). Requires texts.size() == batch.n. Thread-safe.
  ModuleBatch WithInstructions(const ModuleBatch& batch, const std::vector<std::string>& texts) const;
  // Whether the module is given the same input for instructions a and b: the same string, or the
  // same token ids within the adapter's max_tokens. Thread-safe.
  bool ReadsAlike(const std::string& a, const std::string& b) const;

  // loss(batch): [B] per-example losses, in the autograd graph unless grad mode is off. Throws
  // Error when the call fails (a key the module does not accept names the keys it was given),
  // returns another shape, or any loss is not finite.
  torch::Tensor Loss(const ModuleBatch& batch);
  // features(batch): [B, d]. Throws Error as Loss, and when the module has no features method.
  torch::Tensor Features(const ModuleBatch& batch);
  // act(obs) as [B, steps, action_dim] (a [B, A] result is one step). Throws Error as Loss, and
  // when the action width is not `action_dim`.
  torch::Tensor Act(const ModuleBatch& obs, int action_dim);

  // Runs loss and act on the first frames of `inputs.dataset` in `store` and checks their
  // shapes and values, so that a module and adapter that do not fit fail before any work.
  void CheckOn(const store::Store& store, const ModuleInputs& inputs);

  // The module's parameters by their own (state-dict) names, in the module's order.
  std::vector<std::pair<std::string, torch::Tensor>> NamedParameters() const;
  // The names of stage `s`'s parameters (kStageNames order): those matching the adapter's
  // patterns, or the first default pattern that matches any. Throws Error when a stated pattern
  // matches no parameter (naming it and some names that exist), or when no default matches.
  std::vector<std::string> StageParameters(int s) const;

  void Train(bool on);  // train / eval mode of the module (dropout, batch norm)

  // Writes DIR/module.pt (TorchScript, loadable by torch.jit.load), DIR/model.safetensors (every
  // parameter and buffer under the module's state-dict names, dtype kept) and DIR/adapter.yaml
  // (a copy), replacing DIR atomically.
  void Save(const std::filesystem::path& dir) const;

  torch::jit::Module& module() { return module_; }

 private:
  TorchScriptPolicy() = default;
  torch::IValue Call(const char* method, const ModuleBatch& batch);

  std::filesystem::path path_;
  ModuleAdapter adapter_;
  torch::jit::Module module_;
  bool has_features_ = false;
  std::shared_ptr<InstructionTokenizer> tokenizer_;  // token mode only
};

// The module's closed-loop policies (sim::Policy) for `policy` with a store's `inputs`: each
// predicts a chunk with act and executes adapter.execute of its steps before it predicts again,
// for adapter.horizon steps. The policies borrow `policy` (one at a time; it must outlive them).
SimPolicyFactory TorchScriptSimPolicies(TorchScriptPolicy& policy, const ModuleInputs& inputs);

}  // namespace vlaf::policy

namespace vlaf::policy {

// Per-example losses of `examples` in order, in batches, without gradients (the module in eval
// mode, restored after).
std::vector<float> ExampleLosses(TorchScriptPolicy& policy, const store::Store& store, const ModuleInputs& inputs,
                                 const std::vector<FrameExample>& examples, int batch_size);

// The module's closed loop on `episodes` (and options.probes probes), adapter.horizon steps each.
sim::Metrics RunModuleClosedLoop(TorchScriptPolicy& policy, const ModuleInputs& inputs,
                                 const std::vector<sim::EvalEpisode>& episodes, sim::EvalOptions options);

// EvaluatePolicy for a TorchScript policy (options.model, options.adapter).
EvalReport EvaluateTorchScript(const EvalOptions& options);
// The same on a policy in memory (ignores options.model, .adapter, .splits, .store, .threads).
EvalReport EvaluateModule(TorchScriptPolicy& policy, const splits::SplitsDir& splits, const store::Store& store,
                          const ModuleInputs& inputs, const EvalOptions& options);

}  // namespace vlaf::policy
