#include "sim/numpy_random.h"

#include <cmath>

namespace vlaf::sim {

int64_t NumpyRandomState::RandInt(int64_t low, int64_t high) {
  const uint64_t range = static_cast<uint64_t>(high - low - 1);
  if (range == 0) return low;
  uint64_t mask = range;
  for (int s = 1; s < 64; s <<= 1) mask |= mask >> s;
  uint64_t v;
  do {
    v = static_cast<uint32_t>(mt_()) & mask;
  } while (v > range);
  return low + static_cast<int64_t>(v);
}

double NumpyRandomState::Uniform() {
  const uint32_t a = static_cast<uint32_t>(mt_()) >> 5, b = static_cast<uint32_t>(mt_()) >> 6;
  return (a * 67108864.0 + b) / 9007199254740992.0;
}

double NumpyRandomState::Randn() {
  if (has_gauss_) {
    has_gauss_ = false;
    return gauss_;
  }
  double x1, x2, r2;
  do {
    x1 = 2.0 * Uniform() - 1.0;
    x2 = 2.0 * Uniform() - 1.0;
    r2 = x1 * x1 + x2 * x2;
  } while (r2 >= 1.0 || r2 == 0.0);
  const double f = std::sqrt(-2.0 * std::log(r2) / r2);
  gauss_ = f * x1;
  has_gauss_ = true;
  return f * x2;
}

}  // namespace vlaf::sim
