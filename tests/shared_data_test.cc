// tests/shared_data.h: a test that needs ../shared/data skips without it, and fails under CI=true.
#include "tests/shared_data.h"

#include <gtest/gtest-spi.h>
#include <gtest/gtest.h>

#include <cstdlib>

namespace vlaf::test {
namespace {

TEST(SharedData, NamesTheFirstMissingFileAndReadsCi) {
  EXPECT_EQ(MissingSharedData({"/", "/no/such/sample", "/nor/this"}), "/no/such/sample");
  EXPECT_EQ(MissingSharedData({"/"}), "");
  const char* was = std::getenv("CI");
  const std::string saved = was ? was : "";
  setenv("CI", "true", 1);
  EXPECT_TRUE(InCi());
  setenv("CI", "1", 1);
  EXPECT_FALSE(InCi());
  unsetenv("CI");
  EXPECT_FALSE(InCi());
  // Under CI=true a missing sample fails the test, naming it.
  setenv("CI", "true", 1);
  EXPECT_FATAL_FAILURE(VLAF_NEED_SHARED_DATA("/no/such/sample"), "the shared sample is missing: /no/such/sample");
  unsetenv("CI");
  if (was) setenv("CI", saved.c_str(), 1);
}

}  // namespace
}  // namespace vlaf::test
