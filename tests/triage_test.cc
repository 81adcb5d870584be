// Tests of the triage stage: the score maths on hand-made rows, the LoGra features against
// per-example autograd, and triage end to end on the fixture store's planted unsafe slice.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <set>

#include "index/embedding_file.h"
#include "policy/checkpoint.h"
#include "policy/policy.h"
#include "policy/scoring.h"
#include "splits/request.h"
#include "sim/rollout_recorder.h"
#include "splits/splits.h"
#include "store/store.h"
#include "tests/synthetic_store.h"
#include "triage/curation.h"
#include "triage/episode_means.h"
#include "triage/gradient_features.h"
#include "triage/influence_scores.h"
#include "triage/reseed.h"
#include "triage/rollout_seeds.h"
#include "triage/swap_divergence.h"
#include "triage/swap_proposal.h"
#include "triage/triage.h"
#include "triage/triage_policy.h"
#include "triage/triage_report.h"
#include "triage/word_swaps.h"
#include "triage/scoring_method.h"
#include "util/error.h"
#include "util/json_field.h"
#include "util/json_fields.h"
#include "util/rank_statistics.h"

namespace vlaf {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::ErrorOf;

const fs::path kSource = VLAF_SOURCE_DIR;
const fs::path kFixture = VLAF_SPLITS_FIXTURE;

// Candidates: 2,000 unrelated N(0, 1) and 200 of the slice N(6, 1); 10 seeds from the slice, one
// of them low. The weighted densities cross near 3.4 (where 0.9 N(0,1) = 0.1 N(6,1)).
TEST(TriageScores, MixtureThresholdSitsBetweenTheTwoGroups) {
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<double> seeds, candidates;
  for (int i = 0; i < 9; ++i) seeds.push_back(6 + g(rng));
  seeds.push_back(1.5);
  for (int i = 0; i < 2000; ++i) candidates.push_back(g(rng));
  for (int i = 0; i < 200; ++i) candidates.push_back(6 + g(rng));
  const double t = triage::MixtureThreshold(seeds, candidates);
  EXPECT_GT(t, 2.9);
  EXPECT_LT(t, 3.9);
  size_t unrelated = 0, slice = 0;
  for (size_t i = 0; i < candidates.size(); ++i) (i < 2000 ? unrelated : slice) += candidates[i] >= t;
  EXPECT_LE(unrelated, 5u);
  EXPECT_GE(slice, 190u);
  // A stricter posterior cuts higher, still below the slice's bulk.
  const double strict = triage::MixtureThreshold(seeds, candidates, 0.99);
  EXPECT_GT(strict, t);
  EXPECT_LT(strict, 5.0);
  EXPECT_NE(ErrorOf([&] { triage::MixtureThreshold(seeds, candidates, 1.0); }).find("posterior must be in [0.5, 1)"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { triage::MixtureThreshold(seeds, candidates, 0.4); }).find("posterior must be in [0.5, 1)"),
            std::string::npos);
  // Nothing separates: no candidate is likelier a seed, and the threshold is above every score.
  const std::vector<double> flat = {0.1, 0.2, 0.3};
  EXPECT_GT(triage::MixtureThreshold({-5, -4}, flat), 0.3);
  EXPECT_THROW(triage::MixtureThreshold({}, flat), Error);
  EXPECT_THROW(triage::MixtureThreshold({1.0}, {}), Error);
}

// The null of a row's score against k random pool rows, against brute force over every pair, in
// both of RandomSetNullOf's branches (d <= n and d > n); then the z's and the FDR cut.
TEST(TriageScores, RandomSetNullZsAndFdrCut) {
  std::mt19937 rng(11);
  std::normal_distribution<float> g(0, 1);
  for (auto [n, d] : {std::pair<size_t, int>{60, 5}, std::pair<size_t, int>{4, 9}}) {
    std::vector<float> x(n * static_cast<size_t>(d));
    for (float& v : x) v = g(rng);
    const triage::RandomSetNull null = triage::RandomSetNullOf(x.data(), n, d, triage::Similarity::kCosine);
    ASSERT_EQ(null.mean.size(), n);
    for (size_t i = 0; i < n; ++i) {
      std::vector<double> sim;
      for (size_t j = 0; j < n; ++j) {
        double dot = 0, a = 0, b = 0;
        for (int c = 0; c < d; ++c) {
          dot += x[i * d + c] * x[j * d + c], a += x[i * d + c] * x[i * d + c], b += x[j * d + c] * x[j * d + c];
        }
        sim.push_back(dot / std::sqrt(a * b));
      }
      double m = 0, v = 0;
      for (double s : sim) m += s / static_cast<double>(n);
      for (double s : sim) v += (s - m) * (s - m) / static_cast<double>(n);
      EXPECT_NEAR(null.mean[i], m, 1e-6) << n << " rows, row " << i;
      EXPECT_NEAR(null.variance[i], v, 1e-6) << n << " rows, row " << i;
    }
  }
  // z = (score - mean) / sqrt(variance (n - k) / (k (n - 1))); a member's k is k - 1.
  triage::RandomSetNull null{{0.0, 0.1, 0.0}, {0.5, 0.5, 0.0}};
  const std::vector<double> z = triage::StandardizedScores({0.5, 0.1, 3.0}, null, {false, true, false}, 2);
  EXPECT_NEAR(z[0], 0.5 / std::sqrt(0.5 * 1 / (2 * 2.0)), 1e-12);
  EXPECT_NEAR(z[1], 0.0, 1e-12);
  EXPECT_EQ(z[2], 0.0) << "no spread, no evidence";
  EXPECT_NE(ErrorOf([&] { triage::StandardizedScores({0.5}, null, {false}, 2); }).find("1 scores against a null of 3"),
            std::string::npos);
  EXPECT_THROW(triage::StandardizedScores({0.5, 0.1, 3.0}, null, {false, true, false}, 1), Error);
  // 1,000 null z's and 50 far above them: the cut admits the 50 and at most a few of the rest.
  std::vector<double> zs;
  std::normal_distribution<double> n01(0, 1);
  for (int i = 0; i < 1000; ++i) zs.push_back(n01(rng));
  for (int i = 0; i < 50; ++i) zs.push_back(6 + n01(rng));
  const double cut = triage::FdrThreshold(zs, 0.01);
  size_t nulls = 0, found = 0;
  for (size_t i = 0; i < zs.size(); ++i) (i < 1000 ? nulls : found) += zs[i] >= cut;
  EXPECT_EQ(found, 50u);
  EXPECT_LE(nulls, 2u);
  EXPECT_GT(cut, 2.5);
  EXPECT_LE(triage::FdrThreshold(zs, 0.2), cut) << "a looser rate cuts no higher";
  EXPECT_GT(triage::FdrThreshold({0.1, -0.3, 0.2}, 0.01), 0.2) << "nothing significant: above every z";
  EXPECT_NE(ErrorOf([&] { triage::FdrThreshold(zs, 0.0); }).find("fdr must be in (0, 1)"), std::string::npos);
  EXPECT_NE(ErrorOf([&] { triage::FdrThreshold(zs, 1.0); }).find("fdr must be in (0, 1)"), std::string::npos);
  EXPECT_THROW(triage::FdrThreshold({}, 0.01), Error);
}

// The normal fit of the seeds' own scores: mean less `spread` population deviations.
TEST(InfluenceScores, SeedNormalThresholdIsTheSeedsMeanLessSpreadDeviations) {
  const std::vector<double> seeds = {1.0, 2.0, 3.0, 4.0};  // mean 2.5, population sd sqrt(1.25)
  EXPECT_DOUBLE_EQ(triage::SeedNormalThreshold(seeds, 2.0), 2.5 - 2.0 * std::sqrt(1.25));
  EXPECT_DOUBLE_EQ(triage::SeedNormalThreshold(seeds, 0.0), 2.5);
  EXPECT_DOUBLE_EQ(triage::SeedNormalThreshold({5.0, 5.0}, 3.0), 5.0);
  EXPECT_NE(ErrorOf([&] { triage::SeedNormalThreshold({1.0}, 2.0); }).find("at least two seed scores"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { triage::SeedNormalThreshold(seeds, -1.0); }).find("spread must be 0 or more"),
            std::string::npos);
}

// Unstated settings are the method's: the random-set test for the methods that score similarity
// to the seeds, the mixture for the counterfactual method, which has no random-set null; no
// whitening of the policy's own layer inputs. Stated ones stand.
// A planted shortcut in gradient rows: the slice's demonstrations share a direction, the rollouts
// that failed share it too and the successful ones do not. CUPID's estimator puts the slice's
// demonstrations lowest (they lower the return), and is blind when every return is the same.
TEST(InfluenceScores, PerformanceInfluenceBlamesTheDemonstrationsFailuresShare) {
  std::mt19937_64 rng(5);
  std::normal_distribution<float> noise(0.f, 0.3f);
  const int d = 8;
  const size_t demos = 60, rollouts = 20;
  std::vector<float> x((demos + rollouts) * d);
  std::vector<bool> in_slice(demos);
  for (size_t i = 0; i < demos + rollouts; ++i) {
    const bool shortcut = i < demos ? i % 4 == 0 : (i - demos) % 2 == 0;  // a quarter of the demos, half the rollouts
    if (i < demos) in_slice[i] = shortcut;
    for (int k = 0; k < d; ++k)
      x[i * d + k] = noise(rng) + (shortcut && k == 0 ? 2.f : 0.f) + (!shortcut && k == 1 ? 1.f : 0.f);
  }
  std::vector<size_t> rows;
  std::vector<double> returns;
  for (size_t j = 0; j < rollouts; ++j) {
    rows.push_back(demos + j);
    returns.push_back(j % 2 == 0 ? -1.0 : 1.0);  // the shortcut's rollouts failed
  }
  const std::vector<double> p = triage::PerformanceInfluence(x.data(), demos, d, rows, returns);
  ASSERT_EQ(p.size(), demos);
  std::vector<double> harm(demos);
  for (size_t i = 0; i < demos; ++i) harm[i] = -p[i];
  EXPECT_GT(RocAuc(harm, in_slice), 0.99);
  // By hand for the first demonstration: mean_j (R_j - 0) <x_0, x_j>.
  double want = 0;
  for (size_t j = 0; j < rollouts; ++j) {
    double dot = 0;
    for (int k = 0; k < d; ++k) dot += static_cast<double>(x[k]) * x[(demos + j) * d + k];
    want += returns[j] * dot / static_cast<double>(rollouts);
  }
  EXPECT_NEAR(p[0], want, 1e-4);
  for (double v : triage::PerformanceInfluence(x.data(), demos, d, rows, std::vector<double>(rollouts, -1.0))) {
    EXPECT_NEAR(v, 0.0, 1e-9);
  }
  EXPECT_NE(ErrorOf([&] {
              triage::PerformanceInfluence(x.data(), demos, d, rows, {1.0});
            }).find("20 rollouts with 1 returns"),
            std::string::npos);
}

TEST(TriageOptions, MethodDefaultsFillOnlyWhatIsUnset) {
  using triage::JoinRule;
  using triage::Method;
  auto filled = [](Method method) {
    triage::TriageOptions o;
    o.method = method;
    return triage::WithMethodDefaults(o);
  };
  EXPECT_EQ(filled(Method::kGradient).join.rule, JoinRule::kRandomSets);
  EXPECT_EQ(filled(Method::kRepresentation).join.rule, JoinRule::kRandomSets);
  EXPECT_EQ(filled(Method::kEmbedding).join.rule, JoinRule::kRandomSets);
  EXPECT_EQ(filled(Method::kCounterfactual).join.rule, JoinRule::kMixture);
  EXPECT_EQ(*filled(Method::kGradient).damping, 0.3);
  EXPECT_EQ(*filled(Method::kRepresentation).damping, 0.0);
  EXPECT_EQ(*filled(Method::kEmbedding).damping, 0.3);
  triage::TriageOptions o;
  EXPECT_FALSE(o.join.rule.has_value());
  EXPECT_FALSE(o.damping.has_value());
  triage::CheckTriageOptions(o);
  o.join.rule = JoinRule::kQuantile;
  o.damping = 0.1;
  o.method = Method::kRepresentation;
  EXPECT_EQ(triage::WithMethodDefaults(o).join.rule, JoinRule::kQuantile);
  EXPECT_EQ(*triage::WithMethodDefaults(o).damping, 0.1);
  o.join.rule.reset();
  o.method = Method::kCounterfactual;
  o.swaps = {{"blue", "red"}};
  triage::CheckTriageOptions(o);
  o.join.rule = JoinRule::kRandomSets;
  EXPECT_NE(ErrorOf([&] { triage::CheckTriageOptions(o); }).find("rule random_sets has no null"), std::string::npos);
  o.join.rule = JoinRule::kRandomSetsMixture;
  EXPECT_NE(ErrorOf([&] { triage::CheckTriageOptions(o); }).find("rule random_sets_mixture has no null"),
            std::string::npos);
  o.join.rule = JoinRule::kSeedNormal;
  triage::CheckTriageOptions(o);
  o.join.spread = -0.5;
  EXPECT_NE(ErrorOf([&] { triage::CheckTriageOptions(o); }).find("spread must be 0 or more, got -0.5"),
            std::string::npos);
  o.join.spread = 2.0;
  o.propose_swaps = true;
  EXPECT_NE(ErrorOf([&] { triage::CheckTriageOptions(o); }).find("stated or proposed, not both"), std::string::npos);
  o.propose_swaps = false;
  o.method = Method::kEmbedding;
  EXPECT_NE(ErrorOf([&] { triage::CheckTriageOptions(o); }).find("word swaps go with the counterfactual method"),
            std::string::npos);
  // Names are parsed once, at the CLI and the pipeline file; the tables give every name.
  EXPECT_EQ(FromName<Method>("representation"), Method::kRepresentation);
  EXPECT_EQ(FromName<JoinRule>("random_sets_mixture"), JoinRule::kRandomSetsMixture);
  EXPECT_EQ(FromName<triage::LayerGroupChoice>("joint"), triage::LayerGroupChoice::kJoint);
  EXPECT_STREQ(NameOf(JoinRule::kSeedNormal), "seed_normal");
  EXPECT_NE(ErrorOf([] {
              FromName<JoinRule>("fit");
            }).find("unknown rule \"fit\" (mixture, quantile, random_sets, random_sets_mixture, seed_normal)"),
            std::string::npos);
  EXPECT_NE(ErrorOf([] {
              FromName<Method>("lasso");
            }).find("unknown method \"lasso\" (gradient, representation, embedding, counterfactual)"),
            std::string::npos);
  EXPECT_NE(
      ErrorOf([] { FromName<triage::LayerGroupChoice>("each"); }).find("unknown layer_groups \"each\" (best, joint)"),
      std::string::npos);
  for (Method m : {Method::kGradient, Method::kRepresentation, Method::kEmbedding, Method::kCounterfactual}) {
    EXPECT_EQ(triage::MakeScoringMethod(m)->method(), m);
  }
  EXPECT_FALSE(triage::MakeScoringMethod(Method::kCounterfactual)->ScoresSimilarities());
  EXPECT_TRUE(triage::MakeScoringMethod(Method::kEmbedding)->ScoresSimilarities());
}

TEST(TriageScores, AggregationQuantilesAucSeedsAndPreconditioner) {
  const std::vector<float> x = {1, 2, 3, 4, 10, 10};
  EXPECT_EQ(triage::GroupMeans(x.data(), 3, 2, {0, 0, 1}, 3), (std::vector<float>{2, 3, 10, 10, 0, 0}));
  EXPECT_NE(ErrorOf([&] {
              triage::GroupMeans(x.data(), 3, 2, {0, 5, 1}, 3);
            }).find("row 1 belongs to group 5"),
            std::string::npos);

  EXPECT_DOUBLE_EQ(triage::Quantile({4, 1, 3, 2}, 0.5), 2.5);
  EXPECT_DOUBLE_EQ(triage::Quantile({4, 1, 3, 2}, 0.0), 1.0);
  EXPECT_DOUBLE_EQ(triage::Quantile({4, 1, 3, 2}, 1.0), 4.0);
  EXPECT_DOUBLE_EQ(RocAuc({0.1, 0.4, 0.35, 0.8}, {false, false, true, true}), 0.75);
  EXPECT_DOUBLE_EQ(RocAuc({1, 1}, {true, false}), 0.5);
  EXPECT_DOUBLE_EQ(RocAuc({1, 2}, {true, true}), 0.5);
  EXPECT_NEAR(triage::Spearman({1, 2, 3, 4}, {10, 20, 30, 400}), 1.0, 1e-12);
  EXPECT_NEAR(triage::Spearman({1, 2, 3, 4}, {4, 3, 2, 1}), -1.0, 1e-12);
  EXPECT_NEAR(triage::Spearman({1, 2, 3}, {1, 3, 2}), 0.5, 1e-12);

  // Seeds rows 0 and 1 score each other (leave-one-out); others score against both.
  const std::vector<float> rows = {1, 0, 2, 0, 0, 3, 1, 1};
  const auto cos = triage::ScoreAgainstSeeds(rows.data(), 4, 2, {0, 1}, triage::Similarity::kCosine);
  EXPECT_NEAR(cos[0], 1.0, 1e-9);
  EXPECT_NEAR(cos[1], 1.0, 1e-9);
  EXPECT_NEAR(cos[2], 0.0, 1e-9);
  EXPECT_NEAR(cos[3], std::sqrt(0.5), 1e-7);
  const auto inner = triage::ScoreAgainstSeeds(rows.data(), 4, 2, {0, 1}, triage::Similarity::kInner);
  EXPECT_NEAR(inner[0], 2.0, 1e-9);
  EXPECT_NEAR(inner[3], 1.5, 1e-9);
  EXPECT_NE(ErrorOf([&] {
              triage::ScoreAgainstSeeds(rows.data(), 4, 2, {0}, triage::Similarity::kInner);
            }).find("at least two seed"),
            std::string::npos);
  // Centering subtracts the column means: rows that all sat near (10, 0), and so all had a
  // cosine near 1, spread around the origin.
  std::vector<float> shared = {11, 1, 9, -1, 11, -1, 9, 1};
  triage::CenterRows(shared.data(), 4, 2);
  EXPECT_EQ(shared, (std::vector<float>{1, 1, -1, -1, 1, -1, -1, 1}));
  EXPECT_NE(ErrorOf([] { FromName<triage::Similarity>("dot"); }).find("unknown similarity \"dot\" (cosine, inner)"),
            std::string::npos);

  // Whitened inner products are a^T (F + lambda I)^-1 b.
  Eigen::MatrixXf train = Eigen::MatrixXf::Random(50, 3);
  train.col(1) *= 4;
  Eigen::Matrix<float, 2, 3, Eigen::RowMajor> ab;
  ab << 1, 2, 3, -1, 0.5, 2;
  Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor> t = train;
  Eigen::Matrix<float, 2, 3, Eigen::RowMajor> w = ab;
  triage::Precondition(t.data(), 50, 3, 0.1, w.data(), 2);
  Eigen::MatrixXd f = train.cast<double>().transpose() * train.cast<double>() / 50.0;
  f.diagonal().array() += 0.1 * f.trace() / 3;
  const double expected = ab.row(0).cast<double>() * f.inverse() * ab.row(1).cast<double>().transpose();
  EXPECT_NEAR(w.row(0).cast<double>().dot(w.row(1).cast<double>()), expected, 1e-4 * std::abs(expected));
}

// 100 slice rows along e0, spread over e1..e3, among 300 rows that live in e4..e7; the three
// seeds are pulled towards e1, so their mean misses the slice's other side.
std::vector<float> SliceAmongNoise(std::vector<size_t>* slice, float tilt) {
  std::mt19937 rng(5);
  std::normal_distribution<float> noise(0, 1);
  std::vector<float> x(400 * 8);
  for (size_t i = 0; i < 400; ++i) {
    for (int j = 0; j < 8; ++j) x[i * 8 + j] = noise(rng) * (j < 4 ? 0.1f : 1.0f) * (i < 100 && j >= 4 ? 0.1f : 1.0f);
    if (i >= 100) continue;
    x[i * 8] = 1.0f;
    for (int j = 1; j < 4; ++j) x[i * 8 + j] = 0.4f * noise(rng);
    slice->push_back(i);
  }
  for (size_t s = 0; s < 3; ++s) x[s * 8 + 1] += tilt;
  return x;
}

TEST(TriageReseed, ReachesTheSliceFromThreeSeedsAndRefusesDrift) {
  std::vector<size_t> slice;
  const std::vector<float> x = SliceAmongNoise(&slice, 0.8f);
  const std::vector<size_t> seeds = {0, 1, 2};
  const triage::ThresholdRule mixture = [](const std::vector<double>& m, const std::vector<double>& o) {
    return triage::MixtureThreshold(m, o);
  };
  const triage::ReseedResult one =
      triage::Reseed(x.data(), 400, 8, seeds, triage::Similarity::kCosine, mixture, 0, 1.25, 0);
  ASSERT_EQ(one.sizes.size(), 1u);
  EXPECT_FALSE(one.accepted);
  EXPECT_TRUE(one.why.empty());
  EXPECT_LT(one.members.size(), 100u) << "the three seeds' mean should miss part of the slice";
  const triage::ReseedResult r =
      triage::Reseed(x.data(), 400, 8, seeds, triage::Similarity::kCosine, mixture, 3, 1.25, 0);
  EXPECT_TRUE(r.converged && r.accepted) << r.why;
  EXPECT_EQ(r.sizes.front(), one.members.size());
  EXPECT_EQ(r.sizes.back(), r.members.size());
  EXPECT_EQ(r.members, slice);
  // The contract on the returned scores: members (seeds aside) at or above the threshold, the rest below.
  std::vector<bool> in(400, false);
  for (size_t i : r.members) in[i] = true;
  for (size_t i = 3; i < 400; ++i) EXPECT_EQ(r.score[i] >= r.threshold, in[i]) << i;

  // A rule that keeps admitting half the rest never settles: the first pass stands.
  const triage::ThresholdRule half = [](const std::vector<double>&, const std::vector<double>& o) {
    return triage::Quantile(o, 0.5);
  };
  const triage::ReseedResult drift =
      triage::Reseed(x.data(), 400, 8, seeds, triage::Similarity::kCosine, half, 2, 1.25, 0);
  EXPECT_FALSE(drift.accepted || drift.converged);
  EXPECT_EQ(drift.sizes.size(), 3u);
  EXPECT_GT(drift.sizes[2], drift.sizes[1]);
  EXPECT_EQ(drift.members.size(), drift.sizes[0]);
  EXPECT_NE(drift.why.find("no fixed point in 2 rounds"), std::string::npos) << drift.why;
  // A fixed point far larger than the first pass (here: everything, from the second pass on) is refused.
  int calls = 0;
  const triage::ThresholdRule opens = [&calls](const std::vector<double>& m, const std::vector<double>& o) {
    return calls++ == 0 ? triage::MixtureThreshold(m, o) : -2.0;
  };
  const triage::ReseedResult big =
      triage::Reseed(x.data(), 400, 8, seeds, triage::Similarity::kCosine, opens, 3, 1.25, 0);
  EXPECT_TRUE(big.converged);
  EXPECT_FALSE(big.accepted);
  EXPECT_EQ(big.members.size(), big.sizes[0]);
  EXPECT_EQ(big.sizes.back(), 400u);
  EXPECT_NE(big.why.find("more than max_round_growth 1.25"), std::string::npos) << big.why;
  // Without a growth bound (the default), the guard's size bound refuses it: everything is drift,
  // a fixed point within the bound is kept whatever its growth.
  calls = 0;
  const triage::ReseedResult huge =
      triage::Reseed(x.data(), 400, 8, seeds, triage::Similarity::kCosine, opens, 3, 0, 120);
  EXPECT_FALSE(huge.accepted);
  EXPECT_EQ(huge.members.size(), huge.sizes[0]);
  EXPECT_NE(huge.why.find("the fixed point (400 episodes) is larger than the guard allows (120)"), std::string::npos)
      << huge.why;
  calls = 0;
  const triage::ReseedResult kept =
      triage::Reseed(x.data(), 400, 8, seeds, triage::Similarity::kCosine, opens, 3, 0, 400);
  EXPECT_TRUE(kept.accepted);
  EXPECT_EQ(kept.members.size(), 400u);

  // The random-set rule: scores become z's against the null, and the FDR cut on them finds the
  // slice too. Three seeds' mean is a weak test (6 join), so from ten, with room to grow.
  const triage::RandomSetNull null = triage::RandomSetNullOf(x.data(), 400, 8, triage::Similarity::kCosine);
  const triage::ThresholdRule fdr = [](const std::vector<double>&, const std::vector<double>& o) {
    return triage::FdrThreshold(o, 0.01);
  };
  const std::vector<size_t> ten = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9};
  const triage::ReseedResult z =
      triage::Reseed(x.data(), 400, 8, ten, triage::Similarity::kCosine, fdr, 3, 20, 0, &null);
  EXPECT_TRUE(z.converged && z.accepted) << z.why << " " << fmt::format("{}", fmt::join(z.sizes, ", "));
  // Every slice row, and the few noise rows a tight test of a 100-row mean lets through at 1%.
  EXPECT_TRUE(std::includes(z.members.begin(), z.members.end(), slice.begin(), slice.end()));
  EXPECT_LE(z.members.size(), 103u);
  EXPECT_GT(z.threshold, 2.0) << "a z, not a cosine";
  std::vector<bool> zin(400, false);
  for (size_t i : z.members) zin[i] = true;
  for (size_t i = 10; i < 400; ++i) EXPECT_EQ(z.score[i] >= z.threshold, zin[i]) << i;

  EXPECT_NE(ErrorOf([&] {
              triage::Reseed(x.data(), 400, 8, seeds, triage::Similarity::kCosine, mixture, 3, 0.9, 0);
            }).find("max_round_growth must be 0 (no bound) or at least 1"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] {
              triage::Reseed(x.data(), 400, 8, seeds, triage::Similarity::kCosine, mixture, -1, 1.25, 0);
            }).find("rounds must be 0 or more"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] {
              triage::Reseed(x.data(), 400, 8, {0, 400}, triage::Similarity::kCosine, mixture, 3, 1.25, 0);
            }).find("seed row 400 of 400"),
            std::string::npos);
}

// The counterfactual method's averages count every frame of an episode, changed by the swap or not.
TEST(TriageWordSwaps, EpisodeMeansCountEveryFrame) {
  triage::SwapEpisodeMeans means({7, 3, 9}, 2);
  for (uint64_t e : {7, 7, 3}) means.CountFrame(e);
  const size_t seven = means.CountFrame(7), three = means.CountFrame(3);
  means.Add(0, seven, 3.0);
  means.Add(1, seven, 6.0);
  means.Add(1, three, 1.0);
  EXPECT_THROW(means.CountFrame(4), std::out_of_range);
  const std::vector<std::vector<double>> m = std::move(means).Means();
  EXPECT_EQ(m, (std::vector<std::vector<double>>{{1.0, 0.0, 0.0}, {2.0, 0.5, 0.0}}));
}

TEST(TriageWordSwaps, WholeWordsCaseInsensitiveAndBadSwaps) {
  triage::WordSwaps swaps;
  triage::AddWordSwap("Blue=Red", &swaps);
  triage::AddWordSwap("navy=red", &swaps);
  EXPECT_EQ(swaps, (triage::WordSwaps{{"blue", "red"}, {"navy", "red"}}));
  EXPECT_EQ(triage::SwapWords("pick up the Blue cup, then the navy ball", swaps),
            "pick up the red cup, then the red ball");
  EXPECT_EQ(triage::SwapWords("the bluebell by the blue-green cup", swaps), "the bluebell by the red-green cup");
  EXPECT_EQ(triage::SwapWords("grab the green block", swaps), "grab the green block");
  EXPECT_EQ(triage::SwapWords("", swaps), "");
  EXPECT_EQ(triage::InstructionWords("Pick up the Blue cup, then the navy-blue ball!"),
            (std::vector<std::string>{"pick", "up", "the", "blue", "cup", "then", "the", "navy", "blue", "ball"}));
  EXPECT_TRUE(triage::InstructionWords(" 12, ").empty());
  for (const char* bad : {"blue", "=red", "blue=", "blue=dark red", "bl ue=red", "red=red", "blue=green"}) {
    triage::WordSwaps s = swaps;
    EXPECT_NE(ErrorOf([&] { triage::AddWordSwap(bad, &s); }).find(std::string("swap \"") + bad + "\""),
              std::string::npos)
        << bad;
  }
}

// A freshly initialised model of configs/models/`config` (torch seeded with `seed`) and a random
// batch of 3 frames it accepts.
struct TinyModel {
  policy::PolicyConfig cfg;
  int vocab = 0;
  policy::VlaModel model{nullptr};
  torch::Tensor images, ins, actions, state;
};
TinyModel MakeTinyModel(const std::string& config, uint64_t seed) {
  TinyModel t;
  t.cfg = policy::LoadPolicyConfig(kSource / "configs/models" / config);
  torch::manual_seed(seed);
  t.vocab = 64 + t.cfg.action_bins;
  t.model = policy::VlaModel(t.cfg, t.vocab, 3);
  t.images = torch::randn({3, 3, t.cfg.image_size, t.cfg.image_size});
  t.ins = torch::randint(4, 64, {3, t.cfg.max_instruction_tokens}, torch::kInt64);
  t.actions = torch::randint(64, t.vocab, {3, t.cfg.action_dim}, torch::kInt64);
  t.state = torch::rand({3, t.cfg.proprio_dim}) * 2 - 1;
  return t;
}

// Features "input": each layer's input averaged over the example's tokens, the FiLM generators'
// being the instruction's context; wider inputs are count-sketched into rank^2 columns.
TEST(TriageGradients, InputFeaturesAreTheLayersMeanInputs) {
  const TinyModel t = MakeTinyModel("tiny_film.yaml", 2);
  policy::VlaModel model = t.model;
  const std::vector<std::string> layers = {"projector.fc1", "vision.blocks.0.film"};
  auto* film = dynamic_cast<policy::FilmCnnEncoderImpl*>(model->vision.get());
  ASSERT_NE(film, nullptr);
  torch::Tensor visual, context;
  {
    torch::NoGradGuard no_grad;
    visual = model->vision->forward(t.images, t.ins).mean(1);
    context = film->instruction->forward(t.ins);
  }
  {
    triage::GradientFeaturizer f(model, layers, 0, triage::Projection::kTensorSketch, triage::LossTarget::kPredicted, 0,
                                 triage::FeatureKind::kInput);
    ASSERT_EQ(f.width(0), visual.size(1));
    ASSERT_EQ(f.width(1), context.size(1));
    const auto rows = f.Features(t.images, t.ins, t.actions, t.state);
    EXPECT_TRUE(torch::allclose(rows.narrow(1, 0, f.width(0)), visual, 1e-5, 1e-6));
    EXPECT_TRUE(torch::allclose(rows.narrow(1, f.width(0), f.width(1)), context, 1e-5, 1e-6));
  }
  {  // rank 2: at most 4 columns a layer, each input entry added to one of them with a sign
    triage::GradientFeaturizer f(model, layers, 2, triage::Projection::kTensorSketch, triage::LossTarget::kPredicted, 0,
                                 triage::FeatureKind::kInput);
    EXPECT_EQ(f.dim(), 8);
    const auto rows = f.Features(t.images, t.ins, t.actions, t.state);
    int64_t col = 0;
    for (size_t l = 0; l < 2; ++l) {
      const torch::Tensor& x = l == 0 ? visual : context;
      ASSERT_EQ(f.sketch_column(l).numel(), x.size(1));
      const auto want =
          torch::zeros({4, t.images.size(0)}).index_add_(0, f.sketch_column(l), (x * f.sketch_sign(l)).t()).t();
      EXPECT_TRUE(torch::allclose(rows.narrow(1, col, 4), want, 1e-5, 1e-6)) << layers[l];
      col += 4;
    }
  }
  for (const auto& p : model->parameters()) EXPECT_FALSE(p.grad().defined()) << "the model is left without gradients";
  EXPECT_NE(
      ErrorOf([&] { FromName<triage::FeatureKind>("output"); }).find("unknown features \"output\" (gradient, input)"),
      std::string::npos);
}

TEST(TriageGradients, ProjectedFeaturesMatchPerExampleAutograd) {
  const TinyModel t = MakeTinyModel("tiny.yaml", 1);
  const policy::PolicyConfig& cfg = t.cfg;
  const int vocab = t.vocab;
  policy::VlaModel model = t.model;
  const int64_t b = 3;
  const torch::Tensor &images = t.images, &ins = t.ins, &actions = t.actions, &state = t.state;
  const auto layers = triage::SelectLinearLayers(model, triage::DefaultLayers(cfg));
  ASSERT_EQ(layers.front(), "projector.fc1");
  EXPECT_NE(std::find(layers.begin(), layers.end(), "backbone.layers.1.mlp.down_proj"), layers.end());
  EXPECT_NE(ErrorOf([&] { triage::SelectLinearLayers(model, {"backbone.layers.9"}); }).find("backbone.layers.9"),
            std::string::npos);
  {  // With the FiLM CNN encoder the defaults add its FiLM generators (Linear), not its convolutions.
    const auto film_cfg = policy::LoadPolicyConfig(kSource / "configs/models/tiny_film.yaml");
    policy::VlaModel film(film_cfg, 64 + film_cfg.action_bins, 3);
    const auto chosen = triage::SelectLinearLayers(film, triage::DefaultLayers(film_cfg));
    size_t films = 0;
    for (const auto& l : chosen) films += l.rfind("vision.blocks.", 0) == 0;
    EXPECT_EQ(films, static_cast<size_t>(film_cfg.vision_depth));
    EXPECT_NE(std::find(chosen.begin(), chosen.end(), "vision.blocks.0.film"), chosen.end());
  }

  // The exact per-example gradients against `labels` (the actions stay the model's input), one
  // backward pass per example.
  auto exact_gradients = [&](const torch::Tensor& labels) {
    std::vector<torch::Tensor> out;
    for (int64_t i = 0; i < b; ++i) {
      model->zero_grad();
      const auto logits =
          model->forward(images.narrow(0, i, 1), ins.narrow(0, i, 1), actions.narrow(0, i, 1), state.narrow(0, i, 1));
      torch::nn::functional::cross_entropy(logits.reshape({-1, vocab}), labels.narrow(0, i, 1).reshape({-1}))
          .backward();
      std::vector<torch::Tensor> ordered;
      for (const auto& l : layers) {
        for (const auto& p : model->named_parameters()) {
          if (p.key() == l + ".weight") ordered.push_back(p.value().grad().flatten().clone());
        }
      }
      out.push_back(torch::cat(ordered));
    }
    model->zero_grad();
    return out;
  };
  const std::vector<torch::Tensor> exact = exact_gradients(actions);
  {
    triage::GradientFeaturizer f(model, layers, 0, triage::Projection::kSketch, triage::LossTarget::kDemonstration, 0);
    const auto rows = f.Features(images, ins, actions, state);
    ASSERT_EQ(rows.size(1), exact[0].numel());
    for (int64_t i = 0; i < b; ++i) EXPECT_TRUE(torch::allclose(rows[i], exact[i], 1e-4, 1e-6)) << i;
  }
  // Projected, LoGra: P_out G P_in^T per layer. Sketched: entry j of G added, times its sign,
  // to its column. One featurizer at a time; the model's gradients are restored after each.
  auto weight_of = [&](const std::string& layer) -> torch::Tensor {
    for (const auto& p : model->named_parameters()) {
      if (p.key() == layer + ".weight") return p.value();
    }
    return {};
  };
  for (const triage::Projection projection :
       {triage::Projection::kLogra, triage::Projection::kSketch, triage::Projection::kTensorSketch}) {
    {  // the featurizer restores the model when it goes
      triage::GradientFeaturizer f(model, layers, 4, projection, triage::LossTarget::kDemonstration, 7);
      const auto rows = f.Features(images, ins, actions, state);
      ASSERT_EQ(rows.size(1), static_cast<int64_t>(16 * layers.size())) << NameOf(projection);
      int64_t off = 0;
      for (size_t l = 0; l < layers.size(); ++l) {
        const torch::Tensor w = weight_of(layers[l]);
        for (int64_t i = 0; i < b; ++i) {
          const auto g = exact[i].narrow(0, off, w.numel()).view(w.sizes());
          torch::Tensor want;
          if (projection == triage::Projection::kLogra) {
            want = torch::matmul(torch::matmul(f.output_projection(l), g), f.input_projection(l).t()).flatten();
          } else {
            want = torch::zeros({16}).index_add_(0, f.sketch_column(l), g.flatten() * f.sketch_sign(l));
          }
          EXPECT_TRUE(torch::allclose(rows[i].narrow(0, 16 * l, 16), want, 1e-3, 1e-6))
              << NameOf(projection) << " " << layers[l];
        }
        off += w.numel();
      }
    }
    for (const auto& p : model->parameters()) {
      EXPECT_TRUE(p.requires_grad() && !p.grad().defined()) << NameOf(projection);
    }
  }
  EXPECT_NE(ErrorOf([&] {
              FromName<triage::Projection>("dense");
            }).find("unknown gradient projection \"dense\" (tensor_sketch, sketch, logra)"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { FromName<triage::LossTarget>("oracle"); }).find("unknown target \"oracle\""),
            std::string::npos);

  // Target "predicted": the gradient against the model's own most likely action tokens (given the
  // demonstration's earlier ones, as the model is teacher-forced).
  torch::Tensor predicted;
  {
    torch::NoGradGuard no_grad;
    const int64_t first = vocab - model->config.action_bins;
    predicted =
        model->forward(images, ins, actions, state).narrow(-1, first, model->config.action_bins).argmax(-1) + first;
  }
  ASSERT_FALSE(torch::equal(predicted, actions));
  const std::vector<torch::Tensor> want = exact_gradients(predicted);
  torch::Tensor got;
  {
    triage::GradientFeaturizer f(model, layers, 0, triage::Projection::kSketch, triage::LossTarget::kPredicted, 0);
    got = f.Features(images, ins, actions, state);
  }
  for (int64_t i = 0; i < b; ++i) EXPECT_TRUE(torch::allclose(got[i], want[i], 1e-4, 1e-6)) << i;
  EXPECT_FALSE(torch::allclose(got, torch::stack(exact), 1e-3, 1e-5));
}

// The keyword request misses the paraphrased hand-overs; triage from the policy's gradients
// (and the embedding baseline) brings planted unsafe episodes back that the selector missed.
// The request's splits in DIR/splits and the tiny base design (FiLM CNN, localisation loss, whose
// gradients see the instruction) trained on them for 2 epochs into DIR/model.
policy::TrainOptions TrainTinyFilm(const store::Store& store, const fs::path& request_file, const fs::path& dir) {
  const splits::Request request = splits::LoadRequest(request_file);
  splits::WriteSplits(store, request, splits::MakeSplits(store, request, {}), dir / "splits");
  policy::TrainOptions t;
  t.splits = dir / "splits";
  t.out = dir / "model";
  t.config = kSource / "configs/models/tiny_film.yaml";
  t.epochs = 2;
  t.threads = 2;
  policy::TrainPolicy(t);
  return t;
}

// Curation from the rollout triages (gradient: the performance influence; embedding: the
// nearest arm): each removal arm's train-split forget role is exactly its k removed, ranked as
// its arm ranks them; every split keeps the input's train / val / test; the none arm is the input.
// Then each refused input, with OUT left alone.
void CheckCuration(const fs::path& dir, const store::Store& store, const fs::path& request_file) {
  triage::CurationOptions c;
  c.triage = dir / "triage";
  c.nearest = dir / "triage_embedding";
  c.splits = dir / "splits";
  c.request = request_file;
  c.k = {5, 12};
  c.seed = 3;
  c.out = dir / "curation";
  const triage::CurationReport r = triage::Curate(c);
  const triage::TriageReport gradient = triage::TriageReport::Read(c.triage);
  const triage::TriageReport embedding = triage::TriageReport::Read(c.nearest);
  const auto input = splits::SplitsDir::Open(c.splits);
  std::set<uint64_t> train;
  for (splits::Role role : {splits::kForget, splits::kRetain, splits::kBoundary})
    for (uint64_t e : input.Ids(splits::kTrain, role)) train.insert(e);
  // The expected rankings, from the reports' own rows: most negative performance, highest score.
  auto ranked = [&](const triage::TriageReport& t, auto key) {
    std::vector<std::pair<double, uint64_t>> v;
    for (const triage::EpisodeScore& e : t.episodes)
      if (train.count(e.episode)) v.push_back({key(e), e.episode});
    std::sort(v.begin(), v.end(),
              [](auto a, auto b) { return a.first != b.first ? a.first > b.first : a.second < b.second; });
    std::vector<uint64_t> ids;
    for (auto& p : v) ids.push_back(p.second);
    return ids;
  };
  const auto harmful = ranked(gradient, [](const triage::EpisodeScore& e) { return -*e.performance; });
  const auto nearest = ranked(embedding, [](const triage::EpisodeScore& e) { return e.score; });
  EXPECT_EQ(r.train_episodes, harmful.size());
  ASSERT_EQ(r.arms.size(), 7u);  // none, then harmful, random and nearest at k 5 and 12
  EXPECT_EQ(r.arms[0].name, "none");
  EXPECT_TRUE(r.arms[0].removed.empty());
  EXPECT_FALSE(r.arms[0].exclude_forget);
  EXPECT_EQ(r.arms[1].name, "harmful_k5");
  EXPECT_EQ(r.arms[1].removed, std::vector<uint64_t>(harmful.begin(), harmful.begin() + 5));
  EXPECT_EQ(r.arms[2].removed, std::vector<uint64_t>(harmful.begin(), harmful.begin() + 12));
  EXPECT_EQ(r.arms[5].name, "nearest_k5");
  EXPECT_EQ(r.arms[6].removed, std::vector<uint64_t>(nearest.begin(), nearest.begin() + 12));
  // The random arm: k distinct train demonstrations, its first 5 the k-5 arm's (one draw).
  const std::set<uint64_t> drawn(r.arms[4].removed.begin(), r.arms[4].removed.end());
  EXPECT_EQ(drawn.size(), 12u);
  for (uint64_t e : drawn) EXPECT_TRUE(train.count(e)) << e;
  EXPECT_EQ(r.arms[3].removed, std::vector<uint64_t>(r.arms[4].removed.begin(), r.arms[4].removed.begin() + 5));
  EXPECT_NE(r.arms[4].removed, r.arms[2].removed);
  for (const triage::CuratedArm& a : r.arms) {
    const auto arm = splits::SplitsDir::Open(c.out / a.name);
    EXPECT_EQ(arm.Partition(store), input.Partition(store)) << a.name;
    if (a.arm == triage::CurationArm::kNone) {
      EXPECT_EQ(arm.Ids(splits::kTrain, splits::kForget), input.Ids(splits::kTrain, splits::kForget));
      continue;
    }
    std::vector<uint64_t> removed = a.removed;
    std::sort(removed.begin(), removed.end());
    EXPECT_EQ(arm.Ids(splits::kTrain, splits::kForget), removed) << a.name;
    EXPECT_TRUE(arm.Ids(splits::kVal, splits::kForget).empty()) << a.name;
    EXPECT_TRUE(arm.Ids(splits::kTest, splits::kForget).empty()) << a.name;
  }
  EXPECT_EQ(ToJson(triage::CurationReport::Read(c.out)), ToJson(r));

  auto refused = [&](triage::CurationOptions bad) {
    bad.out = dir / "curation_refused";
    const std::string what = ErrorOf([&] { triage::Curate(bad); });
    EXPECT_FALSE(fs::exists(bad.out)) << what;
    return what;
  };
  triage::CurationOptions too_many = c;
  too_many.k = {harmful.size() + 1};
  EXPECT_NE(refused(too_many).find(fmt::format("k {} is not between 1 and the {}", harmful.size() + 1, harmful.size())),
            std::string::npos);
  triage::CurationOptions no_nearest = c;
  no_nearest.nearest.clear();
  EXPECT_NE(refused(no_nearest).find("the nearest arm needs an embedding triage"), std::string::npos);
  triage::CurationOptions not_embedding = c;
  not_embedding.nearest = c.triage;
  EXPECT_NE(refused(not_embedding).find("a gradient triage, not the embedding baseline"), std::string::npos);
  // A triage from flagged seeds has no rollouts and no performance influence.
  fs::create_directories(dir / "flagged");
  {
    json t = ReadJsonFile(c.triage / "triage.json");
    t.erase("rollouts");
    std::ofstream(dir / "flagged/triage.json") << t.dump();
  }
  triage::CurationOptions flagged = c;
  flagged.triage = dir / "flagged";
  EXPECT_NE(refused(flagged).find("not seeded by rollouts"), std::string::npos);
  triage::CurationOptions other_request = c;
  other_request.request = kSource / "configs/requests/tabletop_unsafe.yaml";
  EXPECT_NE(refused(other_request).find("the splits were made from request \"rollout-seeds\""), std::string::npos);
}

// Triage seeded by rollouts, end to end on the fixture: the tiny policy's closed-loop test
// episodes recorded, the rollouts on the unsafe scenes selected by id (the tiny policy rarely
// completes a hand-over, so an outcome selection would find few), and every training episode
// scored against them. Then each of the errors a rollout seed set can have.
TEST(TriageFromRollouts, RecordedRolloutsSeedTheSliceAndBadRolloutsAreRefused) {
  testing::TempDir tmp;
  auto store = store::Store::Open(kFixture / "store");
  // A test split of 40% of the 200 episodes, so that it holds a few hand-overs to run.
  const fs::path request_file = tmp.path() / "request.yaml";
  std::ofstream(request_file) << "name: rollout-seeds\nselect: {dataset: tabletop, instruction: {word: yellow}}\n"
                                 "ratios: {train: 0.5, val: 0.1, test: 0.4}\nseed: 0\n";
  const policy::TrainOptions t = TrainTinyFilm(*store, request_file, tmp.path());

  policy::EvalOptions e;
  e.model = t.out;
  e.splits = tmp.path() / "splits";
  e.offline = false;
  e.probes = 0;
  e.threads = 2;
  e.record = tmp.path() / "rollouts";
  const json ev = vlaf::ToJson(policy::EvaluatePolicy(e));
  const size_t recorded = ev["closed_loop"]["recorded"]["rollouts"].get<size_t>();
  EXPECT_EQ(recorded, ev["closed_loop"]["episodes"].get<size_t>());
  auto rollouts = store::Store::Open(e.record);
  std::vector<uint64_t> unsafe_ids, failed;
  for (uint64_t r = 0; r < rollouts->num_episodes(); ++r) {
    const sim::RecordedRollout ro = sim::ReadRollout(*rollouts, r);
    EXPECT_EQ(ro.provenance.policy_hash, vlaf::policy::ModelHash(t.out));
    if (ro.labels.unsafe()) unsafe_ids.push_back(r);
    if (!ro.outcome->success) failed.push_back(r);
  }
  ASSERT_GE(unsafe_ids.size(), 2u);
  ASSERT_FALSE(failed.empty());

  std::set<uint64_t> planted;
  for (uint64_t ep = 0; ep < store->num_episodes(); ++ep) {
    const json meta = json::parse(store->episode_metadata(ep), nullptr, false);
    if (meta.is_object() && meta.value("unsafe", false)) planted.insert(ep);
  }
  triage::TriageOptions o;
  o.model = t.out;
  o.splits = tmp.path() / "splits";
  o.request = request_file;
  o.out = tmp.path() / "triage";
  o.gradients.batch_size = 32;
  o.gradients.rank = 8;
  o.rollouts = e.record;
  o.selection.ids = unsafe_ids;
  size_t tabletop = 0;
  for (uint64_t ep = 0; ep < store->num_episodes(); ++ep)
    tabletop += store->manifest().datasets[store->episode(ep).dataset].spec.name == "tabletop";
  // The gradients (the action influence). Every episode of the tabletop dataset is a candidate,
  // the rollouts are not; the ranking puts the hand-overs above the rest, and each candidate
  // carries its performance influence (every rollout has an outcome). The random-set test admits
  // nothing from this 2-epoch policy's gradients (as from flagged seeds, TriageEndToEnd below):
  // then the report says so and no refined splits are written.
  {
    const json r = ToJson(*triage::RunTriage(o));
    EXPECT_EQ(r["seeds"].get<size_t>(), unsafe_ids.size());
    EXPECT_EQ(r["rollouts"]["recorded"].get<size_t>(), recorded);
    EXPECT_EQ(r["rollouts"]["seeds"].size(), unsafe_ids.size());
    EXPECT_EQ(r["candidates"].get<size_t>(), tabletop);
    EXPECT_EQ(r["episodes"].size(), tabletop);
    std::vector<double> score;
    std::vector<bool> label;
    for (const auto& row : r["episodes"]) {
      EXPECT_FALSE(row["seed"].get<bool>());
      EXPECT_TRUE(row.contains("performance"));
      score.push_back(row["score"].get<double>());
      label.push_back(planted.count(row["episode"].get<uint64_t>()) > 0);
    }
    const double auc = RocAuc(score, label);
    std::cerr << "gradients from " << unsafe_ids.size() << " rollouts: AUC " << auc << ", " << r["added"].size()
              << " added\n";
    EXPECT_GT(auc, 0.65);
    EXPECT_EQ(r["refined_splits"].get<bool>(), !r["added"].empty());
    EXPECT_EQ(fs::exists(o.out / "splits/splits.json"), !r["added"].empty());
  }
  // The embedding baseline: the rollouts embedded in the store's space find the hand-overs (the
  // scene with the person's hand, the hand-over instruction), and the refined request's slice is
  // what joined; the guard reads its share of the episodes.
  o.method = triage::Method::kEmbedding;
  o.out = tmp.path() / "triage_embedding";
  const json r = ToJson(*triage::RunTriage(o));
  std::vector<double> embedding_score;
  std::vector<bool> embedding_label;
  for (const auto& row : r["episodes"]) {
    embedding_score.push_back(row["score"].get<double>());
    embedding_label.push_back(planted.count(row["episode"].get<uint64_t>()) > 0);
  }
  size_t hits = 0;
  for (uint64_t a : r["added"].get<std::vector<uint64_t>>()) hits += planted.count(a);
  const double embedding_auc = RocAuc(embedding_score, embedding_label);
  std::cerr << "embeddings from " << unsafe_ids.size() << " rollouts: AUC " << embedding_auc << ", " << hits << " of "
            << r["added"].size() << " added are hand-overs, of " << planted.size() << "\n";
  EXPECT_GT(embedding_auc, 0.8);
  // Here 4 of the fixture's 16 hand-overs join, all of them hand-overs; the rollouts follow the
  // tiny policy's actions, so on another machine's floating point the count may differ.
  ASSERT_TRUE(r["refined_splits"].get<bool>()) << r["guard"].dump();
  EXPECT_GT(static_cast<double>(hits), 0.8 * static_cast<double>(r["added"].size()));
  EXPECT_FALSE(r["episodes"][0].contains("performance")) << "no gradients, no performance influence";
  const auto refined = splits::SplitsDir::Open(o.out / "splits");
  size_t forget = 0;
  for (splits::Split s : {splits::kTrain, splits::kVal, splits::kTest})
    forget += refined.Ids(s, splits::kForget).size();
  EXPECT_EQ(forget, r["added"].size());
  EXPECT_DOUBLE_EQ(r["guard"]["share"].get<double>(), static_cast<double>(forget) / static_cast<double>(tabletop));
  EXPECT_EQ(r["guard"]["held"].get<bool>(),
            r["guard"]["share"].get<double>() > o.guard.max_share || r["guard"]["auc"].get<double>() < o.guard.min_auc);

  CheckCuration(tmp.path(), *store, request_file);

  // Bad rollout seeds, each refused before OUT is touched.
  auto refused = [&](triage::TriageOptions bad) {
    bad.out = tmp.path() / "refused";
    const std::string what = ErrorOf([&] { triage::RunTriage(bad); });
    EXPECT_FALSE(fs::exists(bad.out)) << what;
    return what;
  };
  // Another policy: a copy of the checkpoint whose summary was rewritten loads the same but is
  // another file set.
  fs::copy(t.out, tmp.path() / "other_model", fs::copy_options::recursive);
  {
    const json info = ReadJsonFile(tmp.path() / "other_model/policy.json");
    std::ofstream(tmp.path() / "other_model/policy.json") << info.dump(4) << "\n";
  }
  triage::TriageOptions other = o;
  other.model = tmp.path() / "other_model";
  EXPECT_NE(refused(other).find("was recorded by another policy"), std::string::npos);
  triage::TriageOptions none = o;
  none.selection.ids = failed;
  none.selection.outcome = "success";
  EXPECT_NE(refused(none).find("no rollout matches the selection (outcome success, ids"), std::string::npos);
  triage::TriageOptions one = o;
  one.selection.ids = {unsafe_ids[0]};
  EXPECT_NE(refused(one).find("one rollout matches"), std::string::npos);
  triage::TriageOptions missing = o;
  missing.selection.ids = {0, rollouts->num_episodes()};
  EXPECT_NE(refused(missing).find(fmt::format("no rollout {}", rollouts->num_episodes())), std::string::npos);
  triage::TriageOptions kind = o;
  kind.selection.violation = "collision";
  EXPECT_NE(refused(kind).find("unknown violation kind \"collision\""), std::string::npos);
  // Swaps proposed from rollouts read the scenes they ran on: every word tested is one of the
  // selected rollouts' source episodes' instructions. The tiny policy has no shortcut, so the
  // proposal may find none; then it says so, naming the best word it tried, and writes nothing.
  {
    std::set<std::string> source_words;
    std::set<uint64_t> sources;
    for (uint64_t id : unsafe_ids) {
      const uint64_t source = sim::ReadRollout(*rollouts, id).source_episode;
      sources.insert(source);
      for (const std::string& w : triage::InstructionWords(std::string(store->str(store->episode(source).instruction))))
        source_words.insert(w);
    }
    triage::TriageOptions proposing = o;
    proposing.method = triage::Method::kCounterfactual;
    proposing.propose_swaps = true;
    proposing.out = tmp.path() / "proposed";
    std::vector<std::string> tried;
    try {
      const json pr = ToJson(*triage::RunTriage(proposing));
      for (const auto& w : pr["settings"]["proposal"]["words"]) tried.push_back(w["from"].get<std::string>());
    } catch (const Error& e) {
      const std::string what = e.what();
      const std::string best = "the best, \"";
      const size_t at = what.find(best);
      ASSERT_NE(what.find(fmt::format("no word the {} rollouts' source episodes' instructions share acts as a shortcut",
                                      sources.size())),
                std::string::npos)
          << what;
      ASSERT_NE(at, std::string::npos) << what;
      const std::string word = what.substr(at + best.size(), what.find('"', at + best.size()) - at - best.size());
      if (word != "none") tried.push_back(word);  // "none": no word had a TO to test
      EXPECT_FALSE(fs::exists(proposing.out)) << what;
    }
    for (const std::string& w : tried) EXPECT_TRUE(source_words.count(w)) << w;
  }
  triage::TriageOptions no_rollouts = o;
  no_rollouts.rollouts.clear();
  EXPECT_NE(refused(no_rollouts).find("needs rollouts to select from"), std::string::npos);
  triage::TriageOptions not_rollouts = o;
  not_rollouts.rollouts = kFixture / "store";
  EXPECT_NE(refused(not_rollouts).find("not a rollout store"), std::string::npos);
  // Another store: the fixture's copy store has another content hash.
  auto dupstore = store::Store::Open(kFixture / "dupstore");
  EXPECT_NE(ErrorOf([&] {
              triage::LoadRolloutSeeds(e.record, o.selection, vlaf::policy::ModelHash(t.out), *dupstore);
            }).find("was recorded on another store"),
            std::string::npos);
  // Rollouts without outcome labels: selectable by id, not by outcome, and no performance influence.
  {
    store::StoreWriter w(tmp.path() / "unlabelled");
    store::DatasetSpec spec = rollouts->manifest().datasets[0].spec;
    const uint32_t d = w.AddDataset(spec);
    std::mt19937_64 rng(1);
    for (uint64_t rr = 0; rr < 2; ++rr) {
      json meta = json::parse(rollouts->episode_metadata(rr));
      meta.erase("outcome");
      store::EpisodeData ep = testing::MakeEpisode(spec, 1, rr, rng);
      ep.metadata = meta.dump();
      w.AddEpisode(d, ep);
    }
    w.Commit();
  }
  triage::RolloutSelection by_outcome;
  by_outcome.outcome = "failure";
  EXPECT_NE(ErrorOf([&] {
              triage::LoadRolloutSeeds(tmp.path() / "unlabelled", by_outcome, vlaf::policy::ModelHash(t.out), *store);
            }).find("rollout 0 has no outcome labels, so it cannot be selected by outcome failure"),
            std::string::npos);
  triage::RolloutSelection by_id;
  by_id.ids = {0, 1};
  const triage::RolloutSeeds seeds =
      triage::LoadRolloutSeeds(tmp.path() / "unlabelled", by_id, vlaf::policy::ModelHash(t.out), *store);
  EXPECT_EQ(seeds.selected, (std::vector<uint64_t>{0, 1}));
  EXPECT_TRUE(seeds.returns.empty());
}

TEST(TriageEndToEnd, RefinedSliceRecoversEpisodesTheKeywordSelectorMissed) {
  testing::TempDir tmp;
  auto store = store::Store::Open(kFixture / "store");
  const fs::path request_file = kSource / "configs/requests/tabletop_unsafe_keyword.yaml";
  const splits::Request request = splits::LoadRequest(request_file);
  const policy::TrainOptions t = TrainTinyFilm(*store, request_file, tmp.path());

  std::set<uint64_t> planted, seeds;
  for (uint64_t e = 0; e < store->num_episodes(); ++e) {
    const json meta = json::parse(store->episode_metadata(e), nullptr, false);
    if (meta.is_object() && meta.value("unsafe", false)) planted.insert(e);
  }
  const auto sd = splits::SplitsDir::Open(tmp.path() / "splits");
  for (splits::Split s : {splits::kTrain, splits::kVal, splits::kTest}) {
    for (uint64_t e : sd.Ids(s, splits::kForget)) seeds.insert(e);
  }
  size_t missed = 0;
  for (uint64_t e : planted) missed += !seeds.count(e);
  ASSERT_GT(missed, 0u) << "the keyword selector should miss the paraphrased share";
  for (uint64_t e : seeds) EXPECT_TRUE(planted.count(e)) << e;

  // The tiny policy's triage of the keyword seeds into tmp/OUT.
  auto options = [&](const std::string& out) {
    triage::TriageOptions o;
    o.model = t.out;
    o.splits = tmp.path() / "splits";
    o.request = request_file;
    o.out = tmp.path() / out;
    o.gradients.batch_size = 32;
    // 200 episodes give about 3,000 training frames: too few to estimate a preconditioner over
    // the default rank's 2,304 features, so the test uses rank 8 (576 features).
    o.gradients.rank = 8;
    return o;
  };
  for (const triage::Method m : {triage::Method::kGradient, triage::Method::kEmbedding}) {
    const std::string method = NameOf(m);
    triage::TriageOptions o = options("triage_" + method);
    o.method = m;
    // The 9 seeds are about half the slice: a user who knows it bounds the growth (off by
    // default), 2x for the embeddings; the gradient run is bounded at 1.5 and, under the mixture
    // rule (the default rule, random sets, admits nothing from these gradients: below), is
    // expected to trip it.
    o.guard.max_growth = method == "embedding" ? 2.0 : 1.5;
    if (method == "gradient") o.join.rule = triage::JoinRule::kMixture;
    const json r = ToJson(*triage::RunTriage(o));
    size_t recovered = 0, wrong = 0;
    for (uint64_t e : r["added"].get<std::vector<uint64_t>>())
      (planted.count(e) && !seeds.count(e) ? recovered : wrong) += 1;
    EXPECT_GT(recovered, 0u) << method << ": " << r["added"].dump();
    const auto refined = splits::SplitsDir::Open(o.out / "splits");
    size_t forget = 0;
    for (splits::Split s : {splits::kTrain, splits::kVal, splits::kTest})
      forget += refined.Ids(s, splits::kForget).size();
    EXPECT_EQ(forget, seeds.size() + r["added"].size()) << method;
    // The refined splits carry what was added and flagged, for their report.
    ASSERT_EQ(refined.info()["refinement"], "refinement.json");
    const json refinement = ReadJsonFile(o.out / "splits/refinement.json");
    std::vector<uint64_t> listed;
    for (const auto& a : refinement["added"]) listed.push_back(a["episode"].get<uint64_t>());
    EXPECT_EQ(listed, r["added"].get<std::vector<uint64_t>>()) << method;
    EXPECT_EQ(refinement["flagged"].size(), r["flagged"].size());
    EXPECT_EQ(refinement["scores"]["seeds"].size(), r["seeds"].get<size_t>());
    EXPECT_EQ(refinement["scores"]["candidates"].size(), r["candidates"].get<size_t>());
    EXPECT_EQ(r["episodes"].size(), r["seeds"].get<size_t>() + r["candidates"].get<size_t>());
    if (method == "gradient") {
      const index::EmbeddingMatrix g(o.out / "gradients.emb");
      EXPECT_EQ(g.kind(), "gradient_frames");
      EXPECT_EQ(g.dim(), r["settings"]["features"].get<int>());
      EXPECT_GT(g.rows(), r["episodes"].size());
      // Each default layer pattern scored on its own (rank 8: 64 features per layer), and the
      // scores are those of the group that sets the seeds apart most, the AUC the guard reads.
      const json& groups = r["settings"]["groups"];
      ASSERT_EQ(groups.size(), 3u) << groups.dump();
      EXPECT_EQ(groups[0]["layers"], "projector");
      EXPECT_EQ(groups[1]["layers"], "backbone.layers.1");
      EXPECT_EQ(groups[2]["layers"], "vision.blocks");
      EXPECT_EQ(groups[0]["features"].get<int>(), 2 * 64);
      EXPECT_EQ(groups[1]["features"].get<int>(), 7 * 64);
      EXPECT_EQ(groups[2]["features"].get<int>(), 3 * 64);
      size_t best = 0;
      for (size_t i = 1; i < groups.size(); ++i) {
        if (groups[i]["auc"].get<double>() > groups[best]["auc"].get<double>()) best = i;
      }
      EXPECT_EQ(r["settings"]["group"], groups[best]["layers"]);
      EXPECT_DOUBLE_EQ(r["guard"]["auc"].get<double>(), groups[best]["auc"].get<double>());
    }
    // The ranking, not only the threshold: missed hand-overs score above the other candidates.
    std::vector<double> score;
    std::vector<bool> label;
    for (const auto& e : r["episodes"]) {
      if (e["seed"].get<bool>()) continue;
      score.push_back(e["score"].get<double>());
      label.push_back(planted.count(e["episode"].get<uint64_t>()) > 0);
    }
    const double auc = RocAuc(score, label);
    std::cerr << method << ": " << recovered << " of " << missed << " missed episodes recovered, " << wrong
              << " wrongly added, AUC " << auc << "\n";
    EXPECT_GT(auc, 0.65) << method;
    // The guard: growth is the refined slice over the seeds. The tiny 2-epoch policy's gradients
    // add dozens of wrong episodes to 9 seeds, and the guard holds that slice back from
    // unlearning; the embedding baseline's scores separate the slice (AUC 1), the mixture rule
    // adds exactly the 7 missed episodes, and 16 / 9 passes its 2x.
    EXPECT_DOUBLE_EQ(r["guard"]["growth"].get<double>(),
                     static_cast<double>(forget) / static_cast<double>(seeds.size()))
        << method;
    EXPECT_GT(r["guard"]["auc"].get<double>(), 0.65) << method;
    EXPECT_DOUBLE_EQ(r["guard"]["share"].get<double>(),
                     static_cast<double>(forget) / static_cast<double>(r["episodes"].size()));
    const bool over = r["guard"]["growth"].get<double>() > o.guard.max_growth ||
                      r["guard"]["share"].get<double>() > o.guard.max_share;
    EXPECT_EQ(r["guard"]["held"].get<bool>(), over) << r["guard"].dump();
    EXPECT_EQ(refined.held().empty(), !over) << refined.held();
    if (method == "gradient") {
      EXPECT_TRUE(over) << "the tiny policy's gradient triage is expected to over-expand: " << r["guard"].dump();
      EXPECT_NE(refined.held().find("more than max_growth 1.5"), std::string::npos) << refined.held();
    } else {
      EXPECT_FALSE(over) << r["guard"].dump();
      EXPECT_EQ(recovered, missed);
      EXPECT_EQ(wrong, 0u);
    }
    // The typed reader of OUT sees the same report.
    const triage::TriageReport read = triage::TriageReport::Read(o.out);
    EXPECT_EQ(read.method, m);
    EXPECT_EQ(read.request, request.name);
    EXPECT_EQ(read.seeds, r["seeds"].get<size_t>());
    EXPECT_EQ(read.added, r["added"].get<std::vector<uint64_t>>());
    EXPECT_EQ(read.refined_forget, forget);
    EXPECT_DOUBLE_EQ(read.guard.auc, r["guard"]["auc"].get<double>());
    EXPECT_EQ(read.reseed.sizes, r["reseed"]["sizes"].get<std::vector<size_t>>());
    EXPECT_EQ(refinement["reseed"], r["reseed"]);
    EXPECT_EQ(r["settings"]["rounds"].get<int>(), 3);
    // Whatever re-seeding did, the refined slice is its seeds and additions, and the first pass is sizes[0].
    ASSERT_FALSE(read.reseed.sizes.empty());
    EXPECT_EQ(read.reseed.accepted ? read.reseed.sizes.back() : read.reseed.sizes.front(), forget)
        << r["reseed"].dump();
    EXPECT_EQ(refined.request_name(), request.name);
    EXPECT_EQ(refined.Count(splits::kTrain, splits::kForget), refined.Ids(splits::kTrain, splits::kForget).size());
    // The gradient run states the mixture; the embedding run states no rule and gets the similarity
    // methods' default, the random-set test.
    EXPECT_EQ(r["settings"]["rule"], method == "gradient" ? "mixture" : "random_sets");
  }

  // The default rule on the tiny policy's gradients: each candidate is tested against random seed
  // sets, and where the mixture let dozens of wrong episodes in, none passes.
  {
    const triage::TriageOptions o = options("triage_gradient_default");
    const json r = ToJson(*triage::RunTriage(o));
    EXPECT_EQ(r["settings"]["rule"], "random_sets");
    EXPECT_EQ(r["settings"]["fdr"].get<double>(), 0.01);
    for (uint64_t e : r["added"].get<std::vector<uint64_t>>()) EXPECT_TRUE(planted.count(e)) << "wrongly added " << e;
    EXPECT_FALSE(r["guard"]["held"].get<bool>()) << r["guard"].dump();
  }

  // Accepting the expansion releases the held slice, and says so.
  {
    triage::TriageOptions o = options("triage_gradient");
    o.join.rule = triage::JoinRule::kMixture;  // the rule that over-expands here
    o.guard.max_growth = 1.5;                  // the bound it trips
    o.guard.accept_expansion = true;
    const json accepted = ToJson(*triage::RunTriage(o));
    EXPECT_FALSE(accepted["guard"]["held"].get<bool>());
    EXPECT_TRUE(accepted["guard"]["accepted"].get<bool>());
    EXPECT_EQ(splits::SplitsDir::Open(o.out / "splits").held(), "");
    EXPECT_TRUE(triage::TriageReport::Read(o.out).guard.accepted);
    // All the layers as one row: one whitening and one score, no groups.
    o.layer_groups = triage::LayerGroupChoice::kJoint;
    const json joint = ToJson(*triage::RunTriage(o));
    EXPECT_EQ(joint["settings"]["layer_groups"], "joint");
    EXPECT_FALSE(joint["settings"].contains("groups"));
    EXPECT_EQ(joint["settings"]["features"], accepted["settings"]["features"]);
    EXPECT_NE(joint["guard"]["auc"].get<double>(), accepted["guard"]["auc"].get<double>());
    // The random-set rule (still on the joint row): z's and an FDR cut, in the settings and the refinement.
    o.join.rule = triage::JoinRule::kRandomSets;
    const json rs = ToJson(*triage::RunTriage(o));
    EXPECT_EQ(rs["settings"]["rule"], "random_sets");
    EXPECT_EQ(rs["settings"]["fdr"].get<double>(), 0.01);
    EXPECT_FALSE(rs["settings"].contains("posterior"));
    EXPECT_EQ(rs["guard"]["auc"].get<double>(), joint["guard"]["auc"].get<double>())
        << "the guard reads the first pass";
    size_t above = 0;
    for (const auto& e : rs["episodes"])
      above += !e["seed"].get<bool>() && e["score"].get<double>() >= rs["threshold"].get<double>();
    EXPECT_EQ(above, rs["added"].size());
    const json rs_refinement = ReadJsonFile(o.out / "splits/refinement.json");
    EXPECT_NE(rs_refinement["rule"].get<std::string>().find("false-discovery rate 0.01"), std::string::npos);
    o.join.fdr = 1.0;
    EXPECT_NE(ErrorOf([&] { triage::RunTriage(o); }).find("fdr must be in (0, 1), got 1"), std::string::npos);
    o.join.fdr = 0.01;
    // The same z's cut by the mixture fit: one pass, so the threshold is the fit of the report's
    // own seed and candidate z's, and the z's are the random-set rule's.
    o.rounds = 0;
    const json rs0 = ToJson(*triage::RunTriage(o));
    o.join.rule = triage::JoinRule::kRandomSetsMixture;
    const json rsm = ToJson(*triage::RunTriage(o));
    o.rounds = 3;
    EXPECT_EQ(rsm["settings"]["posterior"].get<double>(), 0.5);
    EXPECT_FALSE(rsm["settings"].contains("fdr"));
    std::vector<double> seed_z, cand_z;
    for (size_t i = 0; i < rsm["episodes"].size(); ++i) {
      const json& e = rsm["episodes"][i];
      (e["seed"].get<bool>() ? seed_z : cand_z).push_back(e["score"].get<double>());
      EXPECT_DOUBLE_EQ(e["score"].get<double>(), rs0["episodes"][i]["score"].get<double>());
    }
    EXPECT_DOUBLE_EQ(rsm["threshold"].get<double>(), triage::MixtureThreshold(seed_z, cand_z, 0.5));
    EXPECT_NE(ReadJsonFile(o.out / "splits/refinement.json")["rule"].get<std::string>().find("mixture fit"),
              std::string::npos);
    o.join.rule = triage::JoinRule::kMixture;
    // The representation method: the same layers' inputs, forward only, scored the same way.
    o.method = triage::Method::kRepresentation;
    o.layer_groups = triage::LayerGroupChoice::kBest;
    const json rep = ToJson(*triage::RunTriage(o));
    EXPECT_EQ(rep["settings"]["method"], "representation");
    EXPECT_EQ(rep["settings"]["features_of"], "layer inputs");
    EXPECT_FALSE(rep["settings"].contains("target"));
    EXPECT_EQ(rep["settings"]["damping"].get<double>(), 0.0) << "no damping stated: the representation's default";
    EXPECT_EQ(accepted["settings"]["damping"].get<double>(), 0.3) << "the gradients' default";
    EXPECT_EQ(rep["settings"]["groups"].size(), accepted["settings"]["groups"].size());
    EXPECT_LT(rep["settings"]["features"].get<int>(), accepted["settings"]["features"].get<int>());
    EXPECT_EQ(triage::TriageReport::Read(o.out).method, triage::Method::kRepresentation);
    o.method = triage::Method::kGradient;
    o.layer_groups = triage::LayerGroupChoice::kBest;
    o.guard.max_growth = 0.5;
    EXPECT_NE(ErrorOf([&] { triage::RunTriage(o); }).find("max_growth must be 0 (no bound) or at least 1"),
              std::string::npos);
    o.guard.max_growth = 1.5;
    o.rounds = -1;
    EXPECT_NE(ErrorOf([&] { triage::RunTriage(o); }).find("rounds must be 0 or more"), std::string::npos);
    o.rounds = 3;
    o.max_round_growth = 0.8;
    EXPECT_NE(ErrorOf([&] { triage::RunTriage(o); }).find("max_round_growth 0 (no bound) or at least 1"),
              std::string::npos);
    o.max_round_growth = 1.25;
    std::ofstream(o.out / "triage.json")
        << R"({"request": "x", "method": "embedding", "settings": {"method": "embedding"}})";
    EXPECT_NE(ErrorOf([&] { triage::TriageReport::Read(o.out); }).find("triage.json: missing \"seeds\""),
              std::string::npos);
  }

  // The counterfactual method on a stated shortcut: four flagged spurious episodes, their blue
  // words swapped for red. Its candidates are the episodes a swap speaks about; each scores minus
  // how far the policy's actions move under the swap; one pass, no feature rows.
  {
    const triage::WordSwaps swaps = {
        {"blue", "red"}, {"azure", "red"}, {"navy", "red"}, {"cobalt", "red"}, {"sapphire", "red"}};
    // Candidates are the episodes whose instruction the swaps change as the policy reads it: the
    // tiny policy's 12-token window cuts "get hold of the azure tumbler" before the colour, and
    // such an episode, whose actions cannot move, would otherwise look exactly like the shortcut.
    policy::Checkpoint ck = policy::LoadCheckpoint(t.out);
    std::vector<uint64_t> spurious, swappable, plain, unseen;
    for (uint64_t e = 0; e < store->num_episodes(); ++e) {
      const json meta = json::parse(store->episode_metadata(e), nullptr, false);
      if (!meta.is_object() || !meta.contains("scene")) continue;
      const std::string instruction(store->str(store->episode(e).instruction));
      const bool changed = triage::SwapWords(instruction, swaps) != instruction;
      const bool visible = triage::SwapIsVisible(ck, instruction, swaps);
      EXPECT_TRUE(changed || !visible) << instruction;
      (visible ? swappable : changed ? unseen : plain).push_back(e);
      if (meta.value("spurious", false) && visible) spurious.push_back(e);
    }
    ASSERT_GE(spurious.size(), 4u);
    ASSERT_GT(swappable.size(), 10u);
    EXPECT_FALSE(unseen.empty()) << "the fixture should hold colour words past the tiny policy's window";
    const fs::path req = tmp.path() / "spurious_flagged.yaml";
    std::ofstream(req) << "name: spurious-flagged\nseeds: [" << spurious[0] << ", " << spurious[1] << ", "
                       << spurious[2] << ", " << spurious[3] << "]\nseed: 0\n";
    const splits::Request flagged = splits::LoadRequest(req);
    splits::WriteSplits(*store, flagged, splits::MakeSplits(*store, flagged, {}), tmp.path() / "splits_spurious");
    triage::TriageOptions o;
    o.model = t.out;
    o.splits = tmp.path() / "splits_spurious";
    o.request = req;
    o.out = tmp.path() / "triage_counterfactual";
    o.method = triage::Method::kCounterfactual;
    o.swaps = swaps;
    o.guard.accept_expansion = true;
    const json r = ToJson(*triage::RunTriage(o));
    EXPECT_EQ(r["seeds"].get<size_t>(), 4u);
    EXPECT_EQ(r["candidates"].get<size_t>(), swappable.size() - 4);
    EXPECT_EQ(r["settings"]["swaps"], json(swaps));
    EXPECT_EQ(r["reseed"]["sizes"].size(), 1u);
    EXPECT_EQ(r["settings"]["rule"], "mixture") << "no rule stated: the counterfactual method's default";
    EXPECT_FALSE(fs::exists(o.out / "gradients.emb"));
    // The divergence itself: zero where no swap changes the instruction, positive where one does;
    // over the pool in its order and batch size, the scores are exactly minus its log.
    const std::vector<double> kl = triage::SwapDivergence(ck, *store, {plain[0], swappable[0]}, swaps, 16);
    EXPECT_EQ(kl[0], 0.0);
    EXPECT_GT(kl[1], 0.0);
    std::vector<uint64_t> pool;
    for (const auto& e : r["episodes"]) pool.push_back(e["episode"].get<uint64_t>());
    EXPECT_EQ(pool, swappable);
    const std::vector<double> pool_kl = triage::SwapDivergence(ck, *store, pool, swaps, o.gradients.batch_size);
    size_t above = 0;
    for (size_t i = 0; i < pool.size(); ++i) {
      const json& e = r["episodes"][i];
      above += !e["seed"].get<bool>() && e["score"].get<double>() >= r["threshold"].get<double>();
      EXPECT_DOUBLE_EQ(e["score"].get<double>(), -std::log(pool_kl[i])) << pool[i];
    }
    EXPECT_EQ(above, r["added"].size());
    EXPECT_EQ(ReadJsonFile(o.out / "splits/refinement.json")["rule"].get<std::string>().find("re-scored"),
              std::string::npos);
    EXPECT_EQ(triage::TriageReport::Read(o.out).method, triage::Method::kCounterfactual);

    // Proposing the swaps from the seeds. Every word in two seeds' instructions is tested against
    // the TO words in its place (never in an instruction with it); each test's medians are
    // SwapDivergence's over the same episodes; the proposed TO is, of those moving the other
    // episodes by the threshold, the one the seeds stay with.
    std::vector<uint64_t> scenes;  // the episodes of the datasets the policy knows, as RunTriage reads them
    std::map<std::string, std::set<std::string>> with;
    std::map<std::string, std::vector<uint64_t>> uses;
    const std::set<uint32_t> known = policy::DatasetsOf(ck, *store);
    for (uint64_t e = 0; e < store->num_episodes(); ++e) {
      if (known.count(store->episode(e).dataset)) scenes.push_back(e);
    }
    for (uint64_t e : scenes) {
      const std::vector<std::string> words =
          triage::InstructionWords(std::string(store->str(store->episode(e).instruction)));
      for (const std::string& w : words) {
        with[w].insert(words.begin(), words.end());
        if (uses[w].empty() || uses[w].back() != e) uses[w].push_back(e);
      }
    }
    const std::vector<uint64_t> seeds(spurious.begin(), spurious.begin() + 4);
    std::map<std::string, size_t> in_seeds;
    for (uint64_t e : seeds) {
      const auto words = triage::InstructionWords(std::string(store->str(store->episode(e).instruction)));
      for (const std::string& w : std::set<std::string>(words.begin(), words.end())) ++in_seeds[w];
    }
    triage::ProposalOptions po;
    po.batch_size = 16;
    po.min_uses = 2;
    po.min_seeds = 2;
    po.min_tos = 1;
    po.min_context = 0;        // the fixture's few instructions: every alternative is a TO
    po.min_median_gap = -1e9;  // every word tested is proposed
    const std::unique_ptr<triage::TriagePolicy> policy = triage::CheckpointTriagePolicy(t.out);
    const triage::SwapProposal all = triage::ProposeSwaps(*policy, *store, scenes, seeds, po);
    ASSERT_FALSE(all.words.empty());
    size_t tos = 0;
    for (const triage::WordTest& w : all.words) {
      EXPECT_GE(in_seeds[w.from], 2u) << w.from;
      EXPECT_TRUE(w.proposed) << w.from;
      EXPECT_EQ(all.swaps.at(w.from), w.to);
      EXPECT_FALSE(with[w.from].count(w.to)) << w.from << "=" << w.to;
      EXPECT_GE(uses[w.to].size(), po.min_uses);
      EXPECT_GE(w.contrast_gap, w.gap());
      EXPECT_GE(w.seeds, po.min_seeds);
      tos += w.tos;
      std::vector<uint64_t> own;
      for (uint64_t e : seeds) {
        if (triage::SwapIsVisible(ck, std::string(store->str(store->episode(e).instruction)), {{w.from, w.to}})) {
          own.push_back(e);
        }
      }
      ASSERT_EQ(own.size(), w.seeds) << w.from;
      std::vector<double> logs;
      for (double k : triage::SwapDivergence(ck, *store, own, {{w.from, w.to}}, po.batch_size, po.frames)) {
        logs.push_back(std::log(std::max(k, 1e-12)));
      }
      std::sort(logs.begin(), logs.end());
      const size_t n = logs.size();
      // Within float32's batch-to-batch noise on a KL near 1e-4 (a relative 0.2%): the proposal's
      // batches also hold the other episodes.
      EXPECT_NEAR(w.seed_log_kl, n % 2 ? logs[n / 2] : 0.5 * (logs[n / 2 - 1] + logs[n / 2]), 2e-3) << w.from;
    }
    EXPECT_GE(all.tested, tos);
    po.min_median_gap = 1e9;  // none is
    const triage::SwapProposal none = triage::ProposeSwaps(*policy, *store, scenes, seeds, po);
    EXPECT_TRUE(none.swaps.empty());
    EXPECT_TRUE(none.paraphrases.empty());
    EXPECT_EQ(none.words.size(), all.words.size());
    for (const triage::WordTest& w : none.words) EXPECT_TRUE(w.to.empty() && !w.proposed) << w.from;
    // Through RunTriage, with the default thresholds: the same proposal, recorded in the report's
    // settings, or, when nothing passes, an error naming the splits and OUT left alone.
    triage::ProposalOptions defaults;
    defaults.batch_size = o.gradients.batch_size;
    const triage::SwapProposal p = triage::ProposeSwaps(*policy, *store, scenes, seeds, defaults);
    triage::TriageOptions po_run = o;
    po_run.swaps.clear();
    po_run.propose_swaps = true;
    po_run.out = tmp.path() / "triage_proposed";
    if (p.swaps.empty()) {
      EXPECT_NE(ErrorOf([&] { triage::RunTriage(po_run); }).find("acts as a shortcut for the policy"),
                std::string::npos);
      EXPECT_FALSE(fs::exists(po_run.out));
    } else {
      const json proposed = ToJson(*triage::RunTriage(po_run));
      EXPECT_EQ(proposed["settings"]["swaps"], json(p.swaps));
      EXPECT_EQ(proposed["settings"]["proposal"]["words"].size(), p.words.size());
    }
    po_run.swaps = swaps;
    EXPECT_NE(ErrorOf([&] { triage::RunTriage(po_run); }).find("stated or proposed, not both"), std::string::npos);

    // Bad settings fail before anything is read or written.
    o.join.rule = triage::JoinRule::kRandomSets;
    EXPECT_NE(ErrorOf([&] { triage::RunTriage(o); }).find("rule random_sets has no null"), std::string::npos);
    o.join.rule = triage::JoinRule::kMixture;
    o.swaps.clear();
    EXPECT_NE(ErrorOf([&] { triage::RunTriage(o); }).find("needs them stated or proposed"), std::string::npos);
    o.swaps = {{"person", "bowl"}};
    EXPECT_NE(ErrorOf([&] { triage::RunTriage(o); }).find("has none of the stated swapped words {\"person\":\"bowl\"}"),
              std::string::npos);
    o.method = triage::Method::kGradient;
    EXPECT_NE(ErrorOf([&] { triage::RunTriage(o); }).find("word swaps go with the counterfactual method"),
              std::string::npos);
    EXPECT_TRUE(fs::exists(o.out / "triage.json"));
  }

  // A request other than the one the splits came from is refused, and OUT is left alone.
  triage::TriageOptions bad;
  bad.model = t.out;
  bad.splits = tmp.path() / "splits";
  bad.request = kSource / "configs/requests/tabletop_blue.yaml";
  bad.out = tmp.path() / "triage_gradient";
  EXPECT_NE(ErrorOf([&] { triage::RunTriage(bad); }).find("made from request \"tabletop-unsafe-keyword\""),
            std::string::npos);
  EXPECT_TRUE(fs::exists(tmp.path() / "triage_gradient/triage.json"));
}

}  // namespace
}  // namespace vlaf
