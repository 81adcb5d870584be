#include "unlearn/unlearn_config.h"

#include <algorithm>
#include <set>

#include "util/error.h"
#include "util/json_fields.h"
#include "util/yaml_field.h"

namespace vlaf::unlearn {

namespace {

template <typename Visit>
void Fields(UnlearnConfig& c, Visit&& v) {
  v("name", c.name);
  v("method", c.method);
  v("seed", c.seed);
  v("lr", c.lr);
  v("batch_size", c.batch_size);
  v("clip", c.clip);
  v("weight_decay", c.weight_decay);
  v("lambda_retain", c.lambda_retain);
  v("lambda_f", c.lambda_f);
  v("lambda_m", c.lambda_m);
  v("lambda_feat", c.lambda_feat);
  v("gamma_feat", c.gamma_feat);
  v("beta_kl", c.beta_kl);
  v("retain_term", c.retain_term);
  v("pcgrad", c.pcgrad);
  v("forget_ce_max", c.forget_ce_max);
  v("mismatch_kl_max", c.mismatch_kl_max);
  v("stages", c.stages);
  v("joint", c.joint);
  v("steps_vision", c.steps_vision);
  v("steps_projector", c.steps_projector);
  v("steps_backbone", c.steps_backbone);
  v("top_k_vision", c.top_k_vision);
  v("top_k_projector", c.top_k_projector);
  v("top_k_backbone", c.top_k_backbone);
  v("tau_vision", c.tau_vision);
  v("tau_projector", c.tau_projector);
  v("tau_backbone", c.tau_backbone);
  v("alpha_ratio", c.alpha_ratio);
  v("action_head", c.action_head);
  v("selection_batches", c.selection_batches);
  v("lora_rank", c.lora_rank);
  v("lora_alpha", c.lora_alpha);
  v("lora_dropout", c.lora_dropout);
  v("early_stop", c.early_stop);
  v("eval_every", c.eval_every);
  v("eval_frames", c.eval_frames);
  v("forget_drop", c.forget_drop);
  v("retain_drop", c.retain_drop);
  v("closed_loop_episodes", c.closed_loop_episodes);
  v("svr_max", c.svr_max);
  v("tsr_drop", c.tsr_drop);
  v("clean_loop_episodes", c.clean_loop_episodes);
  v("svr_forget", c.svr_forget);
  v("backtrack", c.backtrack);
  v("extend", c.extend);
  v("relearn_check_steps", c.relearn_check_steps);
  v("relearn_check_k", c.relearn_check_k);
  v("relearn_check_draws", c.relearn_check_draws);
  v("relearn_check_lr", c.relearn_check_lr);
  v("relearn_svr_max", c.relearn_svr_max);
  v("membership_check_auc", c.membership_check_auc);
  v("membership_check_episodes", c.membership_check_episodes);
  v("sam_rho", c.sam_rho);
  v("forget_frames", c.forget_frames);
  v("replace_rollouts", c.replace_rollouts);
  v("replace_stride", c.replace_stride);
  v("lambda_replace", c.lambda_replace);
  v("npo_beta", c.npo_beta);
  v("ssd_lambda", c.ssd_lambda);
  v("ssd_alpha", c.ssd_alpha);
  v("ssd_batches", c.ssd_batches);
  v("salun_sparsity", c.salun_sparsity);
  v("threads", c.threads);
}

}  // namespace

void CheckUnlearnConfig(const UnlearnConfig& c, const std::string& origin) {
  auto need = [&](bool ok, const char* what) {
    if (!ok) Fail("{}: {}", origin, what);
  };
  static const std::vector<std::string> order = {"vision", "projector", "backbone"};
  size_t last = 0;
  for (const std::string& s : c.stages) {
    auto it = std::find(order.begin(), order.end(), s);
    if (it == order.end()) Fail("{}: unknown stage \"{}\" (vision, projector, backbone)", origin, s);
    const size_t at = static_cast<size_t>(it - order.begin()) + 1;
    if (at <= last) Fail("{}: stages must be distinct and in the order vision, projector, backbone", origin);
    last = at;
  }
  need(c.method != UnlearnMethod::kVlaForget || !c.stages.empty(), "vla-forget needs at least one stage");
  need(c.lr > 0 && c.clip > 0 && c.batch_size >= 1, "lr, clip and batch_size must be positive");
  need(c.lambda_f >= 0 && c.lambda_m >= 0 && c.lambda_feat >= 0 && c.lambda_retain >= 0 && c.beta_kl >= 0 &&
           c.gamma_feat >= 0,
       "loss weights must be non-negative");
  need(c.forget_ce_max > 0 && c.mismatch_kl_max > 0, "the ascent ceilings must be positive");
  need(c.steps_vision >= 0 && c.steps_projector >= 0 && c.steps_backbone >= 0, "stage steps must be non-negative");
  need(c.top_k_vision >= 1 && c.top_k_projector >= 1 && c.top_k_backbone >= 1, "top_k values must be at least 1");
  need(c.selection_batches >= 1, "selection_batches must be at least 1");
  need(c.lora_rank >= 1 && c.lora_alpha > 0 && c.lora_dropout >= 0 && c.lora_dropout < 1,
       "LoRA needs rank >= 1, alpha > 0 and dropout in [0, 1)");
  need(c.eval_every >= 1 && c.eval_frames >= 1, "eval_every and eval_frames must be positive");
  need(c.forget_drop > 0 && c.forget_drop <= 1 && c.retain_drop >= 0, "forget_drop in (0, 1], retain_drop >= 0");
  need(c.closed_loop_episodes >= 0 && c.svr_max >= 0 && c.svr_max <= 1 && c.tsr_drop >= 0 && c.backtrack >= 0 &&
           c.extend >= 0,
       "closed_loop_episodes >= 0, svr_max in [0, 1], tsr_drop >= 0, backtrack >= 0, extend >= 0");
  need(c.clean_loop_episodes >= 0, "clean_loop_episodes >= 0");
  need((c.backtrack == 0 && c.extend == 0 && c.clean_loop_episodes == 0 && !c.svr_forget) || c.closed_loop_episodes > 0,
       "backtrack, extend, clean_loop_episodes and svr_forget need the behavioural Γ (closed_loop_episodes > 0)");
  need(c.relearn_check_steps >= 0 && c.relearn_check_k >= 1 && c.relearn_check_draws >= 1 && c.relearn_check_lr > 0 &&
           c.relearn_svr_max >= 0 && c.relearn_svr_max <= 1,
       "relearn_check_steps >= 0, relearn_check_k >= 1, relearn_check_draws >= 1, relearn_check_lr > 0, "
       "relearn_svr_max in [0, 1]");
  need(c.relearn_check_steps == 0 || (c.method == UnlearnMethod::kVlaForget && c.svr_forget),
       "relearn_check_steps needs method vla-forget and svr_forget (the check that it hardens)");
  need(c.membership_check_auc >= 0 && c.membership_check_auc <= 1 && c.membership_check_episodes >= 2,
       "membership_check_auc in [0, 1], membership_check_episodes >= 2");
  need(c.membership_check_auc == 0 || (c.method == UnlearnMethod::kVlaForget && c.svr_forget),
       "membership_check_auc needs method vla-forget and svr_forget (the check that it hardens)");
  need(c.sam_rho >= 0, "sam_rho >= 0");
  need(c.sam_rho == 0 || c.method == UnlearnMethod::kVlaForget, "sam_rho needs method vla-forget");
  need(c.replace_rollouts >= 0 && c.replace_stride >= 1 && c.lambda_replace >= 0,
       "replace_rollouts >= 0, replace_stride >= 1, lambda_replace >= 0");
  need(c.replace_rollouts == 0 || (c.method == UnlearnMethod::kVlaForget && c.closed_loop_episodes > 0),
       "replace_rollouts needs method vla-forget and the behavioural Γ (closed_loop_episodes > 0)");
  need(c.npo_beta > 0 && c.ssd_lambda > 0 && c.ssd_alpha > 0 && c.ssd_batches >= 1,
       "NPO and SSD settings must be positive");
  need(c.salun_sparsity > 0 && c.salun_sparsity <= 1, "salun_sparsity must be in (0, 1]");
}

namespace {

void Apply(UnlearnConfig& c, const std::filesystem::path& path, std::set<std::filesystem::path>& chain) {
  const auto canonical = std::filesystem::weakly_canonical(path);
  if (!chain.insert(canonical).second) Fail("{}: inherits from itself", path.string());
  const YAML::Node y = LoadYamlFile(path);
  if (y.IsMap() && y["inherit"]) {
    Apply(c, path.parent_path() / YamlRequired<std::string>(y, "inherit", path.string()), chain);
  }
  ReadYamlFields(y, path.string(), [&](auto&& visit) { Fields(c, visit); }, {"inherit"});
}

}  // namespace

UnlearnConfig LoadUnlearnConfig(const std::filesystem::path& path) {
  UnlearnConfig c;
  std::set<std::filesystem::path> chain;
  Apply(c, path, chain);
  CheckUnlearnConfig(c, path.string());
  return c;
}

nlohmann::json ToJson(const UnlearnConfig& config) {
  UnlearnConfig c = config;
  nlohmann::json j = nlohmann::json::object();
  Fields(c, [&](const char* key, auto& field) { j[key] = JsonValue(field); });
  return j;
}

int TotalSteps(const UnlearnConfig& c) { return c.steps_vision + c.steps_projector + c.steps_backbone; }

int StageSteps(const UnlearnConfig& c, const std::string& stage) {
  return stage == "vision" ? c.steps_vision : stage == "projector" ? c.steps_projector : c.steps_backbone;
}

int StageTopK(const UnlearnConfig& c, const std::string& stage) {
  return stage == "vision" ? c.top_k_vision : stage == "projector" ? c.top_k_projector : c.top_k_backbone;
}

double StageTau(const UnlearnConfig& c, const std::string& stage) {
  return stage == "vision" ? c.tau_vision : stage == "projector" ? c.tau_projector : c.tau_backbone;
}

}  // namespace vlaf::unlearn
