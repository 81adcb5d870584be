// The KS p-value is written here because Debian 12's Boost (1.74) predates Boost.Math's
// kolmogorov_smirnov distribution (1.75) and no other packaged library has it for C++.
#include "util/rank_statistics.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "util/error.h"

namespace vlaf {

std::vector<double> MidRanks(const std::vector<double>& v) {
  std::vector<size_t> order(v.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return v[a] < v[b]; });
  std::vector<double> rank(v.size());
  for (size_t i = 0; i < order.size();) {
    size_t j = i;
    while (j < order.size() && v[order[j]] == v[order[i]]) ++j;
    for (size_t k = i; k < j; ++k) rank[order[k]] = static_cast<double>(i + j - 1) / 2 + 1;
    i = j;
  }
  return rank;
}

double RocAuc(const std::vector<double>& score, const std::vector<bool>& label) {
  if (score.size() != label.size()) Fail("ROC AUC: {} scores for {} labels", score.size(), label.size());
  // Mann-Whitney U from mid-ranks.
  const std::vector<double> rank = MidRanks(score);
  double rank_sum = 0, positives = 0;
  for (size_t i = 0; i < score.size(); ++i) {
    if (label[i]) rank_sum += rank[i], positives += 1;
  }
  const double negatives = static_cast<double>(score.size()) - positives;
  if (positives == 0 || negatives == 0) return 0.5;
  return (rank_sum - positives * (positives + 1) / 2) / (positives * negatives);
}

namespace {

// Q_KS(λ) = 2 Σ_{k≥1} (-1)^{k-1} exp(-2 k² λ²), the Kolmogorov distribution's upper tail.
double KolmogorovTail(double lambda) {
  if (lambda < 1e-3) return 1;
  double sum = 0;
  for (int k = 1; k <= 100; ++k) {
    const double term = std::exp(-2.0 * k * k * lambda * lambda);
    sum += (k % 2 ? 1 : -1) * term;
    if (term < 1e-12) break;
  }
  return std::clamp(2 * sum, 0.0, 1.0);
}

}  // namespace

KsTest KolmogorovSmirnov(std::vector<double> a, std::vector<double> b) {
  if (a.empty() || b.empty()) Fail("KS test: a sample is empty ({} and {} values)", a.size(), b.size());
  std::sort(a.begin(), a.end());
  std::sort(b.begin(), b.end());
  const double na = static_cast<double>(a.size()), nb = static_cast<double>(b.size());
  size_t i = 0, j = 0;
  double d = 0;
  while (i < a.size() && j < b.size()) {
    const double x = std::min(a[i], b[j]);
    while (i < a.size() && a[i] == x) ++i;
    while (j < b.size() && b[j] == x) ++j;
    d = std::max(d, std::abs(static_cast<double>(i) / na - static_cast<double>(j) / nb));
  }
  const double ne = std::sqrt(na * nb / (na + nb));
  return {d, KolmogorovTail((ne + 0.12 + 0.11 / ne) * d)};
}

}  // namespace vlaf
