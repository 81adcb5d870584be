#include "triage/influence_scores.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <numeric>

#include "util/error.h"
#include "util/rank_statistics.h"

namespace vlaf::triage {

using RowMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

std::vector<float> GroupMeans(const float* x, size_t n, int d, const std::vector<size_t>& group, size_t groups) {
  if (group.size() != n) Fail("triage: {} group labels for {} rows", group.size(), n);
  std::vector<double> sum(groups * static_cast<size_t>(d), 0.0);
  std::vector<size_t> count(groups, 0);
  for (size_t i = 0; i < n; ++i) {
    if (group[i] >= groups) Fail("triage: row {} belongs to group {} of {}", i, group[i], groups);
    ++count[group[i]];
    for (int j = 0; j < d; ++j) sum[group[i] * d + j] += x[i * d + j];
  }
  std::vector<float> out(sum.size());
  for (size_t g = 0; g < groups; ++g) {
    for (int j = 0; j < d; ++j) out[g * d + j] = count[g] ? static_cast<float>(sum[g * d + j] / count[g]) : 0.0f;
  }
  return out;
}

std::vector<double> SecondMoment(const float* train, size_t n, int d) {
  std::vector<double> out(static_cast<size_t>(d) * static_cast<size_t>(d), 0.0);
  if (n == 0) return out;
  const Eigen::Map<const RowMatrix> t(train, static_cast<Eigen::Index>(n), d);
  Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(out.data(), d, d) =
      t.cast<double>().transpose() * t.cast<double>();
  return out;
}

void Precondition(const float* train, size_t n, int d, double damping, float* x, size_t m) {
  PreconditionWithMoment(SecondMoment(train, n, d), n, d, damping, x, m);
}

void PreconditionWithMoment(const std::vector<double>& moment, size_t n, int d, double damping, float* x, size_t m) {
  if (damping <= 0 || n == 0) Fail("triage: the preconditioner needs damping > 0 and training rows");
  if (moment.size() != static_cast<size_t>(d) * static_cast<size_t>(d)) {
    Fail("triage: a second moment of {} values for {} features", moment.size(), d);
  }
  Eigen::MatrixXd f =
      Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(moment.data(), d, d) /
      static_cast<double>(n);
  const double lambda = damping * f.trace() / d;
  f.diagonal().array() += std::max(lambda, 1e-12);
  const Eigen::LLT<Eigen::MatrixXd> llt(f);
  if (llt.info() != Eigen::Success) Fail("triage: the damped Gauss-Newton matrix is not positive definite");
  // With F + lambda I = L L^T, rows a -> L^-1 a make plain inner products the preconditioned ones.
  Eigen::Map<RowMatrix> y(x, static_cast<Eigen::Index>(m), d);
  const Eigen::MatrixXd w = llt.matrixL().solve(y.cast<double>().transpose());
  y = w.transpose().cast<float>();
}

std::vector<float> Columns(const float* x, size_t n, size_t d, size_t begin, size_t end) {
  std::vector<float> out(n * (end - begin));
  for (size_t i = 0; i < n; ++i) std::copy(x + i * d + begin, x + i * d + end, out.data() + i * (end - begin));
  return out;
}
void SetColumns(const std::vector<float>& block, size_t n, size_t d, size_t begin, size_t end, float* x) {
  const size_t w = end - begin;
  for (size_t i = 0; i < n; ++i) std::copy(block.data() + i * w, block.data() + (i + 1) * w, x + i * d + begin);
}

void CenterRows(float* x, size_t n, int d) {
  if (n == 0) return;
  Eigen::Map<RowMatrix> m(x, static_cast<Eigen::Index>(n), d);
  const Eigen::RowVectorXd mean = m.cast<double>().colwise().mean();
  m.rowwise() -= mean.cast<float>();
}

std::vector<double> ScoreAgainstSeeds(const float* x, size_t n, int d, const std::vector<size_t>& seeds,
                                      Similarity similarity) {
  if (seeds.size() < 2) Fail("triage: need at least two seed episodes, got {}", seeds.size());
  Eigen::MatrixXd rows = Eigen::Map<const RowMatrix>(x, static_cast<Eigen::Index>(n), d).cast<double>();
  if (similarity == Similarity::kCosine) {
    for (Eigen::Index i = 0; i < rows.rows(); ++i) {
      const double norm = rows.row(i).norm();
      if (norm > 0) rows.row(i) /= norm;
    }
  }
  // The mean similarity to the seeds is the inner product with their sum, divided by their count.
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(d);
  std::vector<bool> is_seed(n, false);
  for (size_t s : seeds) {
    if (s >= n) Fail("triage: seed row {} of {}", s, n);
    if (is_seed[s]) Fail("triage: seed row {} listed twice", s);
    is_seed[s] = true;
    sum += rows.row(static_cast<Eigen::Index>(s)).transpose();
  }
  std::vector<double> out(n);
  const double k = static_cast<double>(seeds.size());
  for (size_t i = 0; i < n; ++i) {
    const auto r = rows.row(static_cast<Eigen::Index>(i));
    const double dot = r.dot(sum);
    out[i] = is_seed[i] ? (dot - r.squaredNorm()) / (k - 1) : dot / k;
  }
  return out;
}

RandomSetNull RandomSetNullOf(const float* x, size_t n, int d, Similarity similarity) {
  if (n < 2) Fail("triage: a random-set null needs at least two rows, got {}", n);
  Eigen::MatrixXd rows = Eigen::Map<const RowMatrix>(x, static_cast<Eigen::Index>(n), d).cast<double>();
  if (similarity == Similarity::kCosine) {
    for (Eigen::Index i = 0; i < rows.rows(); ++i) {
      const double norm = rows.row(i).norm();
      if (norm > 0) rows.row(i) /= norm;
    }
  }
  const double count = static_cast<double>(n);
  const Eigen::VectorXd mean = rows * (rows.colwise().sum().transpose() / count);
  Eigen::VectorXd second(static_cast<Eigen::Index>(n));
  if (static_cast<size_t>(d) <= n) {
    // The mean squared similarity of row i is x_i^T (X^T X / n) x_i.
    const Eigen::MatrixXd moment = rows.transpose() * rows / count;
    second = ((rows * moment).cwiseProduct(rows)).rowwise().sum();
  } else {
    second = (rows * rows.transpose()).array().square().rowwise().sum() / count;
  }
  RandomSetNull null;
  null.mean.assign(mean.data(), mean.data() + n);
  null.variance.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const auto r = static_cast<Eigen::Index>(i);
    null.variance[i] = std::max(0.0, second[r] - mean[r] * mean[r]);
  }
  return null;
}

std::vector<double> StandardizedScores(const std::vector<double>& score, const RandomSetNull& null,
                                       const std::vector<bool>& member, size_t k) {
  const size_t n = score.size();
  if (k < 2) Fail("triage: standardising needs a set of at least two rows, got {}", k);
  if (null.mean.size() != n || null.variance.size() != n || member.size() != n) {
    Fail("triage: {} scores against a null of {} rows", n, null.mean.size());
  }
  std::vector<double> z(n);
  for (size_t i = 0; i < n; ++i) {
    const double size = static_cast<double>(member[i] ? k - 1 : k);
    const double var = null.variance[i] * (static_cast<double>(n) - size) / (size * (static_cast<double>(n) - 1));
    z[i] = var > 0 ? (score[i] - null.mean[i]) / std::sqrt(var) : 0.0;
  }
  return z;
}

double FdrThreshold(const std::vector<double>& z, double q) {
  if (z.empty()) Fail("triage: an FDR cut of nothing");
  if (!(q > 0 && q < 1)) Fail("triage: fdr must be in (0, 1), got {}", q);
  std::vector<double> sorted = z;
  std::sort(sorted.begin(), sorted.end(), std::greater<>());  // the smallest p-values first
  const double m = static_cast<double>(sorted.size());
  double cut = std::nextafter(sorted.front(), std::numeric_limits<double>::infinity());
  for (size_t r = 0; r < sorted.size(); ++r) {
    const double p = 0.5 * std::erfc(sorted[r] / std::sqrt(2.0));
    if (p <= q * static_cast<double>(r + 1) / m) cut = sorted[r];
  }
  return cut;
}

std::vector<double> PerformanceInfluence(const float* x, size_t n, int d, const std::vector<size_t>& rollouts,
                                         const std::vector<double>& returns) {
  if (rollouts.empty() || rollouts.size() != returns.size()) {
    Fail("performance influence: {} rollouts with {} returns", rollouts.size(), returns.size());
  }
  double mean = 0;
  for (double r : returns) mean += r / static_cast<double>(returns.size());
  // The return-weighted rollout direction first: one pass over the pool instead of one per rollout.
  std::vector<double> direction(static_cast<size_t>(d), 0.0);
  for (size_t j = 0; j < rollouts.size(); ++j) {
    const double w = (returns[j] - mean) / static_cast<double>(rollouts.size());
    const float* r = x + rollouts[j] * static_cast<size_t>(d);
    for (int k = 0; k < d; ++k) direction[static_cast<size_t>(k)] += w * r[k];
  }
  std::vector<double> out(n, 0.0);
  for (size_t i = 0; i < n; ++i) {
    const float* row = x + i * static_cast<size_t>(d);
    double dot = 0;
    for (int k = 0; k < d; ++k) dot += direction[static_cast<size_t>(k)] * row[k];
    out[i] = dot;
  }
  return out;
}

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) Fail("triage: quantile of nothing");
  std::sort(v.begin(), v.end());
  const double pos = std::clamp(q, 0.0, 1.0) * static_cast<double>(v.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(pos));
  const size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (pos - static_cast<double>(lo)) * (v[hi] - v[lo]);
}

double SeedNormalThreshold(const std::vector<double>& seeds, double spread) {
  if (seeds.size() < 2) Fail("triage: a normal fit needs at least two seed scores, got {}", seeds.size());
  if (!(spread >= 0)) Fail("triage: spread must be 0 or more, got {}", spread);
  double mean = 0, var = 0;
  for (double s : seeds) mean += s;
  mean /= static_cast<double>(seeds.size());
  for (double s : seeds) var += (s - mean) * (s - mean);
  return mean - spread * std::sqrt(var / static_cast<double>(seeds.size()));
}

double MixtureThreshold(const std::vector<double>& seeds, const std::vector<double>& candidates, double posterior) {
  if (seeds.empty() || candidates.empty()) Fail("triage: a mixture needs seed and candidate scores");
  if (!(posterior >= 0.5 && posterior < 1)) Fail("triage: posterior must be in [0.5, 1), got {}", posterior);
  std::vector<double> x = seeds;
  x.insert(x.end(), candidates.begin(), candidates.end());
  const size_t n = x.size(), k = seeds.size();
  auto moments = [](const std::vector<double>& v, const std::vector<double>& w, double* mean, double* sd) {
    double sw = 0, sx = 0, sxx = 0;
    for (size_t i = 0; i < v.size(); ++i) {
      sw += w[i];
      sx += w[i] * v[i];
    }
    *mean = sx / std::max(sw, 1e-300);
    for (size_t i = 0; i < v.size(); ++i) sxx += w[i] * (v[i] - *mean) * (v[i] - *mean);
    *sd = std::sqrt(sxx / std::max(sw, 1e-300)) + 1e-6;  // a floor, so a tight component stays a density
  };
  double m1, s1, m0, s0;
  moments(seeds, std::vector<double>(k, 1.0), &m1, &s1);
  moments(candidates, std::vector<double>(candidates.size(), 1.0), &m0, &s0);
  m0 = Quantile(candidates, 0.5);
  double pi = std::min(0.5, 2.0 * static_cast<double>(k) / static_cast<double>(n));
  auto weighted = [](double v, double p, double m, double sd) {
    const double z = (v - m) / sd;
    return p * std::exp(-0.5 * z * z) / sd;
  };
  std::vector<double> r(n), q(n);
  for (int iter = 0; iter < 100; ++iter) {
    for (size_t i = 0; i < n; ++i) {
      const double a = weighted(x[i], pi, m1, s1), b = weighted(x[i], 1 - pi, m0, s0);
      r[i] = i < k ? 1.0 : a / (a + b + 1e-300);
      q[i] = 1.0 - r[i];
    }
    pi = std::accumulate(r.begin(), r.end(), 0.0) / static_cast<double>(n);
    moments(x, r, &m1, &s1);
    moments(x, q, &m0, &s0);
  }
  // Above every score when none qualifies: nothing joins, and the threshold stays a number.
  double threshold = std::nextafter(*std::max_element(x.begin(), x.end()), INFINITY);
  for (double v : x) {
    if (v > m0 && v < threshold &&
        (1 - posterior) * weighted(v, pi, m1, s1) >= posterior * weighted(v, 1 - pi, m0, s0)) {
      threshold = v;
    }
  }
  return threshold;
}

double Spearman(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() != b.size() || a.size() < 2) Fail("triage: Spearman needs two equal-length samples of 2 or more");
  const std::vector<double> x = MidRanks(a), y = MidRanks(b);
  const Eigen::Map<const Eigen::VectorXd> rx(x.data(), static_cast<Eigen::Index>(x.size()));
  const Eigen::Map<const Eigen::VectorXd> ry(y.data(), static_cast<Eigen::Index>(y.size()));
  const Eigen::VectorXd cx = rx.array() - rx.mean(), cy = ry.array() - ry.mean();
  const double den = cx.norm() * cy.norm();
  return den > 0 ? cx.dot(cy) / den : 0.0;
}

}  // namespace vlaf::triage
