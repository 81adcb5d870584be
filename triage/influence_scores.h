// Scores of candidate episodes against a seed forget set, from feature rows (gradient features
// or any embedding), and the metrics that judge them. Matrices are row-major float, n rows of
// d columns (`x[i * d + j]`), as everywhere in vlaforget.
#pragma once

#include <cstddef>
#include <array>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "util/enum_names.h"

namespace vlaf::triage {

// Row g of the result is the mean of the rows i of x with group[i] == g (zeros for an empty
// group): frames to episodes, "mean over steps" as CUPID aggregates trajectories.
std::vector<float> GroupMeans(const float* x, size_t n, int d, const std::vector<size_t>& group, size_t groups);

// Whitens m rows of `x` in place with a damped Gauss-Newton preconditioner estimated on the n
// rows of `train`: afterwards the inner product of two rows is a^T (F + lambda I)^-1 b, with
// F = train^T train / n and lambda = damping * trace(F) / d. Requires damping > 0.
void Precondition(const float* train, size_t n, int d, double damping, float* x, size_t m);

// The two halves of Precondition, for rows spread over processes (mpirun ranks): the
// unnormalised second moment train^T train of n rows (d x d doubles, row-major), which sums over
// disjoint sets of rows, and the whitening from a moment summed over n rows in all.
std::vector<double> SecondMoment(const float* train, size_t n, int d);
void PreconditionWithMoment(const std::vector<double>& moment, size_t n, int d, double damping, float* x, size_t m);

// Columns [begin, end) of the n rows of the row-major n x d matrix x, and back (SetColumns
// writes such a block into x). Requires begin <= end <= d.
std::vector<float> Columns(const float* x, size_t n, size_t d, size_t begin, size_t end);
void SetColumns(const std::vector<float>& block, size_t n, size_t d, size_t begin, size_t end, float* x);

// Subtracts the mean of the n rows of x from each row, in place.
void CenterRows(float* x, size_t n, int d);

enum class Similarity { kCosine, kInner };

// For each of the n rows of x, the mean similarity to the rows listed in `seeds` (a seed row
// leaves itself out: its leave-one-out score). Requires at least two seeds.
std::vector<double> ScoreAgainstSeeds(const float* x, size_t n, int d, const std::vector<size_t>& seeds,
                                      Similarity similarity);

// CUPID's performance influence of each of the n rows (Agia et al. 2025): with rows of loss
// gradients, preconditioned, upweighting row i moves the expected return by
// -grad J^T H^-1 g_i, and REINFORCE estimates grad J from the rollouts as the mean of
// (R_j - mean R) grad log pi(tau_j) = -(R_j - mean R) g_j. So the result is
// mean_j (R_j - mean R) <x_i, x_{rollouts[j]}>: positive where a demonstration raises the return,
// negative where it lowers it. Requires rollouts.size() == returns.size() >= 1; all returns equal
// give zeros.
std::vector<double> PerformanceInfluence(const float* x, size_t n, int d, const std::vector<size_t>& rollouts,
                                         const std::vector<double>& returns);

// The q-quantile (0 <= q <= 1, linear interpolation) of `v`. Requires v non-empty.
double Quantile(std::vector<double> v, double q);

// mean(seeds) - spread * sd(seeds) (the population sd): the cut a normal fit of the seeds' own
// scores puts `spread` deviations below their mean. Unlike the mixture it makes no assumption
// on the candidates' scores, whose other population may be far from Gaussian (a long tail of
// episodes the counterfactual moves a lot). Requires at least two seeds and spread >= 0.
double SeedNormalThreshold(const std::vector<double>& seeds, double spread);

// The score from which a candidate more likely belongs with the seeds than with the rest: two
// Gaussians fitted to all the scores by EM (the seeds held in the first, which starts at their
// mean and spread; the second starts at the candidates' median and spread), and the lowest score
// above the second's mean where the first's weighted density is at least the second's; a value
// above every score when no score is. Unlike a quantile of the seeds' own scores it does not hang on the lowest of a
// few seeds (docs/results/2026-12-18-triage-target-rule.md). With `posterior` p > 0.5 the first's
// weighted density must be at least p / (1 - p) times the second's: a stricter cut. Requires both lists non-empty and
// 0.5 <= posterior < 1.
double MixtureThreshold(const std::vector<double>& seed_scores, const std::vector<double>& candidate_scores,
                        double posterior = 0.5);

// What a row's score against a seed set of k rows would be if those rows were drawn at random
// from the pool: per row i, the mean and variance of its similarity to one pool row j (over all n
// rows, i itself included). The mean similarity to k rows drawn without replacement then has that
// mean and variance * (n - k) / (k (n - 1)). Costs n d^2 (or n^2 d when n < d) multiply-adds.
// Requires n >= 2. Thread safety: a pure function.
struct RandomSetNull {
  std::vector<double> mean, variance;  // n each
};
RandomSetNull RandomSetNullOf(const float* x, size_t n, int d, Similarity similarity);

// Each row's score as a z against `null` for a set of k rows: (score - mean) / sd, with the sd of
// the mean of k random rows (k - 1 for `member` rows, whose scores leave themselves out). A row
// whose similarities do not vary gets z 0. Requires k >= 2 and sizes matching `null`.
std::vector<double> StandardizedScores(const std::vector<double>& score, const RandomSetNull& null,
                                       const std::vector<bool>& member, size_t k);

// The Benjamini-Hochberg cut on one-sided normal p-values: the lowest of the z's of the largest
// set of rows whose p-values P(Z >= z) pass BH at false-discovery rate q (the r-th smallest p at
// most q r / m); a value above every z when none does. Requires z non-empty and 0 < q < 1.
double FdrThreshold(const std::vector<double>& z, double q);

// Spearman's rank correlation of a and b (average ranks for ties). Requires equal sizes >= 2.
double Spearman(const std::vector<double>& a, const std::vector<double>& b);

}  // namespace vlaf::triage

namespace vlaf {
template <>
struct EnumNames<triage::Similarity> {
  static constexpr const char* kWhat = "similarity";
  static constexpr std::array<std::pair<triage::Similarity, const char*>, 2> kTable{{
      {triage::Similarity::kCosine, "cosine"},
      {triage::Similarity::kInner, "inner"},
  }};
};
}  // namespace vlaf
