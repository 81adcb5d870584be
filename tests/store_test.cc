#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <fstream>

#include <nlohmann/json.hpp>

#include "store/stats.h"
#include "store/store.h"
#include "tests/synthetic_store.h"
#include "util/error.h"
#include "util/hash.h"

namespace vlaf {
namespace {

namespace fs = std::filesystem;
using testing::SyntheticStore;
using testing::TempDir;

void ExpectEpisodeEqual(const store::Store& s, uint64_t id, const store::EpisodeData& want, uint32_t want_dataset,
                        uint64_t want_first) {
  SCOPED_TRACE("episode " + std::to_string(id));
  const store::EpisodeRecord& rec = s.episode(id);
  const store::DatasetSpec& spec = s.manifest().datasets[want_dataset].spec;
  EXPECT_EQ(rec.id, id);
  EXPECT_EQ(rec.dataset, want_dataset);
  EXPECT_EQ(s.str(rec.source_file), want.source_file);
  EXPECT_EQ(rec.source_record, want.source_record);
  EXPECT_EQ(s.str(rec.instruction), want.instructions[0]);
  EXPECT_EQ(s.str(rec.task), want.task);
  EXPECT_EQ(rec.first_frame, want_first);
  EXPECT_EQ(s.episode_metadata(id), want.metadata);
  ASSERT_EQ(rec.length, want.num_steps());
  Hasher64 h;
  h.Update(want.actions.data(), want.actions.size() * sizeof(float));
  for (const auto& img : want.images) h.Update(img.data(), img.size());
  EXPECT_EQ(rec.content_hash, h.digest());

  const size_t a = spec.action_names.size(), st = spec.state_names.size();
  const size_t c = spec.cameras.size();
  for (size_t t = 0; t < want.num_steps(); ++t) {
    store::FrameView f = s.frame(rec.first_frame + t);
    EXPECT_EQ(f.episode(), id);
    EXPECT_EQ(f.step(), t);
    EXPECT_EQ(s.str(f.instruction()), want.instructions[t]);
    EXPECT_EQ(f.flags(), want.flags[t]);
    EXPECT_EQ(f.reward(), want.rewards[t]);
    for (int i = 0; i < s.action_dim(); ++i) {
      EXPECT_EQ(f.action()[i], static_cast<size_t>(i) < a ? want.actions[t * a + i] : 0.0f);
    }
    for (int i = 0; i < s.state_dim(); ++i) {
      EXPECT_EQ(f.state()[i], static_cast<size_t>(i) < st ? want.states[t * st + i] : 0.0f);
    }
    for (int sc = 0; sc < s.num_cameras(); ++sc) {
      const std::string& name = s.manifest().schema.cameras[sc].name;
      std::string expected;
      for (size_t k = 0; k < c; ++k) {
        if (spec.cameras[k].name == name) expected = want.images[t * c + k];
      }
      auto img = s.image(rec.first_frame + t, sc);
      EXPECT_EQ(std::string(reinterpret_cast<const char*>(img.data()), img.size()), expected);
    }
  }
}

TEST(Store, RoundTripEveryField) {
  TempDir tmp;
  fs::path dir = tmp.path() / "store";
  SyntheticStore written = testing::WriteSyntheticStore(dir, 40);
  auto s = store::Store::Open(dir);
  ASSERT_EQ(s->num_episodes(), 40u);
  EXPECT_EQ(s->action_dim(), 7);
  EXPECT_EQ(s->state_dim(), 4);
  ASSERT_EQ(s->num_cameras(), 2);
  EXPECT_EQ(s->manifest().schema.cameras[0].name, "image_0");
  EXPECT_EQ(s->manifest().schema.cameras[1].codec, "png");
  EXPECT_EQ(s->manifest().schema.state_names[3], "pw");
  ASSERT_EQ(s->manifest().datasets.size(), 2u);
  EXPECT_EQ(s->manifest().datasets[1].spec.fps, 10);
  uint64_t frame = 0, frames_b = 0;
  for (uint64_t i = 0; i < written.episodes.size(); ++i) {
    ExpectEpisodeEqual(*s, i, written.episodes[i], written.dataset_of[i], frame);
    frame += written.episodes[i].num_steps();
    if (written.dataset_of[i] == 1) frames_b += written.episodes[i].num_steps();
  }
  EXPECT_EQ(s->num_frames(), frame);
  EXPECT_EQ(s->manifest().datasets[1].frames, frames_b);
  EXPECT_EQ(s->str(0), "");

  std::vector<float> batch(3 * 7);
  s->CopyActions(2, 3, batch.data());
  for (int k = 0; k < 3; ++k) {
    for (int i = 0; i < 7; ++i) EXPECT_EQ(batch[k * 7 + i], s->frame(2 + k).action()[i]);
  }
}

// Direct computation: sort, then numpy's linear interpolation.
double DirectQuantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  double pos = q * (v.size() - 1);
  size_t lo = static_cast<size_t>(pos);
  size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (pos - lo) * (v[hi] - v[lo]);
}

TEST(Store, StatsMatchDirectComputation) {
  TempDir tmp;
  SyntheticStore written = testing::WriteSyntheticStore(tmp.path() / "s", 60);
  auto s = store::Store::Open(tmp.path() / "s");
  const store::DimStats& global = s->manifest().action_stats;
  ASSERT_EQ(global.q99.size(), 7u);
  for (size_t dim = 0; dim < 7; ++dim) {
    std::vector<double> all, only_a;
    for (size_t e = 0; e < written.episodes.size(); ++e) {
      size_t a = written.dataset_of[e] == 0 ? 7 : 2;
      if (dim >= a) continue;
      for (size_t t = 0; t < written.episodes[e].num_steps(); ++t) {
        all.push_back(written.episodes[e].actions[t * a + dim]);
        if (written.dataset_of[e] == 0) only_a.push_back(all.back());
      }
    }
    SCOPED_TRACE("dim " + std::to_string(dim));
    double mean = 0;
    for (double v : all) mean += v;
    mean /= all.size();
    double var = 0;
    for (double v : all) var += (v - mean) * (v - mean);
    EXPECT_EQ(global.count[dim], all.size());
    EXPECT_EQ(global.min[dim], *std::min_element(all.begin(), all.end()));
    EXPECT_EQ(global.max[dim], *std::max_element(all.begin(), all.end()));
    EXPECT_NEAR(global.mean[dim], mean, 1e-9);
    EXPECT_NEAR(global.std[dim], std::sqrt(var / all.size()), 1e-9);
    EXPECT_NEAR(global.q01[dim], DirectQuantile(all, 0.01), 1e-9);
    EXPECT_NEAR(global.q99[dim], DirectQuantile(all, 0.99), 1e-9);
    const store::DimStats& da = s->manifest().datasets[0].action_stats;
    EXPECT_NEAR(da.q01[dim], DirectQuantile(only_a, 0.01), 1e-9);
  }
  // Dataset B has 2 action dims: its stats have 2 entries, and dims 2..6 count only A's frames.
  EXPECT_EQ(s->manifest().datasets[1].action_stats.q01.size(), 2u);
  EXPECT_GT(global.count[0], global.count[2]);
}

TEST(Stats, QuantileEdgeCases) {
  store::DimStats st;
  std::vector<float> one{3.5f};
  store::AppendDimStats(one, &st);
  EXPECT_EQ(st.q01[0], 3.5);
  EXPECT_EQ(st.q99[0], 3.5);
  EXPECT_EQ(st.std[0], 0.0);
  std::vector<float> ramp;
  for (int i = 0; i <= 100; ++i) ramp.push_back(static_cast<float>(100 - i));
  store::AppendDimStats(ramp, &st);
  EXPECT_DOUBLE_EQ(st.q01[1], 1.0);
  EXPECT_DOUBLE_EQ(st.q99[1], 99.0);
  std::vector<float> pair{0.0f, 10.0f};
  store::AppendDimStats(pair, &st);
  EXPECT_DOUBLE_EQ(st.q01[2], 0.1);
  EXPECT_DOUBLE_EQ(st.q99[2], 9.9);
  std::vector<float> none;
  store::AppendDimStats(none, &st);
  EXPECT_EQ(st.count[3], 0u);
}

TEST(Store, VerifyNamesTheFileWithAFlippedByte) {
  TempDir tmp;
  fs::path dir = tmp.path() / "s";
  testing::WriteSyntheticStore(dir, 12);
  ASSERT_TRUE(store::Verify(dir).empty());
  for (const char* name : {"episodes.bin", "frames.bin", "images.00000.bin", "strings.bin", "strings.idx",
                           "episode_meta.bin", "episode_meta.idx", "manifest.json"}) {
    SCOPED_TRACE(name);
    fs::path copy = tmp.path() / (std::string("copy-") + name);
    fs::copy(dir, copy);
    uint64_t size = fs::file_size(copy / name);
    testing::FlipByte(copy / name, size / 2);
    std::vector<std::string> problems = store::Verify(copy);
    ASSERT_EQ(problems.size(), 1u);
    EXPECT_NE(problems[0].find((copy / name).string()), std::string::npos) << problems[0];
  }
}

TEST(Store, OpenRejectsTruncatedTableNamingIt) {
  TempDir tmp;
  fs::path dir = tmp.path() / "s";
  testing::WriteSyntheticStore(dir, 5);
  fs::resize_file(dir / "frames.bin", fs::file_size(dir / "frames.bin") - 3);
  try {
    store::Store::Open(dir);
    FAIL() << "Open accepted a truncated frames.bin";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("frames.bin"), std::string::npos) << e.what();
  }
  EXPECT_THROW(store::Store::Open(tmp.path() / "nope"), Error);
}

TEST(StoreWriter, RejectsMismatchedEpisodeNamingSourceAndRecord) {
  TempDir tmp;
  store::StoreWriter w(tmp.path() / "s");
  uint32_t d = w.AddDataset(testing::SpecA());
  std::mt19937_64 rng(1);
  store::EpisodeData e = testing::MakeEpisode(testing::SpecA(), 4, 17, rng);
  e.actions.pop_back();
  store::EpisodeData not_object = e;
  not_object.actions.push_back(0);
  not_object.metadata = "[1, 2]";
  EXPECT_THROW(w.AddEpisode(d, not_object), Error);
  try {
    w.AddEpisode(d, e);
    FAIL();
  } catch (const Error& err) {
    std::string msg = err.what();
    EXPECT_NE(msg.find(e.source_file + " record 17"), std::string::npos) << msg;
    EXPECT_NE(msg.find("actions"), std::string::npos) << msg;
  }
  store::DatasetSpec clash = testing::SpecB();
  clash.name = "clash";
  clash.cameras[0].height = 99;
  EXPECT_THROW(w.AddDataset(clash), Error);
  EXPECT_THROW(w.AddDataset(testing::SpecA()), Error);
}

TEST(StoreWriter, AbandonedWriterLeavesNothing) {
  TempDir tmp;
  {
    store::StoreWriter w(tmp.path() / "s");
    w.AddDataset(testing::SpecA());
  }
  EXPECT_FALSE(fs::exists(tmp.path() / "s"));
  EXPECT_TRUE(fs::is_empty(tmp.path()));
}

// The child writes part of a store and is killed with SIGKILL before it can commit.
void WriteAndGetKilled(const fs::path& dir) {
  pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    std::mt19937_64 rng(3);
    store::StoreWriter w(dir);
    uint32_t d = w.AddDataset(testing::SpecA());
    for (int i = 0; i < 50; ++i) w.AddEpisode(d, testing::MakeEpisode(testing::SpecA(), 5, i, rng));
    ::kill(::getpid(), SIGKILL);
    ::_exit(0);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status));
  ASSERT_EQ(WTERMSIG(status), SIGKILL);
}

TEST(StoreWriter, KilledWriterLeavesNoStoreAndNextRunStartsCleanly) {
  TempDir tmp;
  fs::path dir = tmp.path() / "s";
  WriteAndGetKilled(dir);
  EXPECT_FALSE(fs::exists(dir));
  size_t leftovers = 0;
  for (const auto& e : fs::directory_iterator(tmp.path())) {
    leftovers += e.path().filename().string().rfind("s.tmp-", 0) == 0;
  }
  EXPECT_EQ(leftovers, 1u);
  testing::WriteSyntheticStore(dir, 4);
  EXPECT_TRUE(store::Verify(dir).empty());
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(tmp.path())) {
    names.push_back(e.path().filename().string());
  }
  EXPECT_EQ(names, std::vector<std::string>{"s"});
}

TEST(StoreWriter, KilledWriterKeepsThePreviousStore) {
  TempDir tmp;
  fs::path dir = tmp.path() / "s";
  testing::WriteSyntheticStore(dir, 6);
  uint64_t before = store::Store::Open(dir)->manifest().content_hash;
  WriteAndGetKilled(dir);
  auto s = store::Store::Open(dir);
  EXPECT_EQ(s->manifest().content_hash, before);
  EXPECT_EQ(s->num_episodes(), 6u);
  EXPECT_TRUE(store::Verify(dir).empty());
}

TEST(StoreWriter, AppendsNewDatasetToExistingStore) {
  TempDir tmp;
  fs::path dir = tmp.path() / "s";
  SyntheticStore first = testing::WriteSyntheticStore(dir, 9);
  std::mt19937_64 rng(11);
  store::DatasetSpec c = testing::SpecB();
  c.name = "synthetic_c";
  c.action_names = {"a", "b", "c", "d", "e", "f", "g", "h"};
  store::EpisodeData extra = testing::MakeEpisode(c, 6, 99, rng);
  {
    auto base = store::Store::Open(dir);
    store::StoreWriter w(dir, base.get());
    uint32_t d = w.AddDataset(c);
    EXPECT_EQ(d, 2u);
    w.AddEpisode(d, extra);
    w.Commit();
  }
  auto s = store::Store::Open(dir);
  ASSERT_EQ(s->num_episodes(), 10u);
  EXPECT_EQ(s->action_dim(), 8);
  EXPECT_EQ(s->manifest().schema.action_names[7], "h");
  uint64_t frame = 0;
  for (uint64_t i = 0; i < 9; ++i) {
    ExpectEpisodeEqual(*s, i, first.episodes[i], first.dataset_of[i], frame);
    frame += first.episodes[i].num_steps();
  }
  ExpectEpisodeEqual(*s, 9, extra, 2, frame);
  EXPECT_TRUE(store::Verify(dir).empty());
}

long ResidentKiB() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  }
  return -1;
}

TEST(Store, OpeningALargeStoreDoesNotReadIt) {
  TempDir tmp;
  fs::path dir = tmp.path() / "big";
  {
    store::StoreWriter w(dir);
    store::DatasetSpec spec = testing::SpecA();
    uint32_t d = w.AddDataset(spec);
    std::mt19937_64 rng(5);
    store::EpisodeData e = testing::MakeEpisode(spec, 20, 0, rng);
    for (auto& img : e.images) img.assign(64 * 1024, 'x');
    for (int i = 0; i < 100; ++i) w.AddEpisode(d, e);  // ~250 MiB of images
    w.Commit();
  }
  ASSERT_GT(fs::file_size(dir / "images.00000.bin"), 200ull << 20);
  long before = ResidentKiB();
  auto s = store::Store::Open(dir);
  EXPECT_EQ(s->num_episodes(), 100u);
  auto img = s->image(s->num_frames() - 1, 0);
  EXPECT_EQ(img.size(), 64u * 1024u);
  long grown = ResidentKiB() - before;
  EXPECT_LT(grown, 8 * 1024) << "opening grew the resident set by " << grown << " KiB";
}

}  // namespace
}  // namespace vlaf

namespace vlaf {
namespace {

std::string FileBytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// Writes `episodes` of SpecA, then SpecB's, with one writer.
void WriteWhole(const fs::path& dir, const std::vector<store::EpisodeData>& a,
                const std::vector<store::EpisodeData>& b) {
  store::StoreWriter w(dir);
  const uint32_t da = w.AddDataset(testing::SpecA());
  for (const auto& e : a) w.AddEpisode(da, e);
  const uint32_t db = w.AddDataset(testing::SpecB());
  for (const auto& e : b) w.AddEpisode(db, e);
  w.NoteSkipped(db, "record 99: bad");
  w.Commit();
}

// Writes episodes [lo, hi) of `episodes` as a one-dataset part store at `dir`.
fs::path WritePart(const fs::path& dir, const store::DatasetSpec& spec, const std::vector<store::EpisodeData>& episodes,
                   size_t lo, size_t hi, const std::string& skipped = "") {
  store::StoreWriter w(dir);
  const uint32_t d = w.AddDataset(spec);
  for (size_t i = lo; i < hi; ++i) w.AddEpisode(d, episodes[i]);
  if (!skipped.empty()) w.NoteSkipped(d, skipped);
  w.Commit();
  return dir;
}

TEST(StoreWriter, DatasetsFromPartsMakeTheStoreOneWriterMakes) {
  TempDir tmp;
  std::mt19937_64 rng(11);
  std::vector<store::EpisodeData> a, b;
  for (uint64_t i = 0; i < 9; ++i) a.push_back(testing::MakeEpisode(testing::SpecA(), 3 + i % 4, i, rng));
  for (uint64_t i = 0; i < 5; ++i) b.push_back(testing::MakeEpisode(testing::SpecB(), 2 + i % 3, 100 + i, rng));
  WriteWhole(tmp.path() / "whole", a, b);
  {
    store::StoreWriter w(tmp.path() / "merged");
    const fs::path t = w.temp_dir();
    // Three parts of A (one of them empty, as a rank with no shard writes it), two of B.
    std::vector<fs::path> pa = {WritePart(t / "a0", testing::SpecA(), a, 0, 4),
                                WritePart(t / "a1", testing::SpecA(), a, 4, 4),
                                WritePart(t / "a2", testing::SpecA(), a, 4, 9)};
    std::vector<fs::path> pb = {WritePart(t / "b0", testing::SpecB(), b, 0, 2),
                                WritePart(t / "b1", testing::SpecB(), b, 2, 5, "record 99: bad")};
    EXPECT_EQ(w.AddDatasetFromParts(pa), 0u);
    EXPECT_EQ(w.AddDatasetFromParts(pb), 1u);
    EXPECT_FALSE(fs::exists(pa[0] / "images.00000.bin")) << "the part's images were copied, not moved";
    for (const auto& p : pa) fs::remove_all(p);
    for (const auto& p : pb) fs::remove_all(p);
    w.Commit();
  }
  auto whole = store::Store::Open(tmp.path() / "whole");
  auto merged = store::Store::Open(tmp.path() / "merged");
  EXPECT_EQ(merged->manifest().content_hash, whole->manifest().content_hash);
  for (const char* name :
       {"episodes.bin", "frames.bin", "strings.bin", "strings.idx", "episode_meta.bin", "episode_meta.idx"}) {
    EXPECT_EQ(FileBytes(tmp.path() / "merged" / name), FileBytes(tmp.path() / "whole" / name)) << name;
  }
  EXPECT_EQ(whole->manifest().image_parts, (std::vector<std::string>{"images.00000.bin", "images.00001.bin"}));
  EXPECT_EQ(merged->manifest().image_parts.size(), 4u);  // the empty part adds none
  EXPECT_EQ(merged->manifest().image_bytes, whole->manifest().image_bytes);
  EXPECT_EQ(store::ToJson(merged->manifest())["stats"], store::ToJson(whole->manifest())["stats"]);
  EXPECT_EQ(store::ToJson(merged->manifest())["datasets"], store::ToJson(whole->manifest())["datasets"]);
  std::string all_whole, all_merged;
  for (uint64_t j = 0; j < whole->num_frames(); ++j) {
    for (int c = 0; c < whole->num_cameras(); ++c) {
      auto x = whole->image(j, c), y = merged->image(j, c);
      all_whole.append(reinterpret_cast<const char*>(x.data()), x.size());
      all_merged.append(reinterpret_cast<const char*>(y.data()), y.size());
    }
  }
  EXPECT_EQ(all_merged, all_whole);
  EXPECT_EQ(all_whole.size(), whole->manifest().image_bytes);
  EXPECT_TRUE(store::Verify(tmp.path() / "merged").empty());
}

TEST(StoreWriter, PartsDeclaredDifferentlyAreRefusedNamingThePart) {
  TempDir tmp;
  std::mt19937_64 rng(3);
  std::vector<store::EpisodeData> a = {testing::MakeEpisode(testing::SpecA(), 3, 0, rng)};
  store::StoreWriter w(tmp.path() / "merged");
  store::DatasetSpec other = testing::SpecA();
  other.fps = 30;
  std::vector<fs::path> parts = {WritePart(w.temp_dir() / "p0", testing::SpecA(), a, 0, 1),
                                 WritePart(w.temp_dir() / "p1", other, a, 0, 1)};
  try {
    w.AddDatasetFromParts(parts);
    FAIL() << "parts of two different datasets were merged";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find((w.temp_dir() / "p1").string()), std::string::npos) << e.what();
  }
}

TEST(StoreWriter, ImagesReferencedInPlaceReadBackAndAChangedFileIsCaught) {
  TempDir tmp;
  const fs::path source = fs::absolute(tmp.path() / "source.bin");
  const std::string bytes = "headerIMAGE-ONE..IMAGE-TWO!trailer";
  std::ofstream(source, std::ios::binary) << bytes;
  store::DatasetSpec spec = testing::SpecB();  // one camera
  std::mt19937_64 rng(1);
  store::EpisodeData e = testing::MakeEpisode(spec, 2, 0, rng);
  e.images = {"IMAGE-ONE", "IMAGE-TWO!"};
  e.image_refs = {{0, 6}, {0, 17}};
  const fs::path dir = tmp.path() / "s";
  {
    store::StoreWriter w(dir);
    const uint32_t d = w.AddDataset(spec);
    EXPECT_EQ(w.AddExternalImagePart(source, bytes.size(), Hash64(bytes.data(), bytes.size())), 0u);
    w.AddEpisode(d, e);
    store::EpisodeData outside = e;
    outside.image_refs = {{0, 30}, {0, 17}};  // 9 bytes at 30 run past the file's 34
    EXPECT_THROW(w.AddEpisode(d, outside), Error);
    w.Commit();
  }
  auto s = store::Store::Open(dir);
  EXPECT_EQ(s->manifest().image_parts, std::vector<std::string>{source.string()});
  for (uint64_t j = 0; j < 2; ++j) {
    auto img = s->image(j, 0);
    EXPECT_EQ(std::string(reinterpret_cast<const char*>(img.data()), img.size()), e.images[j]);
  }
  EXPECT_FALSE(fs::exists(dir / "images.00000.bin"));
  EXPECT_TRUE(store::Verify(dir).empty());
  testing::FlipByte(source, 2);
  const auto problems = store::Verify(dir);
  ASSERT_EQ(problems.size(), 1u);
  EXPECT_NE(problems[0].find(source.string()), std::string::npos) << problems[0];
  std::ofstream(source, std::ios::binary | std::ios::app) << "more";
  try {
    store::Store::Open(dir);
    FAIL() << "a store whose referenced file grew was opened";
  } catch (const Error& err) {
    EXPECT_NE(std::string(err.what()).find("the referenced file has changed"), std::string::npos) << err.what();
  }
}

TEST(Store, OpenRejectsATruncatedImagePart) {
  TempDir tmp;
  fs::path dir = tmp.path() / "s";
  testing::WriteSyntheticStore(dir, 6);
  const fs::path part = dir / "images.00000.bin";
  fs::resize_file(part, fs::file_size(part) - 1);
  try {
    store::Store::Open(dir);
    FAIL() << "a truncated image part was opened";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find((dir / "images.00000.bin").string() + ": image part is"), std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(store::Verify(dir).empty());
}

}  // namespace
}  // namespace vlaf
