// The gradient and representation methods: each episode's row is the policy's per-example
// training-loss gradient (TriagePolicy::GradientRows, triage/gradient_features.h), or with the
// representation method the inputs of the same layers, the policy's own features (forward only).
// Seeded by rollouts, every recorded rollout's row is made with the pool's, and CUPID's
// performance influence is read from them.
#include <spdlog/spdlog.h>

#include <algorithm>

#include "triage/influence_scores.h"
#include "triage/scoring_method.h"

namespace vlaf::triage {

using nlohmann::json;

namespace {

// Splits the rows GradientRows made for the pool and every recorded rollout: returns each pool
// episode's performance influence (empty when some rollout has no outcome) and leaves in
// `features` the pool's rows followed by the selected rollouts' only, the seeds.
std::vector<double> RolloutRows(const RolloutSeeds& r, size_t pool, FeatureRows* features, json* settings) {
  const size_t d = static_cast<size_t>(features->dim);
  std::vector<double> performance;
  if (!r.returns.empty()) {
    std::vector<size_t> rows(r.rollouts.size());
    for (size_t j = 0; j < rows.size(); ++j) rows[j] = pool + j;
    performance = PerformanceInfluence(features->rows.data(), pool, features->dim, rows, r.returns);
    const auto count = [&](double v) { return std::count(r.returns.begin(), r.returns.end(), v); };
    (*settings)["performance"] = {{"rollouts", r.rollouts.size()},
                                  {"return_minus_one", count(-1.0)},
                                  {"return_zero", count(0.0)},
                                  {"return_one", count(1.0)}};
    if (performance.size() == pool &&
        std::all_of(r.returns.begin(), r.returns.end(), [&](double v) { return v == r.returns[0]; })) {
      spdlog::warn("triage: every rollout has the same return; the performance influence is 0 throughout");
    }
  }
  std::vector<float> kept(features->rows.begin(), features->rows.begin() + static_cast<std::ptrdiff_t>(pool * d));
  for (uint64_t e : r.selected) {
    const float* row = features->rows.data() + (pool + e) * d;
    kept.insert(kept.end(), row, row + d);
  }
  features->rows = std::move(kept);
  return performance;
}

class GradientMethod : public SimilarityMethod {
 public:
  explicit GradientMethod(bool representation) : representation_(representation) {}

  Method method() const override { return representation_ ? Method::kRepresentation : Method::kGradient; }

  // The FDR test drifted under re-seeding on a TorchScript policy's gradients; the mixture fit of
  // the same z's follows the members' own (docs/byo-policy.md).
  JoinRule DefaultRule(bool module) const override {
    return module && !representation_ ? JoinRule::kRandomSetsMixture : JoinRule::kRandomSets;
  }

  // Whitening the inputs spreads the directions an instruction's colour lies along
  // (docs/results/2026-12-20-triage-random-sets.md).
  double DefaultDamping(bool module) const override {
    return representation_ ? 0.0 : ScoringMethod::DefaultDamping(module);
  }

  MethodFeatures Features(const ScoringInputs& in, const ScoringRows& rows, json* settings) override {
    ExtraEpisodes extra;
    if (in.rollouts) {
      extra.store = in.rollouts->store.get();
      for (const sim::RecordedRollout& r : in.rollouts->rollouts) extra.episodes.push_back(r.episode);
    }
    MethodFeatures f;
    f.rows = in.policy.GradientRows(in.options, in.store, in.splits, rows.pool, rows.row_of, extra, in.features_file,
                                    settings);
    if (in.rollouts) f.performance = RolloutRows(*in.rollouts, rows.pool.size(), &f.rows, settings);
    return f;
  }

 private:
  bool representation_;
};

}  // namespace

std::unique_ptr<ScoringMethod> NewGradientMethod(bool representation) {
  return std::make_unique<GradientMethod>(representation);
}

}  // namespace vlaf::triage
