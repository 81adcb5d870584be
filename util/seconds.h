// Wall-clock seconds on the monotonic clock, for the cost figures the stages report.
#pragma once

#include <chrono>

namespace vlaf {

// Seconds from `since` to now.
inline double SecondsSince(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

}  // namespace vlaf
