#include "policy/config.h"

#include <nlohmann/json.hpp>
#include <set>

#include "util/error.h"
#include "util/yaml_field.h"

namespace vlaf::policy {

namespace {

// Every field once, for YAML, JSON and the unknown-key check alike.
template <typename Visit>
void Fields(PolicyConfig& c, Visit&& v) {
  v("name", c.name);
  v("camera", c.camera);
  v("image_size", c.image_size);
  v("patch_size", c.patch_size);
  v("vision_encoder", c.vision_encoder);
  v("vision_stem", c.vision_stem);
  v("vision_width", c.vision_width);
  v("vision_depth", c.vision_depth);
  v("vision_heads", c.vision_heads);
  v("vision_mlp", c.vision_mlp);
  v("projector_layers", c.projector_layers);
  v("projector_hidden", c.projector_hidden);
  v("width", c.width);
  v("depth", c.depth);
  v("heads", c.heads);
  v("mlp_hidden", c.mlp_hidden);
  v("action_decoding", c.action_decoding);
  v("rope_theta", c.rope_theta);
  v("max_instruction_tokens", c.max_instruction_tokens);
  v("instruction_vocab", c.instruction_vocab);
  v("action_bins", c.action_bins);
  v("action_dim", c.action_dim);
  v("action_chunk", c.action_chunk);
  v("execute_steps", c.execute_steps);
  v("proprio_dim", c.proprio_dim);
  v("epochs", c.epochs);
  v("batch_size", c.batch_size);
  v("lr", c.lr);
  v("weight_decay", c.weight_decay);
  v("clip", c.clip);
  v("schedule", c.schedule);
  v("warmup_steps", c.warmup_steps);
  v("augment", c.augment);
  v("label_sigma_bins", c.label_sigma_bins);
  v("locate_loss", c.locate_loss);
  v("select_episodes", c.select_episodes);
  v("threads", c.threads);
  v("seed", c.seed);
}

void Check(const PolicyConfig& c, const std::string& origin) {
  auto need = [&](bool ok, const char* what) {
    if (!ok) Fail("{}: {}", origin, what);
  };
  need(c.image_size > 0 && c.patch_size > 0 && c.image_size % c.patch_size == 0,
       "image_size must be a positive multiple of patch_size");
  need(c.vision_stem >= 0 && c.vision_stem < 8 && c.patch_size % (1 << c.vision_stem) == 0 &&
           c.vision_width % (1 << c.vision_stem) == 0,
       "patch_size and vision_width must be multiples of 2^vision_stem");
  need(c.vision_width % c.vision_heads == 0 && c.vision_width % 4 == 0,
       "vision_width must be divisible by vision_heads and by 4 (the 2-D sin-cos positions)");
  need(c.width % c.heads == 0 && (c.width / c.heads) % 2 == 0, "width / heads must be even (rotary pairs)");
  need(c.projector_layers == 2 || c.projector_layers == 3, "projector_layers must be 2 or 3");
  need(c.vision_depth >= 1 && c.depth >= 1, "depths must be at least 1");
  need(c.max_instruction_tokens >= 3, "max_instruction_tokens must be at least 3");
  need(c.instruction_vocab >= 16, "instruction_vocab must be at least 16");
  need(c.action_bins >= 2 && c.action_dim >= 1, "action_bins >= 2 and action_dim >= 1");
  need(c.action_chunk >= 1 && c.action_dim % c.action_chunk == 0,
       "action_chunk must be at least 1 and divide action_dim (tokens per frame = step dims x action_chunk)");
  need(c.execute_steps >= 0 && c.execute_steps <= c.action_chunk, "execute_steps must be in [0, action_chunk]");
  need(c.proprio_dim >= 0, "proprio_dim must be non-negative");
  need(c.epochs >= 1 && c.batch_size >= 1, "epochs and batch_size must be positive");
  need(c.lr > 0 && c.clip > 0, "lr and clip must be positive");
  need(c.schedule == "cosine" || c.schedule == "constant", "schedule must be cosine or constant");
  need(c.vision_encoder == "vit" || c.vision_encoder == "film_cnn", "vision_encoder must be vit or film_cnn");
  need(c.vision_encoder != "film_cnn" || (c.vision_width % 4 == 0 && c.vision_depth >= 2 && c.image_size % 4 == 0),
       "film_cnn needs vision_width divisible by 4, vision_depth >= 2 and image_size divisible by 4");
  need(c.action_decoding == "autoregressive" || c.action_decoding == "parallel",
       "action_decoding must be autoregressive or parallel");
  need(c.locate_loss >= 0 && (c.locate_loss == 0 || c.vision_encoder == "film_cnn"),
       "locate_loss must be non-negative, and needs vision_encoder film_cnn");
  need(c.label_sigma_bins >= 0, "label_sigma_bins must be non-negative");
  need(c.select_episodes >= 0, "select_episodes must be non-negative");
}

}  // namespace

PolicyConfig LoadPolicyConfig(const std::filesystem::path& path) {
  PolicyConfig c;
  ReadYamlFields(LoadYamlFile(path), path.string(), [&](auto&& visit) { Fields(c, visit); });
  Check(c, path.string());
  return c;
}

nlohmann::json ToJson(const PolicyConfig& config) {
  PolicyConfig c = config;
  nlohmann::json j = nlohmann::json::object();
  Fields(c, [&](const char* key, auto& field) { j[key] = field; });
  return j;
}

PolicyConfig PolicyConfigFromJson(const nlohmann::json& j, const std::string& origin) {
  PolicyConfig c;
  // Checkpoints saved before select_episodes existed were all selected by token accuracy; before
  // action chunking, every checkpoint predicted one step.
  const std::set<std::string> optional = {"select_episodes", "action_chunk", "execute_steps"};
  Fields(c, [&](const char* key, auto& field) {
    if (!j.contains(key) && optional.count(key)) return;
    if (!j.contains(key)) Fail("{}: missing \"{}\"", origin, key);
    try {
      j.at(key).get_to(field);
    } catch (const nlohmann::json::exception& e) {
      Fail("{}: \"{}\": {}", origin, key, e.what());
    }
  });
  Check(c, origin);
  return c;
}

}  // namespace vlaf::policy
