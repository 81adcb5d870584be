#include "store/stats.h"

#include <algorithm>
#include <cmath>

namespace vlaf::store {
namespace {

// Requires values non-empty. Selection, not a full sort: O(n) per quantile.
double Quantile(std::vector<float>& values, double q) {
  double pos = q * static_cast<double>(values.size() - 1);
  size_t lo = static_cast<size_t>(std::floor(pos));
  double frac = pos - static_cast<double>(lo);
  std::nth_element(values.begin(), values.begin() + lo, values.end());
  double a = values[lo];
  if (frac == 0.0 || lo + 1 >= values.size()) return a;
  // After nth_element everything past lo is >= values[lo]; the next order statistic is their min.
  double b = *std::min_element(values.begin() + lo + 1, values.end());
  return a + frac * (b - a);
}

}  // namespace

void AppendDimStats(std::vector<float>& values, DimStats* s) {
  s->count.push_back(values.size());
  if (values.empty()) {
    for (auto* v : {&s->min, &s->max, &s->mean, &s->std, &s->q01, &s->q99}) v->push_back(0.0);
    return;
  }
  auto [mn, mx] = std::minmax_element(values.begin(), values.end());
  s->min.push_back(*mn);
  s->max.push_back(*mx);
  // Two passes in double: the one-pass formula loses digits when |mean| >> std.
  double sum = 0;
  for (float v : values) sum += v;
  double mean = sum / static_cast<double>(values.size());
  double sq = 0;
  for (float v : values) sq += (v - mean) * (v - mean);
  s->mean.push_back(mean);
  s->std.push_back(std::sqrt(sq / static_cast<double>(values.size())));
  s->q01.push_back(Quantile(values, 0.01));
  s->q99.push_back(Quantile(values, 0.99));
}

}  // namespace vlaf::store
