// Tests that read ../shared/data, the real samples the project does not ship: with the files there
// they run; without them they skip, saying which file is missing, except under CI=true, where CI
// lays shared/ beside the clone and a missing sample means a broken run, not a pass.
#pragma once

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <initializer_list>
#include <string>

namespace vlaf::test {

inline bool InCi() {
  const char* ci = std::getenv("CI");
  return ci != nullptr && std::string(ci) == "true";
}

// The first of `paths` that does not exist, or "" when all do.
inline std::string MissingSharedData(std::initializer_list<std::filesystem::path> paths) {
  for (const std::filesystem::path& p : paths) {
    if (!std::filesystem::exists(p)) return p.string();
  }
  return "";
}

}  // namespace vlaf::test

// In a test body: returns from it, skipped (or failed under CI=true), unless every path exists.
#define VLAF_NEED_SHARED_DATA(...)                                                                        \
  do {                                                                                                    \
    const std::string vlaf_missing_ = ::vlaf::test::MissingSharedData({__VA_ARGS__});                     \
    if (!vlaf_missing_.empty()) {                                                                         \
      if (::vlaf::test::InCi()) FAIL() << "CI=true, and the shared sample is missing: " << vlaf_missing_; \
      GTEST_SKIP() << "no " << vlaf_missing_ << " (../shared/data); under CI=true this fails";            \
    }                                                                                                     \
  } while (0)
