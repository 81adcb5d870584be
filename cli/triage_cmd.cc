// vlaf triage
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "triage/curation.h"
#include "triage/triage.h"
#include "util/json_fields.h"

namespace vlaf::cli {

namespace {

// What `vlaf triage` reads off its command line. The named choices stay names until the line is
// read, then are parsed into TriageOptions' values once (Run).
struct TriageArgs {
  triage::TriageOptions o;
  std::string method = NameOf(o.method), layer_groups = NameOf(o.layer_groups), similarity = NameOf(o.similarity);
  std::string projection = NameOf(o.gradients.projection), target = NameOf(o.gradients.target);
  std::string rule;  // empty: the method's default
  std::vector<std::string> swaps;
  double damping = 0;
  CLI::Option* damping_option = nullptr;
  bool json_out = false;
};

// The inputs and the output.
void AddInputs(CLI::App* t, TriageArgs& a) {
  triage::TriageOptions* o = &a.o;
  t->add_option("STORE", o->store, "Store directory (default: the one the splits were made from)")
      ->check(CLI::ExistingDirectory);
  t->add_option("--model", o->model,
                "The base policy: a checkpoint (vlaf train) or a TorchScript policy (docs/byo-policy.md)")
      ->required()
      ->check(CLI::ExistingPath);
  t->add_option("--adapter", o->adapter, "A TorchScript policy's adapter YAML (default: adapter.yaml beside it)")
      ->check(CLI::ExistingFile);
  t->add_option("--splits", o->splits, "The request's splits; their forget set is the seed")
      ->required()
      ->check(CLI::ExistingDirectory);
  t->add_option("--request", o->request, "The request file the splits were made from")
      ->required()
      ->check(CLI::ExistingFile);
  t->add_option("--out", o->out, "Output directory (triage.json, gradients.emb, splits/), replaced atomically")
      ->required();
  t->add_option("--from-rollouts", o->rollouts,
                "Seed from closed-loop rollouts instead of the request's slice: a rollout store of vlaf eval --record")
      ->check(CLI::ExistingDirectory);
  t->add_option("--outcome", o->selection.outcome,
                "With --from-rollouts: the seeds' outcome (failure, violation, success)");
  t->add_option("--violation", o->selection.violation,
                "With --from-rollouts: the seeds' violation kind (unsafe, wrong_object)");
  t->add_option("--rollout-ids", o->selection.ids,
                "With --from-rollouts: the seeds by rollout id (repeatable, or a,b,c)")
      ->delimiter(',');
  t->add_flag("--json", a.json_out, "Print the report without per-episode rows as JSON on stdout");
}

// What each episode is scored by (triage/scoring_method.h).
void AddScoring(CLI::App* t, TriageArgs& a) {
  triage::TriageOptions* o = &a.o;
  t->add_option("--method", a.method,
                "gradient, representation (the policy's own layer inputs), embedding (the model-free baseline), or "
                "counterfactual (how little the policy's actions move under --swap)")
      ->capture_default_str()
      ->check(CLI::IsMember(AllNames<triage::Method>()));
  t->add_option("--swap", a.swaps,
                "With --method counterfactual: FROM=TO, a word of the shortcut's instructions and the one it is "
                "swapped for (repeatable: blue=red azure=red)");
  t->add_flag("--propose-swaps", o->propose_swaps,
              "With --method counterfactual instead of --swap: propose the swaps from the seeds' instructions (the "
              "words the policy reads differently on the seeds than elsewhere, and their paraphrases)");
  t->add_option("--layer", o->gradients.layers, "Linear layer (or module prefix) to take gradients of (repeatable)");
  t->add_option(
       "--frames", o->gradients.frames,
       "A TorchScript policy: frames per episode in its one gradient (or features) pass, evenly spaced; 0: all")
      ->capture_default_str();
  t->add_option("--rank", o->gradients.rank, "Projection rank r (r^2 floats per layer); 0: exact gradients")
      ->capture_default_str();
  t->add_option("--projection", a.projection,
                "tensor_sketch (of each gradient, never formed), sketch (count-sketch of each formed gradient) or "
                "logra (factored)")
      ->capture_default_str()
      ->check(CLI::IsMember(AllNames<triage::Projection>()));
  t->add_option("--target", a.target,
                "Loss against the demonstration's action tokens, or the policy's own predicted ones")
      ->capture_default_str()
      ->check(CLI::IsMember(AllNames<triage::LossTarget>()));
  t->add_option("--layer-groups", a.layer_groups,
                "Score each --layer pattern's gradients on its own and keep the one that sets the seeds apart "
                "most (best), or all layers as one row (joint)")
      ->capture_default_str()
      ->check(CLI::IsMember(AllNames<triage::LayerGroupChoice>()));
  t->add_option("--similarity", a.similarity, "cosine or inner")
      ->capture_default_str()
      ->check(CLI::IsMember(AllNames<triage::Similarity>()));
  a.damping_option =
      t->add_option("--damping", a.damping,
                    "> 0: damped Gauss-Newton preconditioner from the train split; 0: none (default: 0.3, with "
                    "--method representation 0)");
  t->add_flag("--center,!--no-center", o->center, "Subtract the pool's mean episode row before scoring")
      ->capture_default_str();
}

// Where candidates join (triage/join_rule.h), re-seeding and the guard (triage/guard.h).
void AddJoining(CLI::App* t, TriageArgs& a) {
  triage::TriageOptions* o = &a.o;
  t->add_option("--rule", a.rule,
                "Join threshold: mixture (a two-Gaussian fit of the scores), quantile (of the seeds' scores) or "
                "random_sets (a test per candidate against random seed sets, at false-discovery rate --fdr) or "
                "random_sets_mixture (the same z's, cut by the mixture fit) or seed_normal (--spread standard "
                "deviations below the seeds' mean); default: random_sets, with --method counterfactual mixture; "
                "for a TorchScript policy random_sets_mixture, with --method counterfactual seed_normal")
      ->check(CLI::IsMember(AllNames<triage::JoinRule>()));
  t->add_option("--spread", o->join.spread,
                "With --rule seed_normal: how many of the seeds' standard deviations below "
                "their mean a candidate may score and join")
      ->capture_default_str();
  t->add_option("--fdr", o->join.fdr, "With --rule random_sets: the false-discovery rate of the additions (0 to 1)")
      ->capture_default_str();
  t->add_option("--quantile", o->join.quantile,
                "With --rule quantile: add candidates scoring above this quantile of the seeds' scores")
      ->capture_default_str();
  t->add_option("--posterior", o->join.posterior,
                "With --rule mixture or random_sets_mixture: join when a candidate is at least this likely a seed (0.5 "
                "to below 1)")
      ->capture_default_str();
  t->add_option("--rounds", o->rounds,
                "Re-score against the refined slice until it stops changing, at most this many times (0: one pass)")
      ->capture_default_str();
  t->add_option("--max-round-growth", o->max_round_growth,
                "Keep the first pass when re-seeding's fixed point is more than this factor larger (0: no bound; the "
                "guard's --max-share bounds it)")
      ->capture_default_str();
  t->add_option("--budget", o->budget, "At most this many additions (0: no limit)")->capture_default_str();
  t->add_option("--max-share", o->guard.max_share,
                "Hold the refined splits back when the forget slice takes more than this share of the pool")
      ->capture_default_str();
  t->add_option("--max-growth", o->guard.max_growth,
                "Also hold them back when the forget slice grows more than this factor over its seeds (0: no bound)")
      ->capture_default_str();
  t->add_option("--min-auc", o->guard.min_auc,
                "Hold them back when the seeds' scores separate from the candidates' by less ROC-AUC")
      ->capture_default_str();
  t->add_flag("--accept-expansion", o->guard.accept_expansion,
              "Hand the refined splits to unlearning even when the guard trips");
}

void Run(TriageArgs& a) {
  triage::TriageOptions& o = a.o;
  for (const std::string& w : a.swaps) triage::AddWordSwap(w, &o.swaps);
  if (a.damping_option->count() > 0) o.damping = a.damping;
  o.method = FromName<triage::Method>(a.method);
  o.layer_groups = FromName<triage::LayerGroupChoice>(a.layer_groups);
  o.similarity = FromName<triage::Similarity>(a.similarity);
  o.gradients.projection = FromName<triage::Projection>(a.projection);
  o.gradients.target = FromName<triage::LossTarget>(a.target);
  if (!a.rule.empty()) o.join.rule = FromName<triage::JoinRule>(a.rule);
  const std::optional<triage::TriageReport> r = triage::RunTriage(o);
  if (!r) return;  // under mpirun, rank 0 speaks for the job
  if (a.json_out) {
    nlohmann::json j = ToJson(*r);
    j.erase("episodes");
    std::cout << j.dump(2) << "\n";
    return;
  }
  fmt::print("{}: {} seeds, {} candidates, threshold {:.4f}: {} added, {} seeds flagged, refined forget set {}\n",
             o.out.string(), r->seeds, r->candidates, r->threshold.value_or(-INFINITY), r->added.size(),
             r->flagged.size(), r->refined_forget);
}

// What `vlaf curate` reads off its command line.
struct CurateArgs {
  triage::CurationOptions o;
  std::vector<std::string> arms;
  bool json_out = false;
};

void AddCurate(CLI::App& app) {
  auto a = std::make_shared<CurateArgs>();
  triage::CurationOptions* o = &a->o;
  CLI::App* c = app.add_subcommand(
      "curate",
      "Train splits without the k most harmful demonstrations (performance influence), k random and k nearest");
  c->add_option("--triage", o->triage, "A triage output seeded by rollouts (vlaf triage --from-rollouts)")
      ->required()
      ->check(CLI::ExistingDirectory);
  c->add_option("--nearest", o->nearest, "An embedding triage of the same rollouts (the nearest arm's ranking)")
      ->check(CLI::ExistingDirectory);
  c->add_option("--splits", o->splits, "The splits the policy was trained on")
      ->required()
      ->check(CLI::ExistingDirectory);
  c->add_option("--request", o->request, "The request file those splits were made from")
      ->required()
      ->check(CLI::ExistingFile);
  c->add_option("--store", o->store, "The store, if it moved since the splits were made")
      ->check(CLI::ExistingDirectory);
  c->add_option("--k", o->k,
                "Demonstrations each arm removes (repeatable, or a,b,c; default: the refined slice's "
                "train-split episodes)")
      ->delimiter(',');
  c->add_option("--arm", a->arms,
                "none, harmful, random, nearest (repeatable; default: all four, nearest only with --nearest)")
      ->delimiter(',')
      ->check(CLI::IsMember(AllNames<triage::CurationArm>()));
  c->add_option("--seed", o->seed, "The random arm's draw")->capture_default_str();
  c->add_option("--out", o->out, "Output directory (curation.json, one splits directory per arm), replaced atomically")
      ->required();
  c->add_flag("--json", a->json_out, "Print the report as JSON on stdout");
  c->callback([a] {
    triage::CurationOptions& o = a->o;
    if (!a->arms.empty()) {
      o.arms.clear();
      for (const std::string& n : a->arms) o.arms.push_back(FromName<triage::CurationArm>(n));
    } else if (o.nearest.empty()) {
      o.arms.erase(std::remove(o.arms.begin(), o.arms.end(), triage::CurationArm::kNearest), o.arms.end());
    }
    const triage::CurationReport r = triage::Curate(o);
    if (a->json_out) {
      std::cout << ToJson(r).dump(2) << "\n";
      return;
    }
    fmt::print("{}: {} train-split demonstrations, {} in the refined slice\n", o.out.string(), r.train_episodes,
               r.slice_train);
    for (const triage::CuratedArm& arm : r.arms) {
      fmt::print("  {:<16} {:>5} removed, {:>5} in the slice\n", arm.name, arm.removed.size(), arm.removed_in_slice);
    }
  });
}

}  // namespace

void AddTriageCommands(CLI::App& app) {
  AddCurate(app);
  auto args = std::make_shared<TriageArgs>();
  CLI::App* t = app.add_subcommand("triage", "Refine a request's forget slice with the policy's gradients");
  AddInputs(t, *args);
  AddScoring(t, *args);
  AddJoining(t, *args);
  t->callback([args] { Run(*args); });
}

}  // namespace vlaf::cli
