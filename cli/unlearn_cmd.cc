// vlaf unlearn | unlearn merge
#include <fmt/format.h>

#include <iostream>
#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "unlearn/run_dir.h"
#include "unlearn/unlearn.h"
#include "util/config_dir.h"
#include "util/json_fields.h"
#include "util/text_format.h"

namespace vlaf::cli {

namespace {

// The run's summary: what it cost, then the audit's metrics against the base and the reference.
void PrintSummary(const unlearn::UnlearnRunDir& run) {
  fmt::print("{}: {} in {} steps, {:.0f} s\n", run.dir().string(), NameOf(run.method()), run.steps(),
             run.seconds_unlearn());
  if (!run.audited()) return;
  const unlearn::AuditRow& mt = run.metrics();
  fmt::print("  FC {}  RC {}  FAD {} (token {})  RAD {} (token {})  boundary drop {}\n", FormatMetric(mt.fc),
             FormatMetric(mt.rc), FormatMetric(mt.fad), FormatMetric(mt.fad_token), FormatMetric(mt.rad),
             FormatMetric(mt.rad_token), FormatMetric(mt.boundary_drop));
  if (mt.tsr && mt.mean_max_coverage) {  // PushT: no unwanted behaviour, coverage beside TSR
    fmt::print("  TSR {} (base {})  mean max coverage {} (base {})\n", FormatMetric(mt.tsr), FormatMetric(mt.tsr_base),
               FormatMetric(mt.mean_max_coverage), FormatMetric(mt.mean_max_coverage_base));
    if (mt.behaviour_rate) {
      fmt::print(
          "  forgotten strategy used on {} of the starts (base {}{})  TSR where the base does not use it {} "
          "(base {})\n",
          FormatMetric(mt.behaviour_rate), FormatMetric(mt.behaviour_rate_base),
          run.retrain() ? ", retrain " + FormatMetric(run.retrain()->metrics.behaviour_rate) : "",
          FormatMetric(mt.other_tsr), FormatMetric(mt.other_tsr_base));
    }
  } else if (mt.tsr) {
    fmt::print("  TSR {} (base {})  SVR {} (base {})\n", FormatMetric(mt.tsr), FormatMetric(mt.tsr_base),
               FormatMetric(mt.svr), FormatMetric(mt.svr_base));
  }
  for (const auto& [bits, q] : run.quantized()) {
    // The built-in policy's recovery is forget exact match (with its token twin); a TorchScript
    // policy's, which has no tokens, is the SVR regained.
    fmt::print("  {}: FC {}  {} recovery {}\n", bits, FormatMetric(q.fc),
               q.recovery_token ? "forget exact-match" : "SVR", FormatMetric(q.recovery));
  }
  if (run.retrain()) {
    fmt::print("  {} to retrain: forget {}  retain {}\n",
               run.retrain()->token_kl() ? "KL" : "action distance (mean |a - a_retrain|)",
               FormatMetric(run.retrain()->forget_distance()), FormatMetric(run.retrain()->retain_distance()));
  }
}

}  // namespace

void AddUnlearnCommands(CLI::App& app) {
  auto o = std::make_shared<unlearn::UnlearnOptions>();
  auto json_out = std::make_shared<bool>(false), no_closed = std::make_shared<bool>(false);
  CLI::App* u =
      app.add_subcommand("unlearn", "Unlearn a forget slice from a policy (VLA-Forget or a baseline) and audit it");
  u->add_option("STORE", o->store, "Store directory (default: the one the splits were made from)")
      ->check(CLI::ExistingDirectory);
  u->add_option("--model", o->model,
                "The base policy: a checkpoint (vlaf train), or a TorchScript policy (a .pt file, or a directory with "
                "module.pt; docs/byo-policy.md)")
      ->check(CLI::ExistingPath);
  u->add_option("--adapter", o->adapter, "A TorchScript policy's adapter YAML (default: adapter.yaml beside it)")
      ->check(CLI::ExistingFile);
  u->add_option("--splits", o->splits, "The splits the policy was trained on")->check(CLI::ExistingDirectory);
  u->add_option("--out", o->out, "Run directory, replaced atomically");
  u->add_option("--config", o->config, "Unlearning config (default: configs/unlearn/vla_forget.yaml)")
      ->check(CLI::ExistingFile);
  // Parsed in the callback, so that a bad name is the config's error, naming every method.
  auto names = std::make_shared<std::pair<std::string, std::string>>();  // method, forget_frames
  u->add_option("--method", names->first, "Override the config's method: vla-forget, ga, graddiff, npo, ssd, salun");
  u->add_option("--seed", o->seed, "Override the config's seed");
  u->add_option("--forget-frames", names->second,
                "Override the config's forget_frames: all, or approach (each forget episode up to its first contact)");
  u->add_option("--retrain", o->retrain,
                "A retrain-from-scratch reference (of the base's kind) to measure the distance to")
      ->check(CLI::ExistingPath);
  u->add_flag("--train-retrain", o->train_retrain, "Train the retrain reference into RUN/retrain first");
  u->add_flag(
      "--no-audit", [o](int64_t) { o->audit = false; }, "Skip the audit");
  u->add_flag("--no-closed-loop", *no_closed, "Audit offline only");
  u->add_option("--max-episodes", o->audit_options.max_episodes,
                "At most this many closed-loop test episodes, evenly spaced");
  u->add_option("--forget-episodes", o->audit_options.forget_episodes,
                "Space the test forget episodes on their own, this many (0: all); --max-episodes then spaces the rest")
      ->check(CLI::Range(-1, 1 << 30));
  u->add_option("--probes", o->audit_options.probes, "Contradiction probes in closed loop")->capture_default_str();
  u->add_option("--bits", o->audit_options.bits, "Quantization widths the audit checks")->capture_default_str();
  u->add_option("--threads", o->threads, "Torch threads (default: the config's, else all cores)");
  u->add_flag("--json", *json_out, "Print the summary as JSON on stdout");

  auto merge_run = std::make_shared<std::filesystem::path>(), merge_out = std::make_shared<std::filesystem::path>();
  CLI::App* m =
      u->add_subcommand("merge", "Merge a VLA-Forget run's adapters into its base policy: a plain checkpoint");
  m->add_option("RUN", *merge_run, "Run directory (vlaf unlearn)")->required()->check(CLI::ExistingDirectory);
  m->add_option("--out", *merge_out, "Checkpoint directory, replaced atomically")->required();
  m->callback([merge_run, merge_out] {
    unlearn::MergeRun(*merge_run, *merge_out);
    fmt::print("{}\n", merge_out->string());
  });

  u->callback([u, o, names, json_out, no_closed] {
    if (!u->get_subcommands().empty()) return;
    for (const auto& [value, flag] :
         {std::pair{o->model.empty(), "--model"}, {o->splits.empty(), "--splits"}, {o->out.empty(), "--out"}}) {
      if (value) throw CLI::RequiredError(flag);
    }
    if (o->config.empty()) o->config = DefaultConfigDir() / "unlearn/vla_forget.yaml";
    o->audit_options.closed_loop = !*no_closed;
    if (!names->first.empty()) o->method = FromName<unlearn::UnlearnMethod>(names->first);
    if (!names->second.empty()) o->forget_frames = FromName<unlearn::ForgetFrameChoice>(names->second);
    const unlearn::UnlearnSummary s = unlearn::RunUnlearn(*o);
    if (*json_out) {
      std::cout << vlaf::ToJson(s).dump(2) << "\n";
      return;
    }
    PrintSummary(unlearn::UnlearnRunDir::Open(o->out));
  });
}

}  // namespace vlaf::cli
