#include "ingest/parquet_reader.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "tests/synthetic_store.h"
#include "util/error.h"

namespace vlaf {
namespace {

namespace fs = std::filesystem;
using ingest::parquet::Column;
using ingest::parquet::ParquetFile;

const fs::path kSource = VLAF_SOURCE_DIR;
const fs::path kPusht = kSource / "data/pusht_sample";
const fs::path kPushtData = kPusht / "data/chunk-000/file-000.parquet";

TEST(Parquet, ReadsTheRealPushtDataFile) {
  ParquetFile f(kPushtData);
  EXPECT_EQ(f.num_rows(), 25650);
  EXPECT_EQ(f.num_row_groups(), 26u);
  EXPECT_EQ(f.fields(),
            (std::vector<std::string>{"observation.state", "action", "episode_index", "frame_index", "timestamp",
                                      "next.reward", "next.done", "next.success", "index", "task_index"}));
  ASSERT_NE(f.metadata("huggingface"), nullptr);
  const auto* action = f.Find("action");
  ASSERT_NE(action, nullptr);
  EXPECT_EQ(action->max_rep, 1);
  EXPECT_EQ(action->max_def, 3);
  Column a = f.Read(*action);
  ASSERT_EQ(a.rows(), 25650u);
  ASSERT_EQ(a.reals.size(), 2u * 25650u);
  // meta/stats.json, written by lerobot from the same data.
  std::ifstream in(kPusht / "meta/stats.json");
  auto stats = nlohmann::json::parse(in);
  for (int d = 0; d < 2; ++d) {
    double sum = 0, sq = 0;
    for (size_t r = 0; r < a.rows(); ++r) {
      ASSERT_EQ(a.row_size(r), 2u);
      sum += a.reals[a.offsets[r] + d];
    }
    double mean = sum / a.rows();
    for (size_t r = 0; r < a.rows(); ++r) sq += std::pow(a.reals[a.offsets[r] + d] - mean, 2);
    EXPECT_NEAR(mean, stats["action"]["mean"][d].get<double>(), 1e-4);
    EXPECT_NEAR(std::sqrt(sq / a.rows()), stats["action"]["std"][d].get<double>(), 1e-4);
  }
  Column idx = f.Read(*f.Find("index"));
  for (size_t r = 0; r < idx.rows(); ++r) ASSERT_EQ(idx.ints[r], static_cast<int64_t>(r));
  Column done = f.Read(*f.Find("next.done"));
  int64_t n_done = 0;
  for (int64_t v : done.ints) n_done += v;
  EXPECT_EQ(n_done, 412);  // the last two frames of each of 206 episodes
  Column ts = f.Read(*f.Find("timestamp"));
  Column fi = f.Read(*f.Find("frame_index"));
  for (size_t r = 0; r < ts.rows(); r += 97) EXPECT_FLOAT_EQ(ts.reals[r], fi.ints[r] / 10.0f);
}

TEST(Parquet, ReadsTheRealEpisodesAndTasksTables) {
  ParquetFile eps(kPusht / "meta/episodes/chunk-000/file-000.parquet");
  EXPECT_EQ(eps.num_rows(), 206);
  Column from = eps.Read(*eps.Find("dataset_from_index"));
  Column to = eps.Read(*eps.Find("dataset_to_index"));
  Column len = eps.Read(*eps.Find("length"));
  int64_t total = 0;
  for (size_t r = 0; r < 206; ++r) {
    EXPECT_EQ(to.ints[r] - from.ints[r], len.ints[r]);
    total += len.ints[r];
  }
  EXPECT_EQ(total, 25650);
  Column tasks = eps.Read(*eps.Find("tasks"));
  EXPECT_EQ(tasks.bytes[0], "Push the T-shaped block onto the T-shaped target.");
  EXPECT_TRUE(tasks.leaf->utf8);
  ParquetFile t(kPusht / "meta/tasks.parquet");
  EXPECT_EQ(t.Read(*t.Find("__index_level_0__")).bytes,
            std::vector<std::string>{"Push the T-shaped block onto the T-shaped target."});
}

std::string ReadFile(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::string ErrorOf(const fs::path& p) {
  try {
    ParquetFile f(p);
    for (const auto& leaf : f.leaves()) f.Read(leaf);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(Parquet, BadMagicFooterAndTruncationNameTheFile) {
  testing::TempDir tmp;
  std::string good = ReadFile(kPushtData);
  auto write = [&](const std::string& name, const std::string& bytes) {
    fs::path p = tmp.path() / name;
    std::ofstream(p, std::ios::binary) << bytes;
    return p;
  };
  fs::path magic = write("magic.parquet", "XXXX" + good.substr(4));
  EXPECT_NE(ErrorOf(magic).find(magic.string() + ": bad magic at start"), std::string::npos);
  fs::path cut = write("cut.parquet", good.substr(0, good.size() - 100));
  EXPECT_NE(ErrorOf(cut).find("bad magic at end"), std::string::npos);
  std::string bad_footer = good;
  for (size_t k = 5; k <= 8; ++k) bad_footer[bad_footer.size() - k] = '\x7f';
  EXPECT_NE(ErrorOf(write("len.parquet", bad_footer)).find("footer length"), std::string::npos);
  std::string garbled = good;
  uint32_t footer_len;
  std::memcpy(&footer_len, good.data() + good.size() - 8, 4);
  for (size_t i = good.size() - 8 - footer_len; i < good.size() - 8; i += 3) garbled[i] = '\x13';
  EXPECT_NE(ErrorOf(write("garbled.parquet", garbled)), "");
  fs::path tiny = write("tiny.parquet", "PAR1");
  EXPECT_NE(ErrorOf(tiny).find("too small"), std::string::npos);
  // A flipped byte in a data page: a decode error naming column, row group and page, or (when
  // the byte is a value) a successful read, never a crash.
  std::string page = good;
  page[200] ^= 0x5a;
  ErrorOf(write("page.parquet", page));
}

TEST(Parquet, FuzzedFilesNeverCrash) {
  testing::TempDir tmp;
  const std::string good = ReadFile(kPusht / "meta/episodes/chunk-000/file-000.parquet");
  std::mt19937_64 rng(9);
  int errors = 0;
  for (int iter = 0; iter < 150; ++iter) {
    std::string bad = good;
    int flips = 1 + static_cast<int>(rng() % 16);
    for (int k = 0; k < flips; ++k) {
      // Aim half of the damage at the footer, where the structure lives.
      size_t at = rng() % 2 ? rng() % bad.size() : bad.size() - 1 - rng() % 4000;
      bad[at] ^= static_cast<char>(1 + rng() % 255);
    }
    fs::path p = tmp.path() / "f.parquet";
    std::ofstream(p, std::ios::binary | std::ios::trunc) << bad;
    errors += !ErrorOf(p).empty();
  }
  EXPECT_GT(errors, 10);
}

}  // namespace
}  // namespace vlaf
