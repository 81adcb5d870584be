// Exact per-dimension statistics of actions and states.
#pragma once

#include <vector>

#include "store/manifest.h"

namespace vlaf::store {

// Appends one dimension's statistics over `values` to `stats` (every vector grows by one).
// Quantiles are exact: numpy.quantile's linear interpolation between the order statistics at
// q * (n - 1). Reorders `values`. An empty `values` appends count 0 and zeros.
void AppendDimStats(std::vector<float>& values, DimStats* stats);

}  // namespace vlaf::store
