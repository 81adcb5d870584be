#include "triage/scoring_method.h"

#include <spdlog/spdlog.h>

#include "triage/guard.h"
#include "triage/influence_scores.h"
#include "util/error.h"

namespace vlaf::triage {

using nlohmann::json;

std::vector<uint64_t> ScoringMethod::Pool(const ScoringInputs&, const std::vector<uint64_t>& known,
                                          const std::vector<uint64_t>&, json*) {
  return known;
}

MethodFeatures ScoringMethod::Features(const ScoringInputs&, const ScoringRows&, json*) { return {}; }

namespace {

// The first pass over the rows x (n x d): centred as asked, scored against the seeds.
FirstPass ScoreRows(const TriageOptions& o, std::vector<float>&& x, size_t d, const ScoringRows& rows) {
  const size_t n = rows.size();
  if (o.center) CenterRows(x.data(), n, static_cast<int>(d));
  std::vector<double> s = ScoreAgainstSeeds(x.data(), n, static_cast<int>(d), rows.seed_rows, o.similarity);
  return FirstPass{std::move(x), d, std::move(s)};
}

}  // namespace

FirstPass SimilarityMethod::Score(const ScoringInputs& in, const ScoringRows& rows, MethodFeatures&& features,
                                  json* settings) {
  const TriageOptions& o = in.options;
  const size_t n = rows.size(), dim = static_cast<size_t>(features.rows.dim);
  const std::vector<LayerGroup>& groups = features.rows.groups;
  if (o.layer_groups == LayerGroupChoice::kJoint || groups.size() < 2) {
    return ScoreRows(o, std::move(features.rows.rows), dim, rows);
  }
  FirstPass best;
  double best_separation = -1;
  json report = json::array();
  for (const LayerGroup& g : groups) {
    FirstPass s = ScoreRows(o, Columns(features.rows.rows.data(), n, dim, g.begin, g.end), g.end - g.begin, rows);
    const double separation = SeedSeparation(s.score, rows.is_seed);
    report.push_back({{"layers", g.pattern}, {"features", g.end - g.begin}, {"auc", separation}});
    spdlog::info("triage: layers {}: the seeds' ROC-AUC against the candidates {:.3f}", g.pattern, separation);
    if (separation > best_separation) {
      best_separation = separation;
      best = std::move(s);
      (*settings)["group"] = g.pattern;
    }
  }
  (*settings)["groups"] = report;
  return best;
}

std::unique_ptr<ScoringMethod> MakeScoringMethod(Method method) {
  switch (method) {
    case Method::kGradient:
      return NewGradientMethod(false);
    case Method::kRepresentation:
      return NewGradientMethod(true);
    case Method::kEmbedding:
      return NewEmbeddingMethod();
    case Method::kCounterfactual:
      return NewCounterfactualMethod();
  }
  Fail("triage: method {} has no implementation", static_cast<int>(method));
}

}  // namespace vlaf::triage
