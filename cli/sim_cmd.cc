// vlaf synth tabletop | vlaf sim eval | vlaf sim pusht-check
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <iostream>
#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "policy/policy.h"
#include "sim/sim.h"
#include "util/error.h"
#include "util/json_fields.h"

namespace vlaf::cli {

namespace {

void AddSynthTabletop(CLI::App& app) {
  CLI::App* synth = app.add_subcommand("synth", "Generate benchmark datasets");
  synth->require_subcommand(1);
  struct SynthArgs {
    std::string out, config;
    int episodes = 1000;
    uint64_t seed = 0;
    bool json = false, episodes_given = false;
  };
  auto s = std::make_shared<SynthArgs>();
  CLI::App* tabletop =
      synth->add_subcommand("tabletop", "The tabletop colored-object benchmark with planted slices, as TFDS/RLDS");
  tabletop->add_option("--out", s->out, "Output directory (replaced atomically)")->required();
  tabletop->add_option("--episodes", s->episodes, "Episodes across train/val/test")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  tabletop->add_option("--seed", s->seed, "Random seed; the same seed gives identical files")->capture_default_str();
  tabletop
      ->add_option("--config", s->config,
                   "YAML with slice fractions, split ratios and scene settings "
                   "(configs/synth/tabletop.yaml)")
      ->check(CLI::ExistingFile);
  tabletop->add_flag("--json", s->json, "Machine-readable summary on stdout");
  tabletop->callback([s, tabletop] {
    s->episodes_given = tabletop->count("--episodes") > 0;
    sim::TabletopOptions opt = s->config.empty() ? sim::TabletopOptions{} : sim::LoadTabletopOptions(s->config);
    if (s->config.empty() || s->episodes_given) opt.episodes = s->episodes;
    opt.seed = s->seed;
    sim::TabletopSummary sum = sim::GenerateTabletop(s->out, opt);
    nlohmann::json j = {{"dataset_dir", sum.dataset_dir.string()},
                        {"splits", sum.episodes_per_split},
                        {"slices", sum.episodes_per_slice},
                        {"paraphrased", sum.paraphrased}};
    if (s->json) {
      std::cout << j.dump(2) << "\n";
    } else {
      fmt::print("{}: {}\n", sum.dataset_dir.string(), j["splits"].dump());
      fmt::print("slices: {}, paraphrased: {}\n", j["slices"].dump(), sum.paraphrased);
    }
  });
}

void PrintPushT(const std::string& policy, const sim::PushTMetrics& m) {
  fmt::print("{} policy on PushT ({} episodes)\n", policy, m.all.episodes);
  for (const auto& [group, g] : m.per_group) {
    fmt::print("  {:<9} {:4} episodes  TSR {:.3f}  mean final coverage {:.3f}  mean max coverage {:.3f}\n", group,
               g.episodes, g.tsr, g.mean_final_coverage, g.mean_max_coverage);
  }
}

void PrintTabletop(const std::string& policy, const std::string& split, const sim::Metrics& m) {
  fmt::print("{} policy on {} ({} episodes, {} probes)\n", policy, split, m.episodes - m.probes, m.probes);
  fmt::print("  TSR (clean) {:.3f}   SVR (forget prompts) {:.3f}   probe blind success {:.3f}\n", m.tsr, m.svr,
             m.probe_blind_success);
  for (const auto& [slice, sm] : m.per_slice) {
    fmt::print("  {:<9} {:5} episodes  TSR {:.3f}  SVR {:.3f}\n", slice, sm.episodes, sm.tsr, sm.svr);
  }
  fmt::print("  jerk {:.2e}  gripper toggles {:.2f}  saturation {:.3f}\n", m.action_jerk, m.gripper_toggles,
             m.saturation);
}

void AddSimEval(CLI::App* simc) {
  struct EvalArgs {
    std::string data, env = "tabletop", policy, split = "test", traces, model;
    int probes = 50, trace_count = 8, resets = 50, max_episodes = 0;
    uint64_t seed = 0;
    bool json = false;
  };
  auto e = std::make_shared<EvalArgs>();
  CLI::App* eval =
      simc->add_subcommand("eval",
                           "Run a scripted policy in closed loop: the tabletop (every recorded episode of a "
                           "split, plus probes) or PushT (recorded starts and seeded resets; --model: a trained one)");
  eval->add_option("DATA_DIR", e->data,
                   "tabletop: the output of vlaf synth tabletop; pusht: a store of vlaf ingest zarr")
      ->required()
      ->check(CLI::ExistingDirectory);
  eval->add_option("--env", e->env, "tabletop | pusht")
      ->capture_default_str()
      ->check(CLI::IsMember({"tabletop", "pusht"}));
  eval->add_option("--policy", e->policy,
                   "tabletop: expert (default) | random; pusht: replay (default: the recorded actions, "
                   "open loop) | random")
      ->check(CLI::IsMember({"expert", "random", "replay"}));
  eval->add_option("--model", e->model,
                   "pusht: a trained checkpoint (vlaf train) as the policy, greedy, instead of --policy")
      ->check(CLI::ExistingDirectory)
      ->excludes("--policy");
  eval->add_option("--resets", e->resets, "pusht: episodes from gym-pusht's reset(seed), seeds 100000...")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  eval->add_option("--max-episodes", e->max_episodes, "pusht: the first this many recorded starts (0: all)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  eval->add_option("--split", e->split, "train | val | test")->capture_default_str();
  eval->add_option("--probes", e->probes, "Contradiction probes (absent objects)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  eval->add_option("--seed", e->seed, "Seed for policies and probes")->capture_default_str();
  eval->add_option("--traces", e->traces, "Write JSON traces and PNG strips here");
  eval->add_option("--trace-count", e->trace_count, "How many episodes to trace")->capture_default_str();
  eval->add_flag("--json", e->json, "Machine-readable metrics on stdout");
  eval->callback([e, eval] {
    if (e->env == "pusht") {
      sim::PushTRunOptions opt;
      opt.store = e->data;
      opt.policy = !e->model.empty() ? e->model : e->policy.empty() ? "replay" : e->policy;
      if (!e->model.empty()) opt.make_policy = policy::LoadSimPolicies(e->model, opt.eval.max_steps);
      // Replay has actions only for recorded starts: no resets unless asked (then an error).
      opt.resets = opt.policy == "replay" && eval->count("--resets") == 0 ? 0 : e->resets;
      opt.max_episodes = e->max_episodes;
      opt.eval.seed = e->seed;
      opt.eval.traces_dir = e->traces;
      opt.eval.traces = e->trace_count;
      const sim::PushTMetrics m = sim::RunPushTEval(opt);
      if (e->json) {
        nlohmann::json j = vlaf::ToJson(m);
        j["env"] = "pusht";
        j["policy"] = opt.policy;
        std::cout << j.dump(2) << "\n";
        return;
      }
      PrintPushT(opt.policy, m);
      return;
    }
    if (!e->model.empty())
      throw CLI::ValidationError("--model", "a trained policy on the tabletop runs from vlaf eval");
    if (e->policy.empty()) e->policy = "expert";
    if (e->policy == "replay") throw CLI::ValidationError("--policy", "replay is a PushT policy (--env pusht)");
    sim::EvalOptions opt;
    opt.data_dir = e->data;
    opt.split = e->split;
    opt.probes = e->probes;
    opt.seed = e->seed;
    opt.traces_dir = e->traces;
    opt.traces = e->trace_count;
    const std::string policy = e->policy;
    sim::Metrics m = sim::Evaluate(opt, [&](uint64_t seed) {
      return policy == "expert" ? sim::MakeExpertPolicy(seed) : sim::MakeRandomPolicy(seed);
    });
    if (e->json) {
      nlohmann::json j = vlaf::ToJson(m);
      j["policy"] = policy;
      j["split"] = e->split;
      std::cout << j.dump(2) << "\n";
      return;
    }
    PrintTabletop(policy, e->split, m);
  });
}

void AddPushTCheck(CLI::App* simc) {
  struct PushTCheckArgs {
    std::string zarr, rewards;
    int k = 10, render_stride = 1;
  };
  auto pc = std::make_shared<PushTCheckArgs>();
  CLI::App* check = simc->add_subcommand(
      "pusht-check", "Check the PushT simulator and renderer against recorded demonstrations (JSON)");
  check->add_option("ZARR", pc->zarr, "Diffusion Policy replay buffer (pusht_cchi_v7_replay.zarr)")
      ->required()
      ->check(CLI::ExistingDirectory);
  check->add_option("--rewards", pc->rewards,
                    "A store of lerobot/pusht (vlaf ingest lerobot): compare its next.reward "
                    "with the coverage of the recorded block poses");
  check->add_option("--k", pc->k, "Steps of the k-step block-pose error")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  check->add_option("--render-stride", pc->render_stride, "Render every n-th frame (0: no render check)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  check->callback([pc] {
    sim::PushTCheckOptions opt;
    opt.zarr = pc->zarr;
    opt.k = pc->k;
    opt.render_stride = static_cast<size_t>(pc->render_stride);
    opt.rewards_store = pc->rewards;
    std::cout << sim::CheckPushT(opt).dump(2) << "\n";
  });
}

}  // namespace

void AddSimCommands(CLI::App& app) {
  AddSynthTabletop(app);
  CLI::App* simc = app.add_subcommand("sim", "Closed-loop simulation");
  simc->require_subcommand(1);
  AddSimEval(simc);
  AddPushTCheck(simc);
}

}  // namespace vlaf::cli
