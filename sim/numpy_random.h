// numpy's legacy RandomState (MT19937), the draws gym-pusht's reset makes: randint and randn.
// Written here because the PushT reset distribution is defined by these exact draws, and
// reproducing a seeded gym-pusht episode needs the same numbers, not merely the same laws.
#pragma once

#include <cstdint>
#include <random>

namespace vlaf::sim {

class NumpyRandomState {
 public:
  // np.random.RandomState(seed) for an integer seed: MT19937's init_genrand(seed).
  explicit NumpyRandomState(uint32_t seed) : mt_(seed) {}

  // rs.randint(low, high): uniform in [low, high), drawn by masked rejection on 32-bit outputs
  // as numpy's legacy bounded-integer path does. Requires low < high, high - low <= 2^32.
  int64_t RandInt(int64_t low, int64_t high);

  // rs.randn(): the polar Box-Muller draw with the cached second value (legacy_gauss).
  double Randn();

  // rs.random_sample(): 53-bit uniform in [0, 1).
  double Uniform();

 private:
  std::mt19937 mt_;  // std::mt19937(seed) is MT19937 with init_genrand(seed), as numpy seeds
  bool has_gauss_ = false;
  double gauss_ = 0;
};

}  // namespace vlaf::sim
