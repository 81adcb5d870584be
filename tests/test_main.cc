// The tests' main: GoogleTest's, with the malloc thresholds vlaf's own main sets
// (util/malloc_tuning.h), so the tests run the LibTorch code as vlaf runs it, and as fast.
#include <gtest/gtest.h>

#include "util/malloc_tuning.h"

int main(int argc, char** argv) {
  vlaf::TuneMallocForTensors();
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
