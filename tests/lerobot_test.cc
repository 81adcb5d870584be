// LeRobot ingest on datasets written by independent tools (tests/lerobot_fixtures: arrow-rs
// parquet + ffmpeg mp4, v2.0 / v2.1 / v3.0) and on the real lerobot/pusht v3.0 tables.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "ingest/ingest.h"
#include "store/store.h"
#include "tests/synthetic_store.h"
#include "util/error.h"

namespace vlaf {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::TempDir;

const fs::path kSource = VLAF_SOURCE_DIR;
const fs::path kFixtures = kSource / "tests/lerobot_fixtures";

json Expected() {
  std::ifstream in(kFixtures / "expected.json");
  return json::parse(in);
}

std::unique_ptr<store::Store> Ingest(const fs::path& out, ingest::LerobotOptions opt) {
  {
    store::StoreWriter w(out);
    ingest::IngestLerobot(opt, &w);
    w.Commit();
  }
  return store::Store::Open(out);
}

// Every frame of every episode against expected.json: actions, states, rewards, flags, the
// instruction of each step, and each camera's decoded colour.
void CheckDataset(const std::string& name) {
  SCOPED_TRACE(name);
  const json want = Expected()["datasets"][name];
  TempDir tmp;
  ingest::LerobotOptions opt;
  opt.dir = kFixtures / want["path"].get<std::string>();
  auto s = Ingest(tmp.path() / "s", opt);
  ASSERT_EQ(s->num_episodes(), want["total_episodes"].get<uint64_t>());
  ASSERT_EQ(s->num_frames(), want["total_frames"].get<uint64_t>());
  const store::DatasetSpec& spec = s->manifest().datasets[0].spec;
  EXPECT_EQ(spec.source_version, want["codebase_version"]);
  EXPECT_EQ(spec.fps, want["fps"].get<double>());
  ASSERT_EQ(s->num_cameras(), static_cast<int>(want["cameras"].size()));
  const int tolerance = Expected()["pixel_tolerance"]["video"];
  for (size_t e = 0; e < s->num_episodes(); ++e) {
    const json& we = want["episodes"][e];
    const json& frames = we["frames"];
    const store::EpisodeRecord& rec = s->episode(e);
    ASSERT_EQ(rec.length, we["length"].get<uint32_t>());
    EXPECT_EQ(s->str(rec.task), we["tasks"][0]);
    auto meta = json::parse(s->episode_metadata(e));
    EXPECT_EQ(meta["episode_index"], we["episode_index"]);
    EXPECT_EQ(meta["tasks"], we["tasks"]);
    for (uint32_t t = 0; t < rec.length; ++t) {
      std::string where = "episode " + std::to_string(e) + " frame " + std::to_string(t);
      store::FrameView f = s->frame(rec.first_frame + t);
      for (int d = 0; d < s->action_dim(); ++d) {
        EXPECT_EQ(f.action()[d], frames["action"][t][d].get<float>()) << where;
      }
      for (int d = 0; d < s->state_dim(); ++d) {
        EXPECT_EQ(f.state()[d], frames["observation.state"][t][d].get<float>()) << where;
      }
      EXPECT_EQ(f.reward(), frames["next.reward"][t].get<float>()) << where;
      EXPECT_EQ(f.is_first(), t == 0) << where;
      EXPECT_EQ(f.is_last(), t + 1 == rec.length) << where;
      EXPECT_EQ(f.is_terminal(), frames["next.done"][t].get<bool>()) << where;
      int task = frames["task_index"][t];
      EXPECT_EQ(s->str(f.instruction()), want["tasks"][task]) << where;
      for (int c = 0; c < s->num_cameras(); ++c) {
        const std::string& cam = s->manifest().schema.cameras[c].name;
        auto bytes = s->image(rec.first_frame + t, c);
        cv::Mat img = cv::imdecode(
            cv::Mat(1, static_cast<int>(bytes.size()), CV_8U, const_cast<uint8_t*>(bytes.data())), cv::IMREAD_COLOR);
        ASSERT_FALSE(img.empty()) << where << " " << cam;
        ASSERT_EQ(img.rows, 24);
        ASSERT_EQ(img.cols, 32);
        cv::Vec3b px = img.at<cv::Vec3b>(12, 16);  // BGR
        const json& rgb = frames["rgb"][cam][t];
        for (int k = 0; k < 3; ++k) {
          EXPECT_NEAR(px[2 - k], rgb[k].get<int>(), tolerance) << where << " " << cam;
        }
      }
    }
  }
  EXPECT_TRUE(store::Verify(tmp.path() / "s").empty());
}

TEST(IngestLerobot, V21PerEpisodeFilesAndH264Videos) { CheckDataset("v21_video"); }
TEST(IngestLerobot, V20ImagesInsideTheParquet) { CheckDataset("v20_image"); }
TEST(IngestLerobot, V30SharedFilesUnalignedRowGroupsAv1AndH264) { CheckDataset("v30_video"); }

TEST(IngestLerobot, SameStoreWhateverTheThreadCount) {
  TempDir tmp;
  std::vector<uint64_t> hashes;
  for (int threads : {1, 2, 3}) {
    ingest::LerobotOptions opt;
    opt.dir = kFixtures / "datasets/v30_video";
    opt.threads = threads;
    hashes.push_back(Ingest(tmp.path() / std::to_string(threads), opt)->manifest().content_hash);
  }
  EXPECT_EQ(hashes[0], hashes[1]);
  EXPECT_EQ(hashes[0], hashes[2]);
}

TEST(IngestLerobot, ImageBytesArePassedThroughUnchanged) {
  TempDir tmp;
  ingest::LerobotOptions opt;
  opt.dir = kFixtures / "datasets/v20_image";
  auto s = Ingest(tmp.path() / "s", opt);
  EXPECT_EQ(s->manifest().schema.cameras[0].codec, "png");
  auto img = s->image(0, 0);
  std::string png(reinterpret_cast<const char*>(img.data()), img.size());
  EXPECT_EQ(png.substr(1, 3), "PNG");
  cv::Mat m =
      cv::imdecode(cv::Mat(1, static_cast<int>(img.size()), CV_8U, const_cast<uint8_t*>(img.data())), cv::IMREAD_COLOR);
  EXPECT_EQ(m.at<cv::Vec3b>(0, 0), cv::Vec3b(200, 5, 20));  // exact: PNG is lossless
}

TEST(IngestLerobot, CameraSelectionJpegFramesAndInjectedInstruction) {
  TempDir tmp;
  ingest::LerobotOptions opt;
  opt.dir = kFixtures / "datasets/v30_video";
  opt.cameras = {"observation.images.wrist"};
  opt.video_codec = "jpeg";
  opt.jpeg_quality = 90;
  opt.instruction = "push the T-shaped block";
  auto s = Ingest(tmp.path() / "s", opt);
  ASSERT_EQ(s->num_cameras(), 1);
  EXPECT_EQ(s->manifest().schema.cameras[0].name, "observation.images.wrist");
  EXPECT_EQ(s->manifest().schema.cameras[0].codec, "jpeg");
  EXPECT_EQ(s->image(0, 0)[0], 0xff);
  for (uint64_t j = 0; j < s->num_frames(); ++j) {
    EXPECT_EQ(s->str(s->frame(j).instruction()), "push the T-shaped block");
  }
  EXPECT_EQ(s->str(s->episode(1).task), "Place the cube in the bin.");  // the task stays
  opt.cameras = {"observation.images.side"};
  EXPECT_THROW(Ingest(tmp.path() / "t", opt), Error);
}

std::string ErrorOf(ingest::LerobotOptions opt, const fs::path& out) {
  try {
    store::StoreWriter w(out);
    ingest::IngestLerobot(opt, &w);
    w.Commit();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(IngestLerobot, VideoShorterThanTheEpisodeIsAnErrorOrASkippedEpisode) {
  TempDir tmp;
  ingest::LerobotOptions opt;
  opt.dir = kFixtures / "datasets/v30_broken";
  std::string err = ErrorOf(opt, tmp.path() / "s");
  EXPECT_NE(err.find("observation.images.front/chunk-000/file-001.mp4"), std::string::npos) << err;
  EXPECT_NE(err.find("shorter than the episode"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(tmp.path() / "s"));
  opt.skip_bad_episodes = true;
  auto s = Ingest(tmp.path() / "s", opt);
  EXPECT_EQ(s->num_episodes(), 3u);
  ASSERT_EQ(s->manifest().datasets[0].skipped.size(), 1u);
  EXPECT_NE(s->manifest().datasets[0].skipped[0].find("episode 3"), std::string::npos);
}

// Copies a fixture so a test can damage it.
fs::path Copy(const std::string& name, const fs::path& to) {
  fs::copy(kFixtures / "datasets" / name, to, fs::copy_options::recursive);
  for (auto& e : fs::recursive_directory_iterator(to)) {
    fs::permissions(e.path(), fs::perms::owner_write, fs::perm_options::add);
  }
  return to;
}

TEST(IngestLerobot, BadMetadataNamesTheFile) {
  TempDir tmp;
  ingest::LerobotOptions opt;
  // Missing video without --cameras none.
  opt.dir = Copy("v21_video", tmp.path() / "novideo");
  fs::remove(opt.dir / "videos/chunk-000/observation.images.top/episode_000001.mp4");
  std::string err = ErrorOf(opt, tmp.path() / "o1");
  EXPECT_NE(err.find("episode_000001.mp4"), std::string::npos) << err;
  EXPECT_NE(err.find("--cameras none"), std::string::npos) << err;
  opt.cameras = {"none"};
  EXPECT_EQ(ErrorOf(opt, tmp.path() / "o2"), "");
  // An episode length that disagrees with its rows.
  opt = {};
  opt.dir = Copy("v21_video", tmp.path() / "len");
  {
    std::ifstream in(opt.dir / "meta/episodes.jsonl");
    std::string all((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    size_t at = all.find("\"length\": 8");
    ASSERT_NE(at, std::string::npos) << all;
    all.replace(at, 11, "\"length\": 9");
    std::ofstream(opt.dir / "meta/episodes.jsonl") << all;
  }
  err = ErrorOf(opt, tmp.path() / "o3");
  EXPECT_NE(err.find("total_frames"), std::string::npos) << err;
  // A parquet with a bad magic.
  opt.dir = Copy("v20_image", tmp.path() / "magic");
  {
    std::fstream f(opt.dir / "data/chunk-000/episode_000001.parquet", std::ios::in | std::ios::out | std::ios::binary);
    f.write("JUNK", 4);
  }
  err = ErrorOf(opt, tmp.path() / "o4");
  EXPECT_NE(err.find("episode_000001.parquet: bad magic at start"), std::string::npos) << err;
  // An unsupported codebase version.
  opt.dir = Copy("v20_image", tmp.path() / "ver");
  {
    std::ifstream in(opt.dir / "meta/info.json");
    json info = json::parse(in);
    info["codebase_version"] = "v1.6";
    std::ofstream(opt.dir / "meta/info.json") << info.dump();
  }
  EXPECT_NE(ErrorOf(opt, tmp.path() / "o5").find("v1.6 is not supported"), std::string::npos);
  // A feature of info.json with no column (a missing column), and a column with no feature.
  opt.dir = Copy("v20_image", tmp.path() / "col");
  {
    std::ifstream in(opt.dir / "meta/info.json");
    json info = json::parse(in);
    info["features"]["observation.velocity"] = {{"dtype", "float32"}, {"shape", {2}}};
    std::ofstream(opt.dir / "meta/info.json") << info.dump();
  }
  EXPECT_NE(ErrorOf(opt, tmp.path() / "o6").find("feature observation.velocity of meta/info.json has no column"),
            std::string::npos);
  opt.dir = Copy("v20_image", tmp.path() / "extra");
  {
    std::ifstream in(opt.dir / "meta/info.json");
    json info = json::parse(in);
    info["features"].erase("next.success");
    std::ofstream(opt.dir / "meta/info.json") << info.dump();
  }
  EXPECT_NE(ErrorOf(opt, tmp.path() / "o7").find("column next.success is not a feature"), std::string::npos);
}

TEST(IngestLerobot, RealPushtTablesMatchTheirStats) {
  TempDir tmp;
  ingest::LerobotOptions opt;
  opt.dir = kSource / "data/pusht_sample";
  opt.cameras = {"none"};
  opt.name = "lerobot/pusht";
  auto s = Ingest(tmp.path() / "s", opt);
  EXPECT_EQ(s->num_episodes(), 206u);
  EXPECT_EQ(s->num_frames(), 25650u);
  std::ifstream in(opt.dir / "meta/stats.json");
  json stats = json::parse(in);
  const store::DimStats& a = s->manifest().action_stats;
  const store::DimStats& st = s->manifest().state_stats;
  for (int d = 0; d < 2; ++d) {
    EXPECT_NEAR(a.mean[d], stats["action"]["mean"][d].get<double>(), 1e-4);
    EXPECT_NEAR(a.std[d], stats["action"]["std"][d].get<double>(), 1e-4);
    EXPECT_EQ(a.min[d], stats["action"]["min"][d].get<double>());
    EXPECT_EQ(a.max[d], stats["action"]["max"][d].get<double>());
    EXPECT_NEAR(st.mean[d], stats["observation.state"]["mean"][d].get<double>(), 1e-4);
    EXPECT_NEAR(st.std[d], stats["observation.state"]["std"][d].get<double>(), 1e-4);
  }
  EXPECT_EQ(s->str(s->episode(0).task), "Push the T-shaped block onto the T-shaped target.");
  EXPECT_EQ(s->manifest().schema.action_names, (std::vector<std::string>{"motor_0", "motor_1"}));
  // 49 to 246 frames per episode.
  uint32_t lo = 1000, hi = 0;
  for (uint64_t e = 0; e < s->num_episodes(); ++e) {
    lo = std::min(lo, s->episode(e).length);
    hi = std::max(hi, s->episode(e).length);
  }
  EXPECT_EQ(lo, 49u);
  EXPECT_EQ(hi, 246u);
}

}  // namespace
}  // namespace vlaf
