// The policy's configuration: model shape and training recipe, read from configs/models/*.yaml
// and saved with every checkpoint.
#pragma once

#include <filesystem>
#include <string>

#include <nlohmann/json_fwd.hpp>

namespace vlaf::policy {

struct PolicyConfig {
  std::string name = "small";
  // Input.
  std::string camera = "image";  // the store camera the policy sees
  int image_size = 64;           // images are resized to image_size x image_size
  int patch_size = 8;
  // The vision encoder: "vit" (OpenVLA's shape: patches, positions, transformer blocks) or
  // "film_cnn" (the small-data behaviour-cloning encoder of RT-1 and BC-Z: CoordConv input, 3x3
  // convolutions whose channels the instruction modulates (FiLM), spatial-softmax keypoints as
  // one visual token). From scratch on a few thousand demonstrations the ViT does not learn
  // where the instructed object is; the FiLM CNN does (docs/results/2026-12-15-policy-vit.md). For film_cnn,
  // vision_depth is the number of convolution blocks (the first two stride 2) and vision_width
  // the keypoint vector's length (2 coordinates per channel of the last block).
  std::string vision_encoder = "vit";
  // Vision encoder (ViT). `vision_stem` 3x3 stride-2 convolutions (GELU after each; conv i has
  // vision_width / 2^(vision_stem - 1 - i) channels) run before the patch embedding, which then
  // spans patch_size / 2^vision_stem of their pixels: together they still cut the image into
  // patch_size patches. A linear patch embedding over raw pixels learns small, position-dependent
  // details (an open or closed gripper) far more slowly than a convolutional stem does (Xiao et
  // al. 2021, "Early convolutions help transformers see better"; see docs/results/2026-12-15-policy-vit.md).
  int vision_stem = 0;
  int vision_width = 128, vision_depth = 4, vision_heads = 4, vision_mlp = 256;
  // Projector: `projector_layers` Linear layers (2 or 3) with GELU between.
  int projector_layers = 2, projector_hidden = 256;
  // Backbone (Llama-style decoder).
  int width = 192, depth = 4, heads = 4, mlp_hidden = 512;
  // "autoregressive": action token a is predicted from the tokens < a (teacher-forced in
  // training, OpenVLA's decoding). "parallel": the backbone reads one learned query per action
  // dimension after the instruction and predicts all of them in one pass (OpenVLA-OFT's parallel
  // decoding), so no action token can copy its predecessor's teacher-forced value.
  std::string action_decoding = "autoregressive";
  double rope_theta = 10000;
  int max_instruction_tokens = 16;  // including the start and end markers
  int instruction_vocab = 256;      // sentencepiece vocabulary trained on the store
  int action_bins = 256;
  int action_dim = 7;  // action tokens per frame: the step's dims x action_chunk
  // Action chunking (ACT, Diffusion Policy, OpenVLA-OFT): from frame t the policy predicts the
  // actions of steps t .. t + action_chunk - 1 (action_dim / action_chunk dims each, step t's
  // first; past the episode's end its last action repeats) and, in closed loop, executes the
  // first `execute_steps` of them (0: all) before it looks again. With absolute position targets
  // (PushT) a one-step policy can copy the current position from its input and stand still, a
  // local optimum of the token loss; the chunk's later targets cannot be copied. 1: one step,
  // as OpenVLA.
  int action_chunk = 1;
  int execute_steps = 0;
  // Proprioception: with proprio_dim > 0 the first proprio_dim state dimensions (normalised,
  // policy/state_normalizer.h) enter the backbone as one token after the visual tokens, through
  // the Linear "proprio" (OpenVLA-OFT, Octo and pi0 all read the robot state). Without it the
  // policy must read the gripper's height and whether it holds something off a top-down image.
  int proprio_dim = 0;
  // Training.
  int epochs = 10, batch_size = 64;
  double lr = 1e-3, weight_decay = 0.01, clip = 1.0;
  std::string schedule = "cosine";  // cosine | constant (both after `warmup_steps` of linear warm-up)
  int warmup_steps = 20;
  bool augment = false;  // random +-2 px shifts and brightness jitter
  // Soft targets: a Gaussian over neighbouring action bins (this many bins wide) instead of one
  // bin; 0 is plain one-hot cross-entropy. Demonstration noise spreads a step's target over
  // several bins, and a soft target lets nearby bins share the signal.
  double label_sigma_bins = 0;
  // Supervised localisation (film_cnn only): weight of an auxiliary mean-squared error on the
  // table position (x, y in [-1, 1]) of the object the demonstration grasps, predicted from the
  // keypoints and the instruction by the head "vision.locate". The labels come from the tabletop
  // episodes' metadata (scene, grasped) and are used in training only: the policy sees the image,
  // the state and the instruction. 0 turns the loss off. Frames without the metadata add nothing.
  double locate_loss = 0;
  // Which epoch the checkpoint keeps. 0: the best validation token accuracy. N > 0: the best
  // closed-loop success on N evenly spaced clean validation episodes (ties: token accuracy),
  // because token accuracy does not see what decides closed-loop success: from one epoch to the
  // next the same recipe swings between TSR 0 and 1 at the same accuracy
  // (docs/results/2026-12-16-policy-base-training.md).
  int select_episodes = 0;
  int threads = 0;  // torch intra-op threads; 0: hardware concurrency
  uint64_t seed = 0;

  // The sequence the backbone sees: visual tokens (+ the proprio token) + instruction + action tokens.
  int num_patches() const {
    return vision_encoder == "film_cnn" ? 1 : (image_size / patch_size) * (image_size / patch_size);
  }
  int step_dim() const { return action_dim / action_chunk; }
  int prefix_tokens() const { return num_patches() + (proprio_dim > 0 ? 1 : 0); }
  int sequence_length() const { return prefix_tokens() + max_instruction_tokens + action_dim; }
};

// Reads a config YAML. Unknown keys and invalid shapes (image not divisible by patch, widths not
// divisible by heads) are Errors naming the file and key.
PolicyConfig LoadPolicyConfig(const std::filesystem::path& path);
nlohmann::json ToJson(const PolicyConfig& c);
PolicyConfig PolicyConfigFromJson(const nlohmann::json& j, const std::string& origin);

}  // namespace vlaf::policy
