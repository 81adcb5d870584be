// The Zarr reader and `IngestZarr`: arrays written here with blosc (so the tests run without
// ../shared), every refused header and chunk, and the real PushT replay buffer against the
// lerobot/pusht tables it was converted to.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "ingest/dataset_config.h"
#include "ingest/ingest.h"
#include "ingest/zarr_array.h"
#include "store/store.h"
#include "tests/zarr_fixture.h"
#include "util/error.h"
#include "tests/shared_data.h"

namespace vlaf {
namespace {

namespace fs = std::filesystem;
using zarr_fixture::Blosc;
using zarr_fixture::FreshDir;
using zarr_fixture::WriteArray;
using zarr_fixture::WriteFile;
using zarr_fixture::WritePushTLike;

const fs::path kSource = VLAF_SOURCE_DIR;
const fs::path kSharedZarr = kSource / "../shared/data/pusht_zarr/pusht_cchi_v7_replay.zarr";
const fs::path kSharedLerobot = kSource / "../shared/data/lerobot_pusht_v3";

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

std::unique_ptr<store::Store> IngestTo(const fs::path& out, const ingest::ZarrOptions& opt) {
  ingest::IngestJob job;
  ingest::Source s;
  s.format = ingest::Source::Format::kZarr;
  s.zarr = opt;
  job.sources.push_back(s);
  job.out = out;
  job.threads = 2;
  ingest::IngestSources(job);
  return store::Store::Open(out);
}

TEST(ZarrArray, ReadsRowsAcrossChunksAndThePartialLastChunk) {
  const fs::path g = FreshDir("rows");
  std::vector<float> v;
  for (int i = 0; i < 23 * 3; ++i) v.push_back(static_cast<float>(i) * 0.25f);
  WriteArray<float>(g, "a", "<f4", {23, 3}, 5, v);
  const ingest::ZarrArray a = ingest::ZarrArray::Open(g / "a");
  EXPECT_EQ(a.rows(), 23);
  EXPECT_EQ(a.row_elements(), 3);
  EXPECT_EQ(a.chunk_rows(), 5);
  const std::vector<float> all = a.ReadFloats(0, 23);
  EXPECT_EQ(all, v);
  const std::vector<float> mid = a.ReadFloats(4, 21);  // chunks 0..4, partial at both ends
  EXPECT_EQ(mid, std::vector<float>(v.begin() + 12, v.begin() + 63));
  EXPECT_TRUE(a.ReadFloats(7, 7).empty());
  EXPECT_NE(ErrorOf([&] { a.ReadFloats(20, 24); }).find("outside the array's 23 rows"), std::string::npos);
  EXPECT_NE(ErrorOf([&] { a.ReadInts(0, 1); }).find("not an integer type"), std::string::npos);
}

TEST(ZarrArray, IntegerAndUncompressedArrays) {
  const fs::path g = FreshDir("ints");
  WriteArray<int64_t>(g, "i8", "<i8", {4}, 3, {-5, 7, 1LL << 40, 9});
  WriteArray<uint8_t>(g, "u1", "|u1", {3, 2}, 2, {0, 255, 3, 4, 5, 6}, /*compress=*/false);
  EXPECT_EQ(ingest::ZarrArray::Open(g / "i8").ReadInts(0, 4), (std::vector<int64_t>{-5, 7, 1LL << 40, 9}));
  EXPECT_EQ(ingest::ZarrArray::Open(g / "u1").ReadFloats(0, 3), (std::vector<float>{0, 255, 3, 4, 5, 6}));
}

TEST(ZarrArray, RefusesHeadersItCannotRead) {
  const fs::path g = FreshDir("headers");
  WriteArray<float>(g, "a", "<f4", {4, 2}, 2, std::vector<float>(8, 1.0f));
  const nlohmann::json good = nlohmann::json::parse(std::ifstream(g / "a/.zarray"));
  auto refuse = [&](const std::function<void(nlohmann::json&)>& edit, const std::string& why) {
    nlohmann::json j = good;
    edit(j);
    WriteFile(g / "a/.zarray", j.dump());
    const std::string err = ErrorOf([&] { ingest::ZarrArray::Open(g / "a"); });
    EXPECT_NE(err.find((g / "a/.zarray").string()), std::string::npos) << err;
    EXPECT_NE(err.find(why), std::string::npos) << err;
  };
  refuse([](auto& j) { j["zarr_format"] = 3; }, "only 2 is read");
  refuse([](auto& j) { j["order"] = "F"; }, "only C order");
  refuse([](auto& j) { j["filters"] = nlohmann::json::array({{{"id", "delta"}}}); }, "without filters");
  refuse([](auto& j) { j["chunks"] = {2, 1}; }, "chunked along dimension 1");
  refuse([](auto& j) { j["chunks"] = {2}; }, "chunks has 1 dimensions");
  refuse([](auto& j) { j["dtype"] = ">f4"; }, "big-endian");
  refuse([](auto& j) { j["dtype"] = "<U8"; }, "not a numeric numpy type");
  refuse([](auto& j) { j["dtype"] = "<f2"; }, "is not read");
  refuse([](auto& j) { j["compressor"] = {{"id", "zlib"}, {"level", 1}}; }, "only blosc or none");
  refuse([](auto& j) { j.erase("shape"); }, "missing key \"shape\"");
  refuse([](auto& j) { j["shape"] = {4, -2}; }, "not a non-negative integer");
  WriteFile(g / "a/.zarray", "{not json");
  EXPECT_NE(ErrorOf([&] { ingest::ZarrArray::Open(g / "a"); }).find("not JSON"), std::string::npos);
  EXPECT_NE(ErrorOf([&] { ingest::ZarrArray::Open(g / "nothing"); }).find("cannot open"), std::string::npos);
}

TEST(ZarrArray, MissingCorruptTruncatedAndWrongSizeChunksAreErrors) {
  const fs::path g = FreshDir("chunks");
  std::vector<float> v(6 * 2);
  for (size_t i = 0; i < v.size(); ++i) v[i] = static_cast<float>(i);
  WriteArray<float>(g, "a", "<f4", {6, 2}, 2, v);
  const ingest::ZarrArray a = ingest::ZarrArray::Open(g / "a");
  auto read_error = [&] { return ErrorOf([&] { a.ReadFloats(0, 6); }); };
  std::ifstream in(g / "a/1.0", std::ios::binary);
  const std::string good((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());

  fs::remove(g / "a/1.0");
  EXPECT_NE(read_error().find("1.0: chunk 1 is missing"), std::string::npos) << read_error();
  WriteFile(g / "a/1.0", good.substr(0, good.size() / 2));
  EXPECT_NE(read_error().find("1.0"), std::string::npos);
  EXPECT_NE(read_error().find("blosc"), std::string::npos) << read_error();
  WriteFile(g / "a/1.0", std::string(40, '\x7f'));
  EXPECT_NE(read_error().find("blosc"), std::string::npos) << read_error();
  // A valid frame of the wrong size: 3 rows where a chunk holds 2.
  WriteFile(g / "a/1.0", Blosc(std::string(3 * 2 * 4, '\0'), 4));
  EXPECT_NE(read_error().find("holds 24 bytes, a chunk is 16"), std::string::npos) << read_error();
  WriteFile(g / "a/1.0", good);
  EXPECT_EQ(a.ReadFloats(0, 6), v);
}

TEST(IngestZarr, PushTLayoutBecomesOneDatasetWithPngImages) {
  const fs::path g = WritePushTLike("ingest");
  ingest::ZarrOptions opt;
  opt.dir = g;
  opt.config = kSource / "configs/datasets/pusht_zarr.yaml";
  opt.instruction = "push it";
  auto s = IngestTo(g.parent_path() / "store", opt);
  ASSERT_EQ(s->num_episodes(), 3u);
  ASSERT_EQ(s->num_frames(), 16u);
  EXPECT_EQ(s->manifest().datasets[0].spec.name, "tiny_replay");
  EXPECT_EQ(s->manifest().datasets[0].spec.source_format, "zarr");
  EXPECT_EQ(s->state_dim(), 5);  // the whole data/state row: agent and block pose
  EXPECT_EQ(s->episode(1).first_frame, 4u);
  EXPECT_EQ(s->episode(1).length, 7u);
  EXPECT_EQ(s->episode(2).source_record, 11u);
  const store::FrameView f = s->frame(5);
  EXPECT_FLOAT_EQ(f.action()[0], 5.5f);
  EXPECT_FLOAT_EQ(f.action()[1], -5.0f);
  for (int k = 0; k < 5; ++k) EXPECT_FLOAT_EQ(f.state()[k], 500.0f + k);
  {  // a column range keeps part of the row: lerobot's observation.state, the agent position
    const fs::path agent_only = g.parent_path() / "agent_only.yaml";
    WriteFile(agent_only,
              "format: zarr\nname: tiny_agent\nfps: 10\nepisode_ends: meta/episode_ends\n"
              "action: {keys: [data/action], names: [x, y]}\n"
              "state: {keys: [data/state], names: [x, y], columns: [0, 2]}\n"
              "cameras:\n  - {key: data/img, name: observation.image}\n");
    ingest::ZarrOptions o2 = opt;
    o2.config = agent_only;
    auto s2 = IngestTo(g.parent_path() / "store_agent", o2);
    ASSERT_EQ(s2->state_dim(), 2);
    EXPECT_FLOAT_EQ(s2->frame(5).state()[1], 501.0f);
  }
  EXPECT_EQ(s->str(f.instruction()), "push it");
  EXPECT_EQ(s->str(s->episode(0).task), "Push the T-shaped block onto the T-shaped target.");
  EXPECT_TRUE(s->frame(4).is_first());
  EXPECT_TRUE(s->frame(10).is_last());
  EXPECT_FALSE(s->frame(10).is_terminal());
  const nlohmann::json meta = nlohmann::json::parse(s->episode_metadata(1));
  EXPECT_EQ(meta["episode_index"], 1);
  EXPECT_EQ(meta["initial_state"], (std::vector<float>{400, 401, 402, 403, 404}));
  // The image is the array's pixels, RGB, as a PNG.
  const auto png = s->image(5, 0);
  cv::Mat bgr = cv::imdecode(std::vector<uint8_t>(png.begin(), png.end()), cv::IMREAD_COLOR);
  ASSERT_EQ(bgr.rows, 8);
  ASSERT_EQ(bgr.cols, 6);
  EXPECT_EQ(bgr.at<cv::Vec3b>(0, 0)[2], (5 * 7 + 0) % 256);  // R
  EXPECT_EQ(bgr.at<cv::Vec3b>(0, 0)[0], (5 * 7 + 2) % 256);  // B
  EXPECT_EQ(bgr.at<cv::Vec3b>(7, 5)[1], (5 * 7 + 8 * 6 * 3 - 2) % 256);
}

TEST(IngestZarr, BadEpisodesAndArraysNameTheirFileAndRow) {
  const fs::path g = WritePushTLike("bad");
  ingest::ZarrOptions opt;
  opt.dir = g;
  opt.config = kSource / "configs/datasets/pusht_zarr.yaml";
  const fs::path out = g.parent_path() / "store";
  // A pixel outside 0..255 in episode 1 (frame 6).
  std::vector<float> img;
  for (int64_t t = 0; t < 16; ++t) {
    for (int k = 0; k < 8 * 6 * 3; ++k) img.push_back(t == 6 && k == 3 ? 300.0f : 1.0f);
  }
  WriteArray<float>(g, "data/img", "<f4", {16, 8, 6, 3}, 5, img);
  std::string err = ErrorOf([&] { IngestTo(out, opt); });
  EXPECT_NE(err.find("episode 1:"), std::string::npos) << err;
  EXPECT_NE(err.find("data/img row 6: pixel 3 is 300"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(out));
  opt.skip_bad_episodes = true;
  ingest::IngestJob job;
  job.sources.push_back({ingest::Source::Format::kZarr, {}, {}, opt});
  job.out = out;
  job.skip_bad_episodes = true;
  ingest::IngestSources(job);
  auto s = store::Store::Open(out);
  EXPECT_EQ(s->num_episodes(), 2u);
  EXPECT_EQ(s->manifest().datasets[0].skipped.size(), 1u);
  opt.skip_bad_episodes = false;
  fs::remove_all(out);

  WriteArray<int64_t>(g, "meta/episode_ends", "<i8", {3}, 4, {4, 4, 16});
  err = ErrorOf([&] { IngestTo(out, opt); });
  EXPECT_NE(err.find("episode 1 ends at 4, not after its start 4"), std::string::npos) << err;
  WriteArray<int64_t>(g, "meta/episode_ends", "<i8", {3}, 4, {4, 11, 15});
  err = ErrorOf([&] { IngestTo(out, opt); });
  EXPECT_NE(err.find("16 rows, but meta episode_ends ends at frame 15"), std::string::npos) << err;
  WriteArray<int64_t>(g, "meta/episode_ends", "<i8", {3}, 4, {4, 11, 16});
  WriteArray<float>(g, "data/action", "<f4", {16, 3}, 5, std::vector<float>(48, 0.0f));
  err = ErrorOf([&] { IngestTo(out, opt); });
  EXPECT_NE(err.find("rows of 3 values, the config names 2"), std::string::npos) << err;
  WriteArray<float>(g, "data/action", "<f4", {16, 2}, 5, std::vector<float>(32, NAN));
  err = ErrorOf([&] { IngestTo(out, opt); });
  EXPECT_NE(err.find("data/action row 0: value 0 is nan"), std::string::npos) << err;
  WriteArray<float>(g, "data/img", "<f4", {16, 8, 6}, 5, std::vector<float>(16 * 48, 0.0f));
  err = ErrorOf([&] { IngestTo(out, opt); });
  EXPECT_NE(err.find("is not frames x height x width x (1 or 3)"), std::string::npos) << err;
  fs::remove(g / ".zgroup");
  EXPECT_NE(ErrorOf([&] { IngestTo(out, opt); }).find("not a Zarr v2 group"), std::string::npos);
  EXPECT_FALSE(fs::exists(out));
}

TEST(IngestZarr, ConfigIsFoundByStemAndAZarrKeyInAnRldsConfigIsRefused) {
  const fs::path g = FreshDir("stem") / "pusht_cchi_v7_replay.zarr";
  fs::copy(WritePushTLike("stem-src"), g, fs::copy_options::recursive);
  ingest::ZarrOptions opt;
  opt.dir = g;
  auto s = IngestTo(g.parent_path() / "store", opt);
  EXPECT_EQ(s->manifest().datasets[0].spec.name, "pusht_cchi_v7_replay");
  EXPECT_EQ(s->manifest().datasets[0].spec.cameras[0].name, "observation.image");
  const fs::path bad = g.parent_path() / "bad.yaml";
  WriteFile(bad, "name: x\naction: {keys: [a], names: [a]}\nepisode_ends: meta/e\n");
  EXPECT_NE(ErrorOf([&] { ingest::LoadDatasetConfig(bad); }).find("key \"episode_ends\" is for format: zarr"),
            std::string::npos);
  opt.config = kSource / "configs/datasets/bridge.yaml";
  EXPECT_NE(ErrorOf([&] { IngestTo(g.parent_path() / "s2", opt); }).find("not a format: zarr config"),
            std::string::npos);
}

TEST(IngestZarr, RealPushTEqualsTheLerobotTables) {
  VLAF_NEED_SHARED_DATA(kSharedZarr, kSharedLerobot);
  const fs::path dir = FreshDir("real");
  ingest::ZarrOptions z;
  z.dir = kSharedZarr;
  auto zs = IngestTo(dir / "zarr", z);
  ingest::IngestJob job;
  ingest::Source l;
  l.format = ingest::Source::Format::kLerobot;
  l.lerobot.dir = kSharedLerobot;
  l.lerobot.cameras = {"none"};
  job.sources.push_back(l);
  job.out = dir / "lerobot";
  ingest::IngestSources(job);
  auto ls = store::Store::Open(dir / "lerobot");
  ASSERT_EQ(zs->num_episodes(), 206u);
  ASSERT_EQ(zs->num_frames(), 25650u);
  ASSERT_EQ(ls->num_episodes(), zs->num_episodes());
  ASSERT_EQ(ls->num_frames(), zs->num_frames());
  for (uint64_t e = 0; e < zs->num_episodes(); ++e) {
    ASSERT_EQ(zs->episode(e).first_frame, ls->episode(e).first_frame) << e;
    ASSERT_EQ(zs->episode(e).length, ls->episode(e).length) << e;
  }
  ASSERT_EQ(zs->state_dim(), 5);
  ASSERT_EQ(ls->state_dim(), 2);
  std::vector<float> za(2 * 25650), la(2 * 25650), zst(5 * 25650), lst(2 * 25650), agent;
  zs->CopyActions(0, 25650, za.data());
  ls->CopyActions(0, 25650, la.data());
  zs->CopyStates(0, 25650, zst.data());
  ls->CopyStates(0, 25650, lst.data());
  EXPECT_EQ(za, la);
  // lerobot's observation.state is the agent position: the replay buffer's first two columns.
  for (size_t j = 0; j < 25650; ++j) agent.insert(agent.end(), zst.begin() + 5 * j, zst.begin() + 5 * j + 2);
  EXPECT_EQ(agent, lst);
  EXPECT_EQ(zs->str(zs->episode(0).task), ls->str(ls->episode(0).task));
  // Frame 0 as SOURCE.md states it, and its image a valid 96 x 96 PNG.
  const nlohmann::json meta = nlohmann::json::parse(zs->episode_metadata(0));
  EXPECT_FLOAT_EQ(meta["initial_state"][0].get<float>(), 222.0f);
  EXPECT_FLOAT_EQ(meta["initial_state"][4].get<float>(), 3.0079994f);
  const auto png = zs->image(0, 0);
  cv::Mat img = cv::imdecode(std::vector<uint8_t>(png.begin(), png.end()), cv::IMREAD_COLOR);
  EXPECT_EQ(img.rows, 96);
  EXPECT_EQ(img.cols, 96);
}

}  // namespace
}  // namespace vlaf
