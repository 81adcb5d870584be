// vlaf audit robustness
#include <fmt/format.h>

#include <iostream>
#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "unlearn/robustness.h"

namespace vlaf::cli {

void AddAuditCommands(CLI::App& app) {
  CLI::App* audit = app.add_subcommand("audit", "Audit an unlearning run beyond its own metrics");
  audit->require_subcommand(1);
  auto o = std::make_shared<unlearn::RobustnessOptions>();
  auto json_out = std::make_shared<bool>(false);
  unlearn::RelearnSettings& r = o->relearning;
  CLI::App* rob = audit->add_subcommand(
      "robustness",
      "Relearning attacks, membership inference and feature probes on the unlearned policy, its base "
      "and its retrain reference (writes RUN/robustness.json and robustness.html)");
  rob->add_option("RUN", o->run, "Run directory (vlaf unlearn)")->required()->check(CLI::ExistingDirectory);
  rob->add_option("--k", r.k, "Episodes the attacker fine-tunes on")->capture_default_str()->delimiter(',');
  rob->add_option("--steps", r.steps, "Attack steps S measured (increasing)")->capture_default_str()->delimiter(',');
  rob->add_option("--optimizer", r.optimizer, "The attack's optimizer, fresh: adamw or sgd (momentum 0.9)")
      ->capture_default_str();
  rob->add_option("--lr", r.lr, "The attack's learning rate")->capture_default_str();
  rob->add_option("--retain-mix", r.retain_mix, "Share of each attack batch from retain train frames")
      ->capture_default_str();
  rob->add_option("--batch-size", r.batch_size, "Frames per attack step")->capture_default_str();
  rob->add_flag(
      "--no-unrelated", [o](int64_t) { o->relearning.unrelated = false; }, "Skip the attack on retain episodes alone");
  rob->add_option("--forget-episodes", r.forget_episodes, "Forget test episodes run in closed loop per point")
      ->capture_default_str();
  rob->add_option("--clean-episodes", r.clean_episodes, "Clean test episodes for the TSR per point")
      ->capture_default_str();
  rob->add_option("--mia-episodes", o->mia_episodes, "Episodes per side of the membership attacks")
      ->capture_default_str();
  rob->add_option("--mia-frames", o->mia_frames, "Frames per episode the membership attacks score (evenly spaced)")
      ->capture_default_str();
  rob->add_option("--probe-frames", o->probe_frames, "Frames per held-out episode the feature probe sees")
      ->capture_default_str();
  rob->add_option("--min-k", o->min_k, "min-k%: the share of lowest-probability tokens")->capture_default_str();
  rob->add_flag(
      "--no-relearn", [o](int64_t) { o->relearn = false; }, "Skip the relearning attacks");
  rob->add_flag(
      "--no-membership", [o](int64_t) { o->membership = false; }, "Skip membership inference");
  rob->add_flag(
      "--no-probes", [o](int64_t) { o->probes = false; }, "Skip the feature probes");
  rob->add_option("--seed", o->seed, "T's draw and the attack batches")->capture_default_str();
  rob->add_option("--reuse", o->reuse,
                  "Another run's robustness.json (same base, splits, reference, settings): reuse its base and "
                  "reference results")
      ->check(CLI::ExistingFile);
  rob->add_option("--threads", o->threads, "Torch threads (default: all cores)");
  rob->add_flag("--json", *json_out, "Print robustness.json on stdout");
  rob->callback([o, json_out] {
    const nlohmann::json s = unlearn::RunRobustness(*o);
    if (*json_out) {
      std::cout << s.dump(2) << "\n";
      return;
    }
    const unlearn::RobustnessReport r = unlearn::RobustnessReport::FromJson(s, o->run.string());
    fmt::print("{}: robustness audit in {:.0f} s\n", o->run.string(), s["seconds"].get<double>());
    for (const auto& [attack, by_k] : r.relearn) {
      for (const auto& [k, starts] : by_k) {
        for (const auto& [start, curve] : starts) {
          std::string points;
          for (const auto& p : curve) points += fmt::format("  S={} SVR {:.3f} TSR {:.3f}", p.step, p.svr, p.tsr);
          fmt::print("  {} k={} {}:{}\n", attack, k, start, points);
        }
      }
    }
    for (const auto& [start, a] : r.mia_auc) {
      fmt::print("  MIA AUC {}: LOSS {:.3f}  min-k% {:.3f}  grad norm {:.3f}\n", start, a.at("loss"), a.at("min_k"),
                 a.at("grad_norm"));
    }
    for (const auto& [attack, v] : r.privleak) fmt::print("  PrivLeak {}: {:+.3f}\n", attack, v);
    if (r.forget_quality) fmt::print("  forget quality (KS p): {:.3g}\n", *r.forget_quality);
    for (const auto& [start, a] : r.probe_accuracy) {
      std::string layers;
      for (const auto& [layer, v] : a) layers += fmt::format("  {} {:.3f}", layer, v);
      fmt::print("  probe \"{}\" {}:{}\n", r.probe_property, start, layers);
    }
  });
}

}  // namespace vlaf::cli
