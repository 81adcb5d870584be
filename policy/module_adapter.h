// How vlaforget feeds a user's TorchScript policy (policy/torchscript_policy.h): the adapter
// YAML that says which store camera and state dims make the module's inputs, in what image
// layout, how actions are chunked, how instructions are given (token ids from a sentencepiece
// model, or the raw strings), and which parameter names form VLA-Forget's three stages. The
// format is docs/byo-policy.md's. Torch-free.
#pragma once

#include <array>
#include <filesystem>
#include <string>
#include <vector>

namespace vlaf::policy {

// The stages VLA-Forget edits in turn: θ_V, θ_P, θ_L.
inline constexpr std::array<const char*, 3> kStageNames = {"vision", "projector", "backbone"};

struct ModuleAdapter {
  std::filesystem::path origin;  // the YAML file, for messages
  std::string dataset;           // the store dataset whose action space the module acts in
  std::string camera;            // store camera name; empty with image layout "none"
  // The image input: "nhwc_uint8" (RGB or BGR bytes, [B, H, W, 3]) or "nchw_float"
  // ((pixel / 255 - mean) / std, [B, 3, H, W]), resized to size x size; "none": no image key.
  std::string image_layout = "nhwc_uint8";
  int image_size = 96;
  std::string channels = "rgb";  // "rgb" | "bgr"
  std::array<float, 3> mean = {0, 0, 0}, std = {1, 1, 1};
  // State dims by the dataset's state names; `all_state`: every dim in the dataset's order;
  // neither: no state key.
  bool all_state = false;
  std::vector<std::string> state;
  int chunk = 1;     // a batch's action holds this many steps [B, chunk, A]
  int execute = 0;   // closed loop: steps of a predicted chunk run before the
                     // next prediction (0: the whole chunk)
  int horizon = 60;  // closed-loop steps per episode
  // Instructions: raw strings (a List[str] second argument of every method), or token ids from
  // this sentencepiece model under the instruction key, left-padded to max_tokens.
  bool instruction_strings = true;
  std::filesystem::path tokenizer;  // relative paths are relative to the adapter file
  int max_tokens = 16;
  // The batch keys the module reads.
  std::string image_key = "image", state_key = "state", action_key = "action", instruction_key = "instruction";
  // Per stage (kStageNames order): parameter-name patterns ("a.b" matches a.b and a.b.*; "*"
  // matches within a name); empty: the ecosystem's defaults (DefaultStagePatterns).
  std::array<std::vector<std::string>, 3> stages;
};

// Reads the adapter at `path`. Throws Error naming the file and key on a missing, unknown or bad
// key (an unknown layout, a chunk below 1, a tokenizer file that does not exist).
ModuleAdapter LoadModuleAdapter(const std::filesystem::path& path);

// The default patterns of stage `s`, tried in order until one matches: Hugging Face LLaVA /
// PaliGemma (vision_tower, multi_modal_projector, language_model), OpenVLA (vision_backbone,
// projector, llm_backbone), SmolVLA (vision_model, connector, text_model), and vlaforget's own
// (vision, projector, backbone).
const std::vector<std::string>& DefaultStagePatterns(int s);

// Whether parameter `name` matches `pattern` (above).
bool MatchesStagePattern(const std::string& name, const std::string& pattern);

}  // namespace vlaf::policy
