#include "util/malloc_tuning.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace vlaf {
namespace {

#if defined(__GLIBC__)
TEST(MallocTuning, BlocksUpToTheThresholdComeFromTheHeap) {
  ASSERT_TRUE(TuneMallocForTensors());
  // A 20 MiB block, far above glibc's starting 128 KiB threshold: mmapped by default, from the
  // heap once tuned (hblkhd counts the bytes held in mmapped blocks).
  const size_t mapped_before = mallinfo2().hblkhd;
  void* p = std::malloc(20u << 20);
  ASSERT_NE(p, nullptr);
  std::memset(p, 1, 20u << 20);
  EXPECT_EQ(mallinfo2().hblkhd, mapped_before);
  std::free(p);
  // Above the fixed threshold it is mmapped again.
  void* q = std::malloc(40u << 20);
  ASSERT_NE(q, nullptr);
  EXPECT_GE(mallinfo2().hblkhd, mapped_before + (40u << 20));
  std::free(q);
}
#endif

TEST(MallocTuning, TheChildProcessSettingNamesTheSameThresholds) {
  EXPECT_EQ(MallocTunablesAssignment(),
            "GLIBC_TUNABLES=glibc.malloc.mmap_threshold=33554432:glibc.malloc.trim_threshold=268435456");
  // The setting tests/CMakeLists.txt gives the Python tests.
  EXPECT_EQ(MallocTunablesAssignment(), VLAF_MALLOC_TUNABLES);
}

}  // namespace
}  // namespace vlaf
