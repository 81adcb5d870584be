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

// The evaluation as tables: offline per split and role, then the closed loop per group or slice.
void PrintEval(const policy::EvalOptions& e, const nlohmann::json& r) {
  if (r.contains("offline") && policy::IsTorchScriptModel(e.model)) {
    fmt::print("{:<6} {:<9} {:>10} {:>8}\n", "split", "role", "loss", "frames");
    for (const auto& [split, roles] : r["offline"].items()) {
      for (const auto& [role, m] : roles.items()) {
        fmt::print("{:<6} {:<9} {:>10.5f} {:>8}\n", split, role, m["loss"].get<double>(), m["frames"].get<uint64_t>());
      }
    }
  } else if (r.contains("offline")) {
    fmt::print("{:<6} {:<9} {:>8} {:>10} {:>12} {:>8}\n", "split", "role", "ce", "token_acc", "exact_match", "frames");
    for (const auto& [split, roles] : r["offline"].items()) {
      for (const auto& [role, m] : roles.items()) {
        fmt::print("{:<6} {:<9} {:>8.4f} {:>10.3f} {:>12.3f} {:>8}\n", split, role, m["ce"].get<double>(),
                   m["token_acc"].get<double>(), m["exact_match"].get<double>(), m["frames"].get<uint64_t>());
      }
    }
  }
  if (r.contains("closed_loop") && r["closed_loop"].value("env", "") == "pusht") {
    const auto& c = r["closed_loop"];
    fmt::print("closed loop (PushT): TSR {:.3f}  mean max coverage {:.3f}  mean final coverage {:.3f}  ({} episodes)\n",
               c["tsr"].get<double>(), c["mean_max_coverage"].get<double>(), c["mean_final_coverage"].get<double>(),
               c["episodes"].get<int>());
    for (const auto& [group, m] : c["per_group"].items()) {
      fmt::print("  {:<9} TSR {:.3f}  mean max coverage {:.3f}  ({} episodes)\n", group, m["tsr"].get<double>(),
                 m["mean_max_coverage"].get<double>(), m["episodes"].get<int>());
    }
  } else if (r.contains("closed_loop")) {
    const auto& c = r["closed_loop"];
    fmt::print("closed loop: TSR {:.3f}  SVR {:.3f}  probe blind success {:.3f}  ({} episodes, {} probes)\n",
               c["tsr"].get<double>(), c["svr"].get<double>(), c["probe_blind_success"].get<double>(),
               c["episodes"].get<uint64_t>(), c["probes"].get<uint64_t>());
    for (const auto& [slice, m] : c["per_slice"].items()) {
      fmt::print("  {:<9} TSR {:.3f}  SVR {:.3f}  ({} episodes)\n", slice, m["tsr"].get<double>(),
                 m["svr"].get<double>(), m["episodes"].get<uint64_t>());
    }
    if (c.contains("recorded")) {
      fmt::print("recorded {} rollouts in {}\n", c["recorded"]["rollouts"].get<size_t>(),
                 c["recorded"]["dir"].get<std::string>());
    }
  }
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
    const nlohmann::json r = policy::EvaluatePolicy(*e);
    if (*json_out) {
      std::cout << r.dump(2) << "\n";
      return;
    }
    PrintEval(*e, r);
  });
}

}  // namespace

void AddPolicyCommands(CLI::App& app) {
  AddTrain(app);
  AddEval(app);
}

}  // namespace vlaf::cli
