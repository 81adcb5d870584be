// Triage's scoring methods behind one interface: what each pool episode (and each selected
// rollout) is scored by against the seeds. A method is made from its Method value
// (MakeScoringMethod), as FAISS's index_factory makes an index from its description; each owns
// its defaults, what it refuses and the settings it adds to the report. Everything after the
// first pass (the join rule, re-seeding, the guard, the refined splits) RunTriage does the same
// way for all of them. A new method is one class here and one case in MakeScoringMethod.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <vector>

#include <nlohmann/json.hpp>

#include "splits/splits.h"
#include "store/store.h"
#include "triage/rollout_seeds.h"
#include "triage/triage_options.h"
#include "triage/triage_policy.h"

namespace vlaf::triage {

// What a method reads. Not owned; valid for the run.
struct ScoringInputs {
  const TriageOptions& options;  // WithMethodDefaults applied
  TriagePolicy& policy;
  const store::Store& store;
  const splits::SplitsDir& splits;
  std::filesystem::path index_dir;      // the store's index
  const RolloutSeeds* rollouts;         // null: the seeds are the request's forget episodes
  std::filesystem::path features_file;  // where a method that makes feature rows writes them
};

// The rows a method scores: the pool's episodes, then the selected rollouts (when seeded by
// rollouts), in that order throughout.
struct ScoringRows {
  const std::vector<uint64_t>& pool;
  const std::map<uint64_t, size_t>& row_of;  // pool episode -> row
  std::vector<size_t> seed_rows;             // ascending
  std::vector<bool> is_seed;                 // per row
  size_t size() const { return is_seed.size(); }
};

// A method's feature rows, made on every rank under mpirun (they share the gradient work).
struct MethodFeatures {
  FeatureRows rows;                 // empty for a method that scores without features
  std::vector<double> performance;  // per pool episode, CUPID's performance influence; empty: none
};

// The first pass: each row's score against the seeds (a seed's: leave-one-out) and, for
// similarity scores, the rows they were read from, which re-seeding scores again.
struct FirstPass {
  std::vector<float> rows;  // size() x d, row-major; empty when the scores are not similarities
  size_t d = 0;
  std::vector<double> score;
};

class ScoringMethod {
 public:
  virtual ~ScoringMethod() = default;

  virtual Method method() const = 0;
  // The join rule when none is asked for; `module`: the policy is a TorchScript module.
  virtual JoinRule DefaultRule(bool module) const = 0;
  // The damping when none is asked for: 0.3 for a checkpoint's gradients, where without it a few
  // high-variance gradient directions decide every score (docs/results/2026-12-16-triage-weak-base.md);
  // 0 for a TorchScript policy, whose rows are of thousands of columns against at most a few
  // thousand train episodes, and whitening by that estimate lowered the example policy's seed
  // separation (docs/byo-policy.md).
  virtual double DefaultDamping(bool module) const { return module ? 0.0 : 0.3; }
  // Throws Error naming the setting this method refuses. Requires WithMethodDefaults applied.
  virtual void Check(const TriageOptions&) const {}
  // Whether it reads word swaps (TriageOptions::swaps or propose_swaps), which it then needs.
  virtual bool TakesSwaps() const { return false; }
  // Whether the scores are similarities to the seed set, so that re-seeding can score again
  // against a grown one. False: one pass of the join rule.
  virtual bool ScoresSimilarities() const { return true; }

  // The candidates and seeds it scores: of `known` (the policy's datasets' episodes, ascending)
  // those it can score; `forget` are the request's seeds (empty when seeded by rollouts). May add
  // to *settings. Throws Error naming a seed it cannot score. Default: every known episode.
  virtual std::vector<uint64_t> Pool(const ScoringInputs& in, const std::vector<uint64_t>& known,
                                     const std::vector<uint64_t>& forget, nlohmann::json* settings);
  // The feature rows of `rows`. Under mpirun every rank calls it with the same arguments.
  // Default: none.
  virtual MethodFeatures Features(const ScoringInputs& in, const ScoringRows& rows, nlohmann::json* settings);
  // The first pass, on rank 0 only. Consumes `features`.
  virtual FirstPass Score(const ScoringInputs& in, const ScoringRows& rows, MethodFeatures&& features,
                          nlohmann::json* settings) = 0;
};

// A method whose scores are similarities of feature rows to the seeds' rows (gradient,
// representation, embedding). With layer_groups kBest and more than one group, every group is
// scored on its own and the one whose seeds stand out most from the candidates (SeedSeparation)
// gives the rows: no labels decide it; *settings receives each group's separation ("groups") and
// the choice ("group"). The rows are centred when TriageOptions::center.
class SimilarityMethod : public ScoringMethod {
 public:
  FirstPass Score(const ScoringInputs& in, const ScoringRows& rows, MethodFeatures&& features,
                  nlohmann::json* settings) override;
};

// The method `method` stands for. Never null.
std::unique_ptr<ScoringMethod> MakeScoringMethod(Method method);

// The methods (each in its own file).
std::unique_ptr<ScoringMethod> NewGradientMethod(bool representation);  // gradient_method.cc
std::unique_ptr<ScoringMethod> NewEmbeddingMethod();                    // embedding_method.cc
std::unique_ptr<ScoringMethod> NewCounterfactualMethod();               // counterfactual_method.cc

}  // namespace vlaf::triage
