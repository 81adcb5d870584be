// Rank statistics over scores: mid-ranks, the area under the ROC curve and the two-sample
// Kolmogorov-Smirnov test. Triage scores its seeds with the AUC; the robustness audit scores
// membership inference with it and compares loss distributions with the KS test.
#pragma once

#include <vector>

namespace vlaf {

// The 1-based rank of each value, ties given the mean of the ranks they span.
std::vector<double> MidRanks(const std::vector<double>& v);

// Area under the ROC curve of `score` for the binary `label` (ties count half): the chance that
// a positive scores above a negative. 0.5 when one class is empty. Requires equal sizes.
double RocAuc(const std::vector<double>& score, const std::vector<bool>& label);

struct KsTest {
  double statistic = 0;  // sup |F_a - F_b| of the two empirical distributions
  double p_value = 1;    // asymptotic two-sided p-value (Stephens' small-sample correction)
};
// The two-sample Kolmogorov-Smirnov test of `a` against `b`. Requires both non-empty.
KsTest KolmogorovSmirnov(std::vector<double> a, std::vector<double> b);

}  // namespace vlaf
