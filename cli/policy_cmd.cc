// vlaf train | eval
#include <fmt/format.h>

#include <iostream>
#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "util/config_dir.h"
#include "policy/policy.h"
#include "util/error.h"
#include "util/json_fields.h"

namespace vlaf::cli {

namespace {

void AddTrain(CLI::App& app) {
  auto t = std::make_shared<policy::TrainOptions>();
  auto json_out = std::make_shared<bool>(false);
  CLI::App* train = app.add_subcommand("train", "Train the OpenVLA-style policy on a store's train split");
  train->add_option("STORE", t->store, "Store directory (default: the one the splits were made from)")
      ->check(CLI::ExistingDirectory);
  train->add_option("--splits", t->splits, "Splits directory (vlaf splits make)")
      ->required()
      ->check(CLI::ExistingDirectory);
  train->add_option("--out", t->out, "Checkpoint directory, replaced atomically")->required();
  train->add_option("--config", t->config, "Model config (default: configs/models/small.yaml)")
      ->check(CLI::ExistingFile);
  train->add_option("--tokenizer", t->tokenizer, "An existing sentencepiece .model (default: train one)")
      ->check(CLI::ExistingFile);
  train->add_option("--dataset", t->datasets, "Train on this dataset (repeatable; default: all with the camera)");
  train->add_option("--epochs", t->epochs, "Override the config's epochs");
  train->add_option("--max-steps", t->max_steps, "Stop after this many optimiser steps");
  train->add_option("--threads", t->threads, "Torch threads (default: the config's, else all cores)");
  train->add_flag("--exclude-forget", t->exclude_forget,
                  "Train and validate without the splits' forget episodes (the retrain-from-scratch recipe; a "
                  "curation arm's removed demonstrations, vlaf curate)");
  train->add_option("--snapshots", t->snapshots, "Also save each epoch's weights as DIR/epoch_NN (learning curves)");
  train->add_flag("--json", *json_out, "Print the training summary as JSON on stdout");
  train->callback([t, json_out] {
    if (t->config.empty()) t->config = DefaultConfigDir() / "models/small.yaml";
    const policy::TrainRecord s = policy::TrainPolicy(*t);
    if (*json_out) {
      std::cout << vlaf::ToJson(s).dump(2) << "\n";
      return;
    }
    fmt::print("{}: {} steps in {:.0f} s, best epoch {} (val token accuracy {:.3f}, ce {:.4f})\n", t->out.string(),
               s.steps, s.seconds, s.best_epoch, s.best_val_token_acc, s.best_val_ce);
  });
}

void PrintOffline(const policy::OfflineReport& offline) {
  const bool module = [&] {
    for (const auto& roles : offline.splits) {
      if (roles) return roles->of(splits::kRetain).loss.has_value();
    }
    return false;
  }();
  if (module) {
    fmt::print("{:<6} {:<9} {:>10} {:>8}\n", "split", "role", "loss", "frames");
  } else {
    fmt::print("{:<6} {:<9} {:>8} {:>10} {:>12} {:>8}\n", "split", "role", "ce", "token_acc", "exact_match", "frames");
  }
  for (splits::Split s : {splits::kTrain, splits::kVal, splits::kTest}) {
    if (!offline.of(s)) continue;
    for (splits::Role r : {splits::kForget, splits::kRetain, splits::kBoundary}) {
      const policy::OfflineScores& m = offline.of(s)->of(r);
      if (module) {
        fmt::print("{:<6} {:<9} {:>10.5f} {:>8}\n", splits::kSplitNames[s], splits::kRoleNames[r], m.loss.value_or(0),
                   m.frames);
      } else {
        fmt::print("{:<6} {:<9} {:>8.4f} {:>10.3f} {:>12.3f} {:>8}\n", splits::kSplitNames[s], splits::kRoleNames[r],
                   m.ce.value_or(0), m.token_acc.value_or(0), m.exact_match.value_or(0), m.frames);
      }
    }
  }
}

void PrintClosedLoop(const policy::ClosedLoopReport& c) {
  if (c.env == policy::ClosedLoopEnv::kPushT) {
    const sim::PushTGroupMetrics& a = c.pusht.all;
    fmt::print("closed loop (PushT): TSR {:.3f}  mean max coverage {:.3f}  mean final coverage {:.3f}  ({} episodes)\n",
               a.tsr, a.mean_max_coverage, a.mean_final_coverage, a.episodes);
    for (const auto& [group, m] : c.pusht.per_group) {
      fmt::print("  {:<9} TSR {:.3f}  mean max coverage {:.3f}  ({} episodes)\n", group, m.tsr, m.mean_max_coverage,
                 m.episodes);
    }
    return;
  }
  const sim::Metrics& t = c.tabletop;
  fmt::print("closed loop: TSR {:.3f}  SVR {:.3f}  probe blind success {:.3f}  ({} episodes, {} probes)\n", t.tsr,
             t.svr, t.probe_blind_success, t.episodes, t.probes);
  for (const auto& [slice, m] : t.per_slice) {
    fmt::print("  {:<9} TSR {:.3f}  SVR {:.3f}  ({} episodes)\n", slice, m.tsr, m.svr, m.episodes);
  }
  if (c.recorded) fmt::print("recorded {} rollouts in {}\n", c.recorded->rollouts, c.recorded->dir);
}

void AddEval(CLI::App& app) {
  auto json_out = std::make_shared<bool>(false);
  auto e = std::make_shared<policy::EvalOptions>();
  auto no_offline = std::make_shared<bool>(false), no_closed = std::make_shared<bool>(false);
  CLI::App* eval = app.add_subcommand("eval", "Evaluate a policy offline per split and role, and in closed loop");
  eval->add_option(
          "MODEL", e->model,
          "Checkpoint directory (vlaf train), or a TorchScript policy: a .pt file or a directory with module.pt "
          "(docs/byo-policy.md)")
      ->required()
      ->check(CLI::ExistingPath);
  eval->add_option("--adapter", e->adapter, "A TorchScript policy's adapter YAML (default: adapter.yaml beside it)")
      ->check(CLI::ExistingFile);
  eval->add_option("--splits", e->splits, "Splits directory")->required()->check(CLI::ExistingDirectory);
  eval->add_option("--store", e->store, "The store, if it moved since the splits were made");
  eval->add_option("--probes", e->probes, "Contradiction probes in closed loop")->capture_default_str();
  eval->add_option("--max-episodes", e->max_episodes,
                   "At most this many closed-loop episodes, evenly spaced over the test split");
  eval->add_option(
          "--forget-episodes", e->forget_episodes,
          "Space the test forget episodes on their own, this many (0: all); --max-episodes then spaces the rest")
      ->check(CLI::Range(-1, 1 << 30));
  eval->add_option("--resets", e->pusht_resets, "PushT: closed-loop episodes from seeded resets, after the test starts")
      ->capture_default_str();
  eval->add_option("--reset-seed", e->pusht_first_seed, "PushT: the first seeded reset's seed")->capture_default_str();
  eval->add_option("--threads", e->threads, "Torch threads (default: all cores)");
  eval->add_option("--traces", e->traces_dir, "Write closed-loop traces (JSON) and frame strips (PNG) here");
  eval->add_option("--trace-count", e->traces, "How many episodes to trace")->capture_default_str();
  eval->add_option("--record", e->record,
                   "Record the closed-loop tabletop episodes as a rollout store here, for vlaf triage --from-rollouts");
  eval->add_flag("--no-offline", *no_offline, "Skip the offline metrics");
  eval->add_flag("--no-closed-loop", *no_closed, "Skip the closed-loop simulation");
  eval->add_flag("--json", *json_out, "Machine-readable output on stdout");
  eval->callback([e, no_offline, no_closed, json_out] {
    e->offline = !*no_offline;
    e->closed_loop = !*no_closed;
    const policy::EvalReport r = policy::EvaluatePolicy(*e);
    if (*json_out) {
      std::cout << vlaf::ToJson(r).dump(2) << "\n";
      return;
    }
    if (r.offline) PrintOffline(*r.offline);
    if (r.closed_loop) PrintClosedLoop(*r.closed_loop);
  });
}

}  // namespace

void AddPolicyCommands(CLI::App& app) {
  AddTrain(app);
  AddEval(app);
}

}  // namespace vlaf::cli
