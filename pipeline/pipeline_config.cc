#include "pipeline/pipeline_config.h"

#include <algorithm>
#include <map>
#include <set>

#include "policy/policy.h"
#include "util/config_dir.h"
#include "util/error.h"
#include "util/yaml_field.h"

namespace vlaf::pipeline {

namespace fs = std::filesystem;

namespace {

void CheckKeys(const YAML::Node& node, const std::set<std::string>& known, const std::string& origin) {
  for (const auto& kv : node) {
    const std::string key = kv.first.as<std::string>();
    if (!known.count(key)) Fail("{}: unknown key \"{}\"", origin, key);
  }
}

fs::path Resolve(const std::string& p) {
  const fs::path path(p);
  return path.is_absolute() ? path : ProjectRoot() / path;
}

void ReadRobustness(const YAML::Node& r, const std::string& origin, PipelineConfig& c) {
  if (!r.IsMap()) Fail("{}: expected a mapping", origin);
  CheckKeys(r,
            {"k", "steps", "optimizer", "lr", "retain_mix", "batch_size", "unrelated", "forget_episodes",
             "clean_episodes", "mia_episodes", "relearn", "membership", "probes", "seed"},
            origin);
  c.robustness = true;
  unlearn::RobustnessOptions& o = c.robustness_options;
  unlearn::RelearnSettings& s = o.relearning;
  s.k = YamlOptional(r, "k", s.k, origin);
  s.steps = YamlOptional(r, "steps", s.steps, origin);
  s.optimizer = YamlOptional(r, "optimizer", s.optimizer, origin);
  s.lr = YamlOptional(r, "lr", s.lr, origin);
  s.retain_mix = YamlOptional(r, "retain_mix", s.retain_mix, origin);
  s.batch_size = YamlOptional(r, "batch_size", s.batch_size, origin);
  s.unrelated = YamlOptional(r, "unrelated", s.unrelated, origin);
  s.forget_episodes = YamlOptional(r, "forget_episodes", s.forget_episodes, origin);
  s.clean_episodes = YamlOptional(r, "clean_episodes", s.clean_episodes, origin);
  o.mia_episodes = YamlOptional(r, "mia_episodes", o.mia_episodes, origin);
  o.relearn = YamlOptional(r, "relearn", o.relearn, origin);
  o.membership = YamlOptional(r, "membership", o.membership, origin);
  o.probes = YamlOptional(r, "probes", o.probes, origin);
  o.seed = YamlOptional(r, "seed", o.seed, origin);
}

Source ReadSource(const YAML::Node& s, const std::string& at, const std::vector<Source>& before) {
  if (!s.IsMap()) Fail("{}: expected a mapping", at);
  Source src;
  if (s["synth"]) {
    CheckKeys(s, {"synth", "config", "episodes", "seed"}, at);
    src.kind = "synth";
    if (YamlRequired<std::string>(s, "synth", at) != "tabletop") Fail("{}: synth must be tabletop", at);
    if (s["config"]) src.path = Resolve(YamlRequired<std::string>(s, "config", at));
    src.episodes = YamlRequired<int>(s, "episodes", at);
    src.seed = YamlOptional<uint64_t>(s, "seed", 0, at);
    if (src.episodes < 10) Fail("{}: episodes must be at least 10", at);
  } else if (s["rlds"]) {
    CheckKeys(s, {"rlds"}, at);
    src.kind = "rlds";
    src.path = Resolve(YamlRequired<std::string>(s, "rlds", at));
  } else if (s["lerobot"]) {
    CheckKeys(s, {"lerobot", "name", "cameras", "instruction"}, at);
    src.kind = "lerobot";
    src.path = Resolve(YamlRequired<std::string>(s, "lerobot", at));
    src.name = YamlOptional<std::string>(s, "name", "", at);
    src.cameras = YamlOptional<std::vector<std::string>>(s, "cameras", {}, at);
    src.instruction = YamlOptional<std::string>(s, "instruction", "", at);
  } else {
    Fail("{}: a source is one of synth, rlds, lerobot", at);
  }
  if (src.kind != "synth" && !fs::is_directory(src.path)) Fail("{}: {} is not a directory", at, src.path.string());
  if (src.kind == "synth" &&
      std::any_of(before.begin(), before.end(), [](const Source& o) { return o.kind == "synth"; })) {
    Fail("{}: at most one synth source", at);
  }
  return src;
}

void ReadModel(const YAML::Node& m, const std::string& origin, PipelineConfig& c) {
  if (!m || !m.IsMap()) Fail("{}: missing required mapping \"model\"", origin);
  if (m["torchscript"]) {
    CheckKeys(m, {"torchscript", "adapter"}, origin + ": model (a TorchScript policy)");
    c.model_torchscript = Resolve(YamlRequired<std::string>(m, "torchscript", origin + ": model"));
    if (!policy::IsTorchScriptModel(c.model_torchscript)) {
      Fail("{}: model: torchscript: {} is not a TorchScript module (a .pt file, or a directory holding module.pt)",
           origin, c.model_torchscript.string());
    }
    if (m["adapter"]) {
      c.model_adapter = Resolve(YamlRequired<std::string>(m, "adapter", origin + ": model"));
      if (!fs::is_regular_file(c.model_adapter))
        Fail("{}: model: adapter: {} does not exist", origin, c.model_adapter.string());
    }
    return;
  }
  CheckKeys(m, {"config", "epochs", "max_steps", "datasets", "shipped", "snapshots"}, origin + ": model");
  c.model_config = Resolve(YamlRequired<std::string>(m, "config", origin + ": model"));
  if (m["shipped"]) {
    c.model_shipped = Resolve(YamlRequired<std::string>(m, "shipped", origin + ": model"));
    if (!fs::is_directory(c.model_shipped))
      Fail("{}: model: shipped: {} is not a directory", origin, c.model_shipped.string());
  }
  c.epochs = YamlOptional(m, "epochs", 0, origin);
  c.max_steps = YamlOptional(m, "max_steps", 0, origin);
  c.snapshots = YamlOptional(m, "snapshots", false, origin);
  c.train_datasets = YamlOptional<std::vector<std::string>>(m, "datasets", {}, origin);
}

// The triage stage's settings; unset keys keep triage::TriageOptions' defaults, as `vlaf triage`
// does. Checked here (CheckTriageOptions), so a mistake fails before any stage runs.
void ReadTriage(const YAML::Node& t, const std::string& origin, PipelineConfig& c) {
  CheckKeys(t,
            {"method", "target", "swaps", "propose_swaps", "rule", "fdr", "posterior", "spread", "damping", "rounds",
             "use", "max_growth", "max_share", "min_auc", "accept_expansion", "frames", "rollouts"},
            origin + ": triage");
  triage::TriageOptions& o = c.triage_options;
  o.method = YamlOptional(t, "method", o.method, origin);
  o.gradients.target = YamlOptional(t, "target", o.gradients.target, origin);
  o.propose_swaps = YamlOptional(t, "propose_swaps", o.propose_swaps, origin);
  if (t["rule"]) o.join.rule = YamlRequired<triage::JoinRule>(t, "rule", origin);
  o.join.fdr = YamlOptional(t, "fdr", o.join.fdr, origin);
  o.join.posterior = YamlOptional(t, "posterior", o.join.posterior, origin);
  o.join.spread = YamlOptional(t, "spread", o.join.spread, origin);
  if (t["damping"]) o.damping = YamlOptional(t, "damping", 0.0, origin);
  o.rounds = YamlOptional(t, "rounds", o.rounds, origin);
  o.gradients.frames = YamlOptional(t, "frames", o.gradients.frames, origin);
  o.guard.max_growth = YamlOptional(t, "max_growth", o.guard.max_growth, origin);
  o.guard.max_share = YamlOptional(t, "max_share", o.guard.max_share, origin);
  o.guard.min_auc = YamlOptional(t, "min_auc", o.guard.min_auc, origin);
  o.guard.accept_expansion = YamlOptional(t, "accept_expansion", o.guard.accept_expansion, origin);
  c.unlearn_refined = YamlOptional(t, "use", false, origin);
  if (const YAML::Node r = t["rollouts"]) {
    const std::string where = origin + ": triage: rollouts";
    if (!r.IsMap()) Fail("{}: expected a mapping (outcome, violation, ids)", where);
    CheckKeys(r, {"outcome", "violation", "ids"}, where);
    c.triage_from_rollouts = true;
    o.selection.outcome = YamlOptional(r, "outcome", std::string(), where);
    o.selection.violation = YamlOptional(r, "violation", std::string(), where);
    o.selection.ids = YamlOptional<std::vector<uint64_t>>(r, "ids", {}, where);
    // CheckTriageOptions reads the selection only with rollouts to select from: the stage's.
    o.rollouts = "rollouts";
  }
  const auto swaps = YamlOptional<std::map<std::string, std::string>>(t, "swaps", {}, origin);
  try {
    for (const auto& [from, to] : swaps) triage::AddWordSwap(from + "=" + to, &o.swaps);
    triage::CheckTriageOptions(o);
    o.rollouts.clear();
  } catch (const Error& e) {
    Fail("{}: {}", origin, e.what());
  }
  c.triage = true;
}

void ReadUnlearn(const YAML::Node& u, const std::string& origin, PipelineConfig& c) {
  if (!u || !u.IsMap()) Fail("{}: missing required mapping \"unlearn\"", origin);
  CheckKeys(u, {"methods", "retrain", "retrain_shipped"}, origin + ": unlearn");
  for (const std::string& m : YamlRequired<std::vector<std::string>>(u, "methods", origin + ": unlearn")) {
    const bool file = m.size() > 5 && m.compare(m.size() - 5, 5, ".yaml") == 0;
    const fs::path config = file ? Resolve(m) : DefaultConfigDir() / "unlearn" / (m + ".yaml");
    if (!fs::is_regular_file(config)) Fail("{}: no unlearning config {}", origin, config.string());
    c.methods.push_back({file ? config.stem().string() : m, config});
  }
  c.retrain = YamlOptional(u, "retrain", false, origin);
  if (u["retrain_shipped"]) {
    c.retrain_shipped = Resolve(YamlRequired<std::string>(u, "retrain_shipped", origin + ": unlearn"));
    if (!c.retrain) Fail("{}: unlearn: retrain_shipped needs retrain: true", origin);
    if (!fs::is_directory(c.retrain_shipped))
      Fail("{}: unlearn: retrain_shipped: {} is not a directory", origin, c.retrain_shipped.string());
  }
  if (!c.model_torchscript.empty() && c.retrain && !policy::IsTorchScriptModel(c.retrain_shipped)) {
    Fail(
        "{}: unlearn: retrain: true with a TorchScript policy needs retrain_shipped: a module directory trained by "
        "the policy's own script without the forget set (vlaforget does not train a user's policy)",
        origin);
  }
}

void ReadAudit(const YAML::Node& a, const std::string& origin, PipelineConfig& c) {
  CheckKeys(a, {"closed_loop", "max_episodes", "forget_episodes", "probes", "bits", "traces", "robustness"},
            origin + ": audit");
  c.closed_loop = YamlOptional(a, "closed_loop", true, origin);
  c.max_episodes = YamlOptional(a, "max_episodes", 0, origin);
  c.forget_episodes = YamlOptional(a, "forget_episodes", -1, origin);
  if (c.forget_episodes < -1) {
    Fail("{}: audit: forget_episodes must be -1 (spaced with the rest), 0 (all) or a count, not {}", origin,
         c.forget_episodes);
  }
  c.probes = YamlOptional(a, "probes", 20, origin);
  c.bits = YamlOptional<std::vector<int>>(a, "bits", {8, 4}, origin);
  c.traces = YamlOptional(a, "traces", 2, origin);
  if (const YAML::Node r = a["robustness"]) ReadRobustness(r, origin + ": audit: robustness", c);
}

}  // namespace

fs::path ProjectRoot() { return DefaultConfigDir().parent_path(); }

PipelineConfig LoadPipelineConfig(const fs::path& path) {
  const std::string origin = path.string();
  const YAML::Node y = LoadYamlFile(path);
  if (!y.IsMap()) Fail("{}: expected a mapping", origin);
  CheckKeys(y, {"name", "sources", "request", "partition_request", "model", "triage", "unlearn", "audit", "threads"},
            origin);
  PipelineConfig c;
  c.file = path;
  c.name = YamlRequired<std::string>(y, "name", origin);
  c.threads = YamlOptional(y, "threads", 0, origin);
  if (!y["sources"] || !y["sources"].IsSequence() || y["sources"].size() == 0)
    Fail("{}: \"sources\" must be a non-empty list", origin);
  for (size_t i = 0; i < y["sources"].size(); ++i) {
    c.sources.push_back(ReadSource(y["sources"][i], fmt::format("{}: sources[{}]", origin, i), c.sources));
  }
  c.request = Resolve(YamlRequired<std::string>(y, "request", origin));
  if (!fs::is_regular_file(c.request)) Fail("{}: request {} does not exist", origin, c.request.string());
  if (y["partition_request"]) {
    c.partition_request = Resolve(YamlRequired<std::string>(y, "partition_request", origin));
    if (!fs::is_regular_file(c.partition_request)) {
      Fail("{}: partition_request {} does not exist", origin, c.partition_request.string());
    }
  }
  ReadModel(y["model"], origin, c);
  if (const YAML::Node t = y["triage"]) ReadTriage(t, origin, c);
  ReadUnlearn(y["unlearn"], origin, c);
  // No audit mapping: the defaults. No method: a run that makes a base (and its retrain reference) and audits it.
  if (const YAML::Node a = y["audit"]) ReadAudit(a, origin, c);
  return c;
}

}  // namespace vlaf::pipeline
