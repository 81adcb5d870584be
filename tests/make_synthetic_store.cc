// Test helper: writes the synthetic two-dataset store of tests/synthetic_store.h to argv[1].
#include <cstdio>
#include <string>

#include "tests/synthetic_store.h"

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: make_synthetic_store DIR [EPISODES]\n");
    return 2;
  }
  size_t n = argc > 2 ? std::stoul(argv[2]) : 30;
  vlaf::testing::WriteSyntheticStore(argv[1], n);
  return 0;
}
