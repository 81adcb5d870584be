// RLDS ingest of datasets shaped like OXE datasets the project ships no sample of: an RT-1
// style dict action with a relative gripper, a zlib-encoded state tensor, language_table-style
// code-point instructions, and a dataset with no config at all. The shards are written here
// with the project's tf.Example proto and CRC-32C, which the real-sample tests validate.
#include <gtest/gtest.h>
#include <zlib.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "ingest/crc32c.h"
#include "ingest/example.pb.h"
#include "ingest/ingest.h"
#include "store/store.h"
#include "tests/synthetic_store.h"
#include "util/error.h"

namespace vlaf {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const fs::path kSource = VLAF_SOURCE_DIR;
constexpr int kSteps = 4;

json Tensor(std::vector<int> shape, const char* dtype, const char* encoding = "none") {
  json dims = json::array();
  for (int d : shape) dims.push_back(std::to_string(d));
  return {{"pythonClassName", "tensorflow_datasets.core.features.tensor_feature.Tensor"},
          {"tensor", {{"shape", {{"dimensions", dims}}}, {"dtype", dtype}, {"encoding", encoding}}}};
}
json Image(int h, int w) {
  return {{"pythonClassName", "tensorflow_datasets.core.features.image_feature.Image"},
          {"image",
           {{"shape", {{"dimensions", {std::to_string(h), std::to_string(w), "3"}}}},
            {"dtype", "uint8"},
            {"encodingFormat", "jpeg"}}}};
}
json Dict(json features) {
  return {{"pythonClassName", "tensorflow_datasets.core.features.features_dict.FeaturesDict"},
          {"featuresDict", {{"features", features}}}};
}

void WriteRecord(std::ofstream& out, const std::string& data) {
  uint64_t len = data.size();
  uint32_t len_crc = ingest::MaskCrc(ingest::Crc32c(&len, 8));
  uint32_t data_crc = ingest::MaskCrc(ingest::Crc32c(data.data(), data.size()));
  out.write(reinterpret_cast<const char*>(&len), 8);
  out.write(reinterpret_cast<const char*>(&len_crc), 4);
  out << data;
  out.write(reinterpret_cast<const char*>(&data_crc), 4);
}

// Writes a one-shard TFDS dataset `name` with `features` (the steps dict) and `episodes`.
fs::path WriteDataset(const fs::path& root, const std::string& name, const json& steps,
                      const std::vector<tf::Example>& episodes) {
  fs::path dir = root / name / "0.1.0";
  fs::create_directories(dir);
  json features = Dict({{"steps",
                         {{"pythonClassName", "tensorflow_datasets.core.features.dataset_feature.Dataset"},
                          {"sequence", {{"feature", Dict(steps)}, {"length", "-1"}}}}}});
  std::ofstream(dir / "features.json") << features.dump();
  json info = {{"name", name},
               {"version", "0.1.0"},
               {"fileFormat", "tfrecord"},
               {"splits",
                {{{"name", "train"},
                  {"shardLengths", {std::to_string(episodes.size())}},
                  {"filepathTemplate", "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}"}}}}};
  std::ofstream(dir / "dataset_info.json") << info.dump();
  std::ofstream shard(dir / (name + "-train.tfrecord-00000-of-00001"), std::ios::binary);
  for (const auto& ex : episodes) WriteRecord(shard, ex.SerializeAsString());
  return dir;
}

void Floats(tf::Example* ex, const std::string& key, std::vector<float> v) {
  auto* f = (*ex->mutable_features()->mutable_feature())[key].mutable_float_list();
  for (float x : v) f->add_value(x);
}
void Ints(tf::Example* ex, const std::string& key, std::vector<int64_t> v) {
  auto* f = (*ex->mutable_features()->mutable_feature())[key].mutable_int64_list();
  for (int64_t x : v) f->add_value(x);
}
void Bytes(tf::Example* ex, const std::string& key, std::vector<std::string> v) {
  auto* f = (*ex->mutable_features()->mutable_feature())[key].mutable_bytes_list();
  for (auto& x : v) f->add_value(x);
}

std::string Jpeg(int h, int w, int shade) {
  cv::Mat img(h, w, CV_8UC3, cv::Scalar(shade, 100, 200));
  std::vector<uchar> buf;
  cv::imencode(".jpg", img, buf);
  return {buf.begin(), buf.end()};
}

void Flags(tf::Example* ex) {
  Ints(ex, "steps/is_first", {1, 0, 0, 0});
  Ints(ex, "steps/is_last", {0, 0, 0, 1});
  Ints(ex, "steps/is_terminal", {0, 0, 0, 1});
}

TEST(RldsShapes, Rt1DictActionRelativeGripperAndZlibState) {
  testing::TempDir tmp;
  json steps = {
      {"action", Dict({{"world_vector", Tensor({3}, "float32")},
                       {"rotation_delta", Tensor({3}, "float32")},
                       {"gripper_closedness_action", Tensor({1}, "float32")},
                       {"terminate_episode", Tensor({3}, "int32")}})},
      {"observation", Dict({{"image", Image(16, 20)},
                            {"natural_language_instruction",
                             {{"pythonClassName", "tensorflow_datasets.core.features.tensor_feature.Tensor"},
                              {"tensor", {{"shape", json::object()}, {"dtype", "string"}, {"encoding", "none"}}}}},
                            {"base_pose_tool_reached", Tensor({7}, "float32", "zlib")},
                            {"gripper_closed", Tensor({1}, "float32")}})},
      {"reward", Tensor({}, "float32")},
      {"is_first", Tensor({}, "bool")},
      {"is_last", Tensor({}, "bool")},
      {"is_terminal", Tensor({}, "bool")}};
  tf::Example ex;
  std::vector<float> world, rot, pose;
  for (int t = 0; t < kSteps; ++t) {
    for (int i = 0; i < 3; ++i) world.push_back(t + 0.5f * i), rot.push_back(-t - 0.25f * i);
    for (int i = 0; i < 7; ++i) pose.push_back(10.0f * t + i);
  }
  Floats(&ex, "steps/action/world_vector", world);
  Floats(&ex, "steps/action/rotation_delta", rot);
  Floats(&ex, "steps/action/gripper_closedness_action", {0, 1, 0, -1});  // relative
  Ints(&ex, "steps/action/terminate_episode", std::vector<int64_t>(3 * kSteps, 0));
  std::vector<std::string> zlib_pose;
  for (int t = 0; t < kSteps; ++t) {
    uLongf n = compressBound(28);
    std::string z(n, '\0');
    compress(reinterpret_cast<Bytef*>(z.data()), &n, reinterpret_cast<const Bytef*>(pose.data() + 7 * t), 28);
    z.resize(n);
    zlib_pose.push_back(z);
  }
  Bytes(&ex, "steps/observation/base_pose_tool_reached", zlib_pose);
  Floats(&ex, "steps/observation/gripper_closed", {0, 0, 1, 1});
  Bytes(&ex, "steps/observation/natural_language_instruction",
        {"pick coke can", "pick coke can", "pick coke can", "pick coke can"});
  Bytes(&ex, "steps/observation/image", {Jpeg(16, 20, 0), Jpeg(16, 20, 1), Jpeg(16, 20, 2), Jpeg(16, 20, 3)});
  Floats(&ex, "steps/reward", {0, 0, 0, 1});
  Flags(&ex);
  fs::path dir = WriteDataset(tmp.path(), "fractal20220817_data", steps, {ex});

  ingest::RldsOptions opt;
  opt.dir = dir;
  opt.config_dir = kSource / "configs";
  {
    store::StoreWriter w(tmp.path() / "s");
    ingest::IngestSummary sum = ingest::IngestRlds(opt, &w);
    EXPECT_EQ(sum.config.filename(), "fractal20220817_data.yaml");
    w.Commit();
  }
  auto s = store::Store::Open(tmp.path() / "s");
  ASSERT_EQ(s->num_frames(), 4u);
  ASSERT_EQ(s->action_dim(), 7);
  ASSERT_EQ(s->state_dim(), 8);
  const float gripper[] = {1, 0, 0, 1};  // open until "close", closed until "open"
  for (int t = 0; t < kSteps; ++t) {
    store::FrameView f = s->frame(t);
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(f.action()[i], world[3 * t + i]);
      EXPECT_EQ(f.action()[3 + i], rot[3 * t + i]);
    }
    EXPECT_EQ(f.action()[6], gripper[t]) << t;
    for (int i = 0; i < 7; ++i) EXPECT_EQ(f.state()[i], pose[7 * t + i]);
    EXPECT_EQ(f.state()[7], t >= 2 ? 1.0f : 0.0f);
    EXPECT_EQ(s->str(f.instruction()), "pick coke can");
  }
  EXPECT_EQ(s->manifest().schema.cameras[0].height, 16);
  EXPECT_TRUE(s->frame(3).is_terminal());
  EXPECT_FALSE(s->frame(2).is_terminal());
}

// language_table: instruction as int32[512] UTF-8 code units, zero-padded; 2-D action.
tf::Example LanguageTableEpisode(const std::string& text, const std::string& img_key) {
  tf::Example ex;
  std::vector<int64_t> codes;
  for (int t = 0; t < kSteps; ++t) {
    for (int k = 0; k < 512; ++k) {
      codes.push_back(k < static_cast<int>(text.size()) ? static_cast<unsigned char>(text[k]) : 0);
    }
  }
  Ints(&ex, "steps/observation/instruction", codes);
  Floats(&ex, "steps/action", {0.1f, 0.2f, 0.3f, 0.4f, 0.5f, 0.6f, 0.7f, 0.8f});
  Floats(&ex, "steps/observation/effector_translation", {1, 2, 3, 4, 5, 6, 7, 8});
  Floats(&ex, "steps/reward", {0, 0, 0, 1});
  Bytes(&ex, img_key, {Jpeg(12, 8, 0), Jpeg(12, 8, 0), Jpeg(12, 8, 0), Jpeg(12, 8, 0)});
  Flags(&ex);
  return ex;
}

json LanguageTableSteps(const std::string& img_name) {
  return {{"action", Tensor({2}, "float32")},
          {"observation", Dict({{img_name, Image(12, 8)},
                                {"instruction", Tensor({512}, "int32")},
                                {"effector_translation", Tensor({2}, "float32")}})},
          {"reward", Tensor({}, "float32")},
          {"is_first", Tensor({}, "bool")},
          {"is_last", Tensor({}, "bool")},
          {"is_terminal", Tensor({}, "bool")}};
}

TEST(RldsShapes, LanguageTableCodePointInstructions) {
  testing::TempDir tmp;
  const std::string text = "push the blue cube to the right — slowly";  // non-ASCII too
  fs::path dir = WriteDataset(tmp.path(), "language_table", LanguageTableSteps("rgb"),
                              {LanguageTableEpisode(text, "steps/observation/rgb")});
  ingest::RldsOptions opt;
  opt.dir = dir;
  opt.config_dir = kSource / "configs";
  store::StoreWriter w(tmp.path() / "s");
  ingest::IngestRlds(opt, &w);
  w.Commit();
  auto s = store::Store::Open(tmp.path() / "s");
  EXPECT_EQ(s->str(s->frame(2).instruction()), text);
  EXPECT_EQ(s->action_dim(), 2);
  EXPECT_EQ(s->frame(3).action()[1], 0.8f);
  EXPECT_EQ(s->frame(1).state()[0], 3.0f);
}

TEST(RldsShapes, UnknownDatasetInfersAConfigUnlessOneIsRequired) {
  testing::TempDir tmp;
  fs::path dir = WriteDataset(tmp.path(), "my_new_robot", LanguageTableSteps("front_cam"),
                              {LanguageTableEpisode("stack the cups", "steps/observation/front_cam")});
  ingest::RldsOptions opt;
  opt.dir = dir;
  opt.config_dir = kSource / "configs";
  opt.infer_config = false;
  try {
    store::StoreWriter w(tmp.path() / "s");
    ingest::IngestRlds(opt, &w);
    FAIL() << "ingested without a config";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("--require-config"), std::string::npos) << e.what();
  }
  opt.infer_config = true;
  {
    store::StoreWriter w(tmp.path() / "s");
    ingest::IngestRlds(opt, &w);
    w.Commit();
  }
  auto s = store::Store::Open(tmp.path() / "s");
  EXPECT_EQ(s->manifest().schema.action_names, (std::vector<std::string>{"action_0", "action_1"}));
  EXPECT_EQ(s->manifest().schema.state_names,
            (std::vector<std::string>{"effector_translation_0", "effector_translation_1"}));
  ASSERT_EQ(s->num_cameras(), 1);
  EXPECT_EQ(s->manifest().schema.cameras[0].name, "front_cam");
  EXPECT_EQ(s->str(s->frame(0).instruction()), "stack the cups");
  EXPECT_EQ(s->str(s->episode(0).task), "stack the cups");
}

TEST(RldsShapes, BadValuesNameRecordAndStep) {
  testing::TempDir tmp;
  auto error_of = [&](const tf::Example& ex) -> std::string {
    fs::path dir =
        WriteDataset(tmp.path() / std::to_string(std::rand()), "language_table", LanguageTableSteps("rgb"), {ex});
    ingest::RldsOptions opt;
    opt.dir = dir;
    opt.config_dir = kSource / "configs";
    try {
      store::StoreWriter w(tmp.path() / "s");
      ingest::IngestRlds(opt, &w);
    } catch (const Error& e) {
      return e.what();
    }
    return "";
  };
  tf::Example nan = LanguageTableEpisode("go", "steps/observation/rgb");
  (*nan.mutable_features()->mutable_feature())["steps/action"].mutable_float_list()->set_value(5, std::nanf(""));
  EXPECT_NE(error_of(nan).find("record 0 step 2: action [1] is nan"), std::string::npos) << error_of(nan);
  tf::Example inf = LanguageTableEpisode("go", "steps/observation/rgb");
  (*inf.mutable_features()->mutable_feature())["steps/observation/effector_translation"]
      .mutable_float_list()
      ->set_value(0, INFINITY);
  EXPECT_NE(error_of(inf).find("step 0: state [0] is inf"), std::string::npos);
  tf::Example short_action = LanguageTableEpisode("go", "steps/observation/rgb");
  (*short_action.mutable_features()->mutable_feature())["steps/action"]
      .mutable_float_list()
      ->mutable_value()
      ->RemoveLast();
  EXPECT_NE(error_of(short_action).find("steps/action has 7 values, expected 4 steps x 2 = 8"), std::string::npos)
      << error_of(short_action);
  tf::Example utf = LanguageTableEpisode("caf\xe9", "steps/observation/rgb");
  EXPECT_NE(error_of(utf).find("instruction is not valid UTF-8"), std::string::npos);
  tf::Example png = LanguageTableEpisode("go", "steps/observation/rgb");
  (*png.mutable_features()->mutable_feature())["steps/observation/rgb"].mutable_bytes_list()->set_value(
      1, "\x89PNG\r\n\x1a\nnot really");
  EXPECT_NE(error_of(png).find("step 1: camera steps/observation/rgb: a png image where jpeg"), std::string::npos)
      << error_of(png);
  tf::Example cut = LanguageTableEpisode("go", "steps/observation/rgb");
  std::string* img =
      (*cut.mutable_features()->mutable_feature())["steps/observation/rgb"].mutable_bytes_list()->mutable_value(3);
  img->resize(img->size() / 2);
  EXPECT_NE(error_of(cut).find("step 3"), std::string::npos) << error_of(cut);
  tf::Example small = LanguageTableEpisode("go", "steps/observation/rgb");
  (*small.mutable_features()->mutable_feature())["steps/observation/rgb"].mutable_bytes_list()->set_value(
      0, Jpeg(6, 8, 0));
  EXPECT_NE(error_of(small).find("JPEG is 6x8, the camera is 12x8"), std::string::npos);
}

}  // namespace
}  // namespace vlaf
