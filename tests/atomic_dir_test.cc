#include "util/atomic_dir.h"

#include <gtest/gtest.h>

#include <fstream>

#include "tests/synthetic_store.h"

namespace vlaf {
namespace {

namespace fs = std::filesystem;

void Touch(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

std::string Read(const fs::path& p) {
  std::ifstream in(p);
  std::string s;
  std::getline(in, s);
  return s;
}

// A pid that no process has: the highest pid the kernel would hand out, plus one.
constexpr int kDeadPid = 4194304 + 1;

TEST(AtomicDir, CommitReplacesPreviousOutput) {
  testing::TempDir tmp;
  fs::path out = tmp.path() / "out";
  fs::create_directory(out);
  Touch(out / "a", "old");
  {
    AtomicDir d(out);
    Touch(d.path() / "a", "new");
    EXPECT_EQ(Read(out / "a"), "old");
    d.Commit();
  }
  EXPECT_EQ(Read(out / "a"), "new");
  EXPECT_EQ(std::distance(fs::directory_iterator(tmp.path()), fs::directory_iterator()), 1);
}

TEST(AtomicDir, RestoresPreviousOutputLeftAsideByAKilledCommit) {
  testing::TempDir tmp;
  fs::path out = tmp.path() / "out";
  fs::path aside = tmp.path() / ("out.old-" + std::to_string(kDeadPid));
  fs::create_directory(aside);
  Touch(aside / "a", "previous");
  fs::create_directory(tmp.path() / ("out.tmp-" + std::to_string(kDeadPid)));
  {
    AtomicDir d(out);
    EXPECT_EQ(Read(out / "a"), "previous");
    EXPECT_FALSE(fs::exists(aside));
    EXPECT_FALSE(fs::exists(tmp.path() / ("out.tmp-" + std::to_string(kDeadPid))));
  }
  EXPECT_EQ(Read(out / "a"), "previous");
}

TEST(AtomicDir, LeavesOtherLiveWritersAndUnrelatedFilesAlone) {
  testing::TempDir tmp;
  fs::path live = tmp.path() / "out.tmp-1";  // pid 1 is always alive
  fs::create_directory(live);
  fs::create_directory(tmp.path() / "out.tmp-notapid");
  fs::create_directories(tmp.path() / "other.tmp-" / "x");
  AtomicDir d(tmp.path() / "out");
  EXPECT_TRUE(fs::exists(live));
  EXPECT_TRUE(fs::exists(tmp.path() / "out.tmp-notapid"));
}

}  // namespace
}  // namespace vlaf
