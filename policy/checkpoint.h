// A trained policy on disk and in memory (torch-side; for policy/, triage/ and unlearn/).
//
// A checkpoint directory holds config.yaml (the PolicyConfig), model.safetensors (every
// parameter by its module name, float32), tokenizer.model (sentencepiece), action_stats.json
// (the action tokenizer of each dataset: q01, q99, bins, vocabulary size), with proprio input
// state_stats.json (each dataset's state normalizer: q01, q99) and policy.json
// (vocabulary size, pad id, closed-loop horizon, training summary). Loading it reproduces the
// saved model's outputs exactly.
#pragma once

#include <filesystem>
#include <map>
#include <string>

#include <nlohmann/json.hpp>

#include "policy/action_tokenizer.h"
#include "policy/config.h"
#include "policy/instruction_tokenizer.h"
#include "policy/model.h"
#include "policy/safetensors.h"
#include "policy/state_normalizer.h"

namespace vlaf::policy {

struct Checkpoint {
  PolicyConfig config;
  InstructionTokenizer instruction;
  std::map<std::string, ActionTokenizer> actions;  // by dataset name
  std::map<std::string, StateNormalizer> states;   // by dataset name; empty without proprio input
  int horizon = 0;                                 // closed-loop steps per episode
  nlohmann::json info = nlohmann::json::object();  // training summary
  VlaModel model{nullptr};
};

// Throws Error naming the file on anything missing, malformed or not matching the config.
Checkpoint LoadCheckpoint(const std::filesystem::path& dir);
// Writes `c` as the directory `dir`, replacing it atomically.
void SaveCheckpoint(const Checkpoint& c, const std::filesystem::path& dir);
// An independent copy of `c` made in memory: the same tokenizers, statistics and info, the
// model's weights and buffers copied (training one leaves the other as it was), in eval mode.
Checkpoint CloneCheckpoint(const Checkpoint& c);

// A tensor as a float32 safetensors entry, and back (a copy; throws Error naming `origin` and
// `name` when the entry is not F32).
SafeTensor ToSafeTensor(const torch::Tensor& tensor);
torch::Tensor FromSafeTensor(const SafeTensor& entry, const std::string& origin, const std::string& name);

// The module's parameters and buffers by name, as float32 safetensors entries.
std::map<std::string, SafeTensor> ModuleTensors(const torch::nn::Module& module);
// Copies `tensors` into the module's parameters. Throws Error naming `origin` when a name is
// missing or extra or a shape differs.
void LoadModuleTensors(torch::nn::Module& module, const std::map<std::string, SafeTensor>& tensors,
                       const std::string& origin);

}  // namespace vlaf::policy
