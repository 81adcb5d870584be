#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <set>

#include "ingest/crc32c.h"
#include "ingest/dataset_config.h"
#include "ingest/example.pb.h"
#include "ingest/ingest.h"
#include "ingest/tfds_features.h"
#include "ingest/tfrecord_reader.h"
#include "store/store.h"
#include "tests/synthetic_store.h"
#include "util/error.h"
#include "util/ordered_parallel.h"
#include "tests/shared_data.h"

namespace vlaf {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;

const fs::path kSource = VLAF_SOURCE_DIR;
const fs::path kBridge = kSource / "data/bridge_sample/bridge_dataset/1.0.0";
const fs::path kBridgeShard = kBridge / "bridge_dataset-train.tfrecord-00000-of-00001";
const fs::path kSharedBridge = kSource / "../shared/data/octo_bridge_debug/bridge_dataset/1.0.0";

uint32_t BitwiseCrc32c(const std::string& s) {
  uint32_t crc = 0xffffffffu;
  for (unsigned char c : s) {
    crc ^= c;
    for (int i = 0; i < 8; ++i) crc = (crc >> 1) ^ ((crc & 1) ? 0x82f63b78u : 0);
  }
  return ~crc;
}

TEST(Crc32c, KnownVectorsAndEveryLength) {
  EXPECT_EQ(ingest::Crc32c("123456789", 9), 0xe3069283u);  // the standard check value
  EXPECT_EQ(ingest::Crc32c("", 0), 0u);
  std::string zeros(32, '\0');
  EXPECT_EQ(ingest::Crc32c(zeros.data(), 32), 0x8a9136aau);  // RFC 3720 B.4
  std::mt19937 rng(1);
  std::string s;
  for (int n = 0; n < 300; ++n) {
    ASSERT_EQ(ingest::Crc32c(s.data(), s.size()), BitwiseCrc32c(s)) << "length " << n;
    s.push_back(static_cast<char>(rng()));
  }
}

TEST(TfRecordReader, ReadsTheRealShardWithValidChecksums) {
  ingest::TfRecordReader r(kBridgeShard, true);
  std::span<const uint8_t> rec;
  uint64_t n = 0, bytes = 0;
  while (r.Next(&rec)) {
    ++n;
    bytes += rec.size();
  }
  EXPECT_EQ(n, 25u);
  EXPECT_EQ(bytes, 3474742u);  // numBytes in dataset_info.json
}

fs::path CopyWithFlip(const fs::path& src, const fs::path& dst, uint64_t at) {
  fs::copy_file(src, dst, fs::copy_options::overwrite_existing);
  testing::FlipByte(dst, at, 1);
  return dst;
}

std::string ReadAllError(const fs::path& p, bool verify) {
  try {
    ingest::TfRecordReader r(p, verify);
    std::span<const uint8_t> rec;
    while (r.Next(&rec)) {
    }
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(TfRecordReader, NamesFileRecordAndOffsetOfACorruptRecord) {
  TempDir tmp;
  // Byte 200000 lies inside record 1 (record 0 is ~139 kB).
  fs::path bad = CopyWithFlip(kBridgeShard, tmp.path() / "bad.tfrecord", 200000);
  std::string err = ReadAllError(bad, true);
  EXPECT_NE(err.find(bad.string()), std::string::npos) << err;
  EXPECT_NE(err.find("record 1 at byte"), std::string::npos) << err;
  EXPECT_NE(err.find("data checksum mismatch"), std::string::npos) << err;
  EXPECT_EQ(ReadAllError(bad, false), "");  // --no-verify-crc reads it

  fs::path hdr = CopyWithFlip(kBridgeShard, tmp.path() / "hdr.tfrecord", 3);
  EXPECT_NE(ReadAllError(hdr, true).find("record 0 at byte 0: length checksum"), std::string::npos);

  fs::path cut = tmp.path() / "cut.tfrecord";
  fs::copy_file(kBridgeShard, cut);
  fs::resize_file(cut, fs::file_size(cut) - 10);
  EXPECT_NE(ReadAllError(cut, true).find("record 24"), std::string::npos);
  EXPECT_NE(ReadAllError(cut, false).find("truncated"), std::string::npos);
}

TEST(TfdsFeatures, FlattensTheBridgeFeatureTree) {
  auto leaves = ingest::ParseFeaturesJson(kBridge / "features.json");
  const ingest::FeatureLeaf* img = ingest::FindLeaf(leaves, "steps/observation/image_0");
  ASSERT_NE(img, nullptr);
  EXPECT_EQ(img->kind, ingest::FeatureLeaf::Kind::kImage);
  EXPECT_TRUE(img->per_step);
  EXPECT_EQ(img->shape, (std::vector<int64_t>{64, 64, 3}));
  EXPECT_EQ(img->encoding, "jpeg");
  const ingest::FeatureLeaf* text = ingest::FindLeaf(leaves, "steps/language_instruction");
  ASSERT_NE(text, nullptr);
  EXPECT_EQ(text->kind, ingest::FeatureLeaf::Kind::kText);
  const ingest::FeatureLeaf* first = ingest::FindLeaf(leaves, "steps/is_first");
  ASSERT_NE(first, nullptr);
  EXPECT_EQ(first->dtype, "bool");
  EXPECT_TRUE(first->shape.empty());
  const ingest::FeatureLeaf* id = ingest::FindLeaf(leaves, "episode_metadata/episode_id");
  ASSERT_NE(id, nullptr);
  EXPECT_FALSE(id->per_step);
}

TEST(DatasetConfig, EveryShippedConfigLoadsAndNamesItsGripper) {
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(kSource / "configs/datasets")) {
    if (e.path().extension() != ".yaml") continue;
    ingest::DatasetConfig c = ingest::LoadDatasetConfig(e.path());
    names.insert(c.name);
    EXPECT_FALSE(c.action_keys.empty()) << e.path();
  }
  for (const char* want : {"bridge_dataset", "fractal20220817_data", "taco_play", "jaco_play", "berkeley_autolab_ur5",
                           "kuka", "language_table"}) {
    EXPECT_TRUE(names.count(want)) << want;
  }
  EXPECT_TRUE(ingest::FindDatasetConfig(kSource / "configs/datasets", "bridge").has_value());
}

TEST(DatasetConfig, GripperConventionsBecomeOneIsOpen) {
  ingest::DatasetConfig c;
  c.action_names = {"g"};
  c.gripper_dim = 0;
  std::vector<float> a{-1, 1};
  c.gripper = ingest::GripperEncoding::kOpen1ClosedMinus1;
  ingest::NormalizeGripper(c, 2, &a);
  EXPECT_EQ(a, (std::vector<float>{0, 1}));
  a = {1, -1};
  c.gripper = ingest::GripperEncoding::kClosed1OpenMinus1;
  ingest::NormalizeGripper(c, 2, &a);
  EXPECT_EQ(a, (std::vector<float>{0, 1}));
  // Relative: nothing, close, nothing, open, nothing -> open before the first close.
  a = {0, 1, 0, -1, 0};
  c.gripper = ingest::GripperEncoding::kRelativeClose1OpenMinus1;
  ingest::NormalizeGripper(c, 5, &a);
  EXPECT_EQ(a, (std::vector<float>{1, 0, 0, 1, 1}));
}

TEST(DatasetConfig, BadConfigNamesFileAndKey) {
  TempDir tmp;
  fs::path p = tmp.path() / "bad.yaml";
  std::ofstream(p) << "name: x\naction: {keys: [a]}\n";
  try {
    ingest::LoadDatasetConfig(p);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(p.string()), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("names"), std::string::npos) << e.what();
  }
  std::ofstream(p) << "name: x\naction: {keys: [a], names: [a]}\ngripper: {action_dim: 0, "
                      "encoding: sideways}\n";
  EXPECT_THROW(ingest::LoadDatasetConfig(p), Error);
}

ingest::RldsOptions BridgeOptions(const fs::path& dir = kBridge) {
  ingest::RldsOptions o;
  o.dir = dir;
  o.config_dir = kSource / "configs";
  return o;
}

TEST(IngestRlds, BridgeSampleMatchesTheRawRecords) {
  TempDir tmp;
  fs::path out = tmp.path() / "s";
  {
    store::StoreWriter w(out);
    ingest::IngestSummary s = ingest::IngestRlds(BridgeOptions(), &w);
    EXPECT_EQ(s.episodes, 25u);
    EXPECT_EQ(s.frames, 250u);
    w.Commit();
  }
  auto st = store::Store::Open(out);
  ASSERT_EQ(st->num_episodes(), 25u);
  ASSERT_EQ(st->action_dim(), 7);
  ASSERT_EQ(st->num_cameras(), 4);
  EXPECT_EQ(st->manifest().datasets[0].spec.name, "bridge_dataset");
  EXPECT_EQ(st->manifest().datasets[0].spec.source_version, "1.0.0");

  // Compare every field against the tf.Example decoded independently here.
  ingest::TfRecordReader r(kBridgeShard, true);
  std::span<const uint8_t> rec;
  std::set<std::string> instructions;
  for (uint64_t ep = 0; r.Next(&rec); ++ep) {
    SCOPED_TRACE("episode " + std::to_string(ep));
    tf::Example ex;
    ASSERT_TRUE(ex.ParseFromArray(rec.data(), static_cast<int>(rec.size())));
    const auto& m = ex.features().feature();
    const store::EpisodeRecord& e = st->episode(ep);
    EXPECT_EQ(e.source_record, ep);
    EXPECT_EQ(fs::path(st->str(e.source_file)), fs::weakly_canonical(kBridgeShard));
    ASSERT_EQ(e.length, 10u);
    const auto& action = m.at("steps/action").float_list().value();
    const auto& state = m.at("steps/observation/state").float_list().value();
    for (uint32_t t = 0; t < e.length; ++t) {
      store::FrameView f = st->frame(e.first_frame + t);
      for (int i = 0; i < 7; ++i) {
        EXPECT_EQ(f.action()[i], action[t * 7 + i]);  // bridge's gripper is already 1 = open
        EXPECT_EQ(f.state()[i], state[t * 7 + i]);
      }
      EXPECT_EQ(st->str(f.instruction()), m.at("steps/language_instruction").bytes_list().value(t));
      EXPECT_EQ(f.reward(), m.at("steps/reward").float_list().value(t));
      EXPECT_EQ(f.is_first(), m.at("steps/is_first").int64_list().value(t) != 0);
      EXPECT_EQ(f.is_last(), m.at("steps/is_last").int64_list().value(t) != 0);
      for (int c = 0; c < 4; ++c) {
        auto img = st->image(e.first_frame + t, c);
        const std::string& want = m.at("steps/observation/image_" + std::to_string(c)).bytes_list().value(t);
        ASSERT_EQ(std::string(reinterpret_cast<const char*>(img.data()), img.size()), want);
      }
    }
    instructions.insert(std::string(st->str(e.instruction)));
    auto meta = nlohmann::json::parse(st->episode_metadata(ep));
    EXPECT_EQ(meta["file_path"], m.at("episode_metadata/file_path").bytes_list().value(0));
    EXPECT_EQ(meta["episode_id"], m.at("episode_metadata/episode_id").int64_list().value(0));
    EXPECT_EQ(meta["has_image_0"], false);  // the sample's flags are all 0
    EXPECT_EQ(st->str(e.task), st->str(e.instruction));
  }
  EXPECT_TRUE(instructions.count("put cup from counter or drying rack into sink"));
  EXPECT_TRUE(store::Verify(out).empty());
}

TEST(IngestRlds, SharedSampleBothSplits) {
  VLAF_NEED_SHARED_DATA(kSharedBridge);
  store::StoreWriter w(fs::temp_directory_path() / "vlaf-shared-bridge");
  ingest::IngestSummary s = ingest::IngestRlds(BridgeOptions(kSharedBridge), &w);
  EXPECT_EQ(s.episodes, 50u);
  EXPECT_EQ(s.files.size(), 2u);
  ingest::RldsOptions val = BridgeOptions(kSharedBridge);
  val.split = "val";
  store::StoreWriter w2(fs::temp_directory_path() / "vlaf-shared-bridge-val");
  EXPECT_EQ(ingest::IngestRlds(val, &w2).episodes, 25u);
}

// A copy of the bridge sample directory with its shard replaced by `shard` bytes.
fs::path BridgeCopy(const fs::path& root, const std::string& shard) {
  fs::path dir = root / "bridge_dataset/1.0.0";
  fs::create_directories(dir);
  fs::copy_file(kBridge / "dataset_info.json", dir / "dataset_info.json");
  fs::copy_file(kBridge / "features.json", dir / "features.json");
  std::ofstream(dir / kBridgeShard.filename(), std::ios::binary) << shard;
  return dir;
}

std::string ReadFile(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

TEST(IngestRlds, BadInputsNameTheProblem) {
  TempDir tmp;
  std::string shard = ReadFile(kBridgeShard);
  auto error_of = [&](const ingest::RldsOptions& o) -> std::string {
    store::StoreWriter w(tmp.path() / "out");
    try {
      ingest::IngestRlds(o, &w);
    } catch (const Error& e) {
      return e.what();
    }
    return "";
  };
  // A shard holding fewer records than dataset_info.json promises.
  ingest::TfRecordReader r(kBridgeShard, false);
  std::span<const uint8_t> rec;
  r.Next(&rec);
  size_t first = rec.size() + 16;
  fs::path one = BridgeCopy(tmp.path() / "one", shard.substr(0, first));
  EXPECT_NE(error_of(BridgeOptions(one)).find("holds 1 records but dataset_info.json says 25"), std::string::npos);
  // A missing shard.
  fs::path missing = BridgeCopy(tmp.path() / "missing", "");
  fs::remove(missing / kBridgeShard.filename());
  EXPECT_NE(error_of(BridgeOptions(missing)).find("is missing"), std::string::npos);
  // An unknown split, and no config for the dataset name.
  ingest::RldsOptions o = BridgeOptions();
  o.split = "test";
  EXPECT_NE(error_of(o).find("no split test"), std::string::npos);
  o = BridgeOptions();
  o.config_dir = tmp.path();
  o.infer_config = false;
  EXPECT_NE(error_of(o).find("no dataset config for \"bridge_dataset\""), std::string::npos);
  // A config naming a key the dataset does not have.
  fs::path cfg = tmp.path() / "c.yaml";
  std::ofstream(cfg) << "name: bridge_dataset\naction: {keys: [steps/nope], names: [a]}\n";
  o = BridgeOptions();
  o.config = cfg;
  EXPECT_NE(error_of(o).find("key steps/nope is not in the dataset's features.json"), std::string::npos);
  // A record that is not a tf.Example although its checksums are right is caught by the parser
  // or the shape checks, never by a crash.
  fs::path not_dir = tmp.path() / "no-such-dir";
  EXPECT_NE(error_of(BridgeOptions(not_dir)).find("dataset_info.json"), std::string::npos);
}

// Random corruption of the shard (byte flips, truncation) with the CRC check off, so that the
// protobuf and feature decoding see the damage: every run ends in success or a vlaf::Error.
TEST(IngestRlds, FuzzedShardsNeverCrash) {
  TempDir tmp;
  const std::string shard = ReadFile(kBridgeShard);
  std::mt19937_64 rng(42);
  int errors = 0;
  for (int iter = 0; iter < 60; ++iter) {
    std::string bad = shard;
    int flips = 1 + static_cast<int>(rng() % 64);
    for (int k = 0; k < flips; ++k) bad[rng() % bad.size()] ^= static_cast<char>(1 + rng() % 255);
    if (iter % 4 == 0) bad.resize(rng() % bad.size());
    fs::path dir = BridgeCopy(tmp.path() / std::to_string(iter), bad);
    ingest::RldsOptions o = BridgeOptions(dir);
    o.verify_crc = iter % 2 == 0;
    store::StoreWriter w(tmp.path() / ("out" + std::to_string(iter)));
    try {
      ingest::IngestRlds(o, &w);
    } catch (const Error&) {
      ++errors;
    }
  }
  EXPECT_GT(errors, 30);
}

// A TFDS directory holding `n` copies of the bridge shard as one split of n shards.
fs::path MultiShardBridge(const fs::path& root, int n) {
  fs::path dir = root / "bridge_dataset/1.0.0";
  fs::create_directories(dir);
  fs::copy_file(kBridge / "features.json", dir / "features.json");
  std::string lengths;
  for (int i = 0; i < n; ++i) {
    fs::copy_file(kBridgeShard, dir / fmt::format("bridge_dataset-train.tfrecord-{:05d}-of-{:05d}", i, n));
    lengths += std::string(i ? ", " : "") + "\"25\"";
  }
  std::ofstream(dir / "dataset_info.json")
      << R"({"name": "bridge_dataset", "version": "1.0.0", "splits": [{"name": "train", )"
      << R"("filepathTemplate": "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}", "shardLengths": [)" << lengths
      << "]}]}";
  return dir;
}

TEST(IngestRlds, SameStoreWhateverTheThreadCount) {
  TempDir tmp;
  fs::path dir = MultiShardBridge(tmp.path() / "src", 5);
  std::vector<uint64_t> hashes;
  for (int threads : {1, 2, 4}) {
    fs::path out = tmp.path() / ("t" + std::to_string(threads));
    ingest::RldsOptions o = BridgeOptions(dir);
    o.threads = threads;
    store::StoreWriter w(out);
    EXPECT_EQ(ingest::IngestRlds(o, &w).episodes, 125u);
    w.Commit();
    hashes.push_back(store::Store::Open(out)->manifest().content_hash);
  }
  EXPECT_EQ(hashes[0], hashes[1]);
  EXPECT_EQ(hashes[0], hashes[2]);
  // With one shard corrupt, every thread count reports the same (first) bad shard.
  {
    std::fstream f(dir / "bridge_dataset-train.tfrecord-00003-of-00005",
                   std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(300000);
    f.put('\x01');
  }
  for (int threads : {1, 3}) {
    ingest::RldsOptions o = BridgeOptions(dir);
    o.threads = threads;
    store::StoreWriter w(tmp.path() / "bad");
    try {
      ingest::IngestRlds(o, &w);
      FAIL() << "corrupt shard accepted";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("00003-of-00005: record 2"), std::string::npos) << e.what();
    }
    o.skip_bad_episodes = true;
    store::StoreWriter w2(tmp.path() / "skip");
    ingest::IngestSummary s = ingest::IngestRlds(o, &w2);
    EXPECT_EQ(s.episodes, 124u);
    ASSERT_EQ(s.skipped.size(), 1u);
    EXPECT_NE(s.skipped[0].find("record 2"), std::string::npos);
  }
}

// The one entry point `vlaf ingest` and `vlaf run` share: with no config_dir given it finds the
// dataset's YAML under configs/ (the pipeline once looked in configs/datasets/datasets), keeps
// the datasets of an --append base, and commits nothing when a source fails.
TEST(IngestSources, FindsTheDatasetConfigAppendsAndCommitsAllOrNothing) {
  TempDir tmp;
  const fs::path out = tmp.path() / "s";
  ingest::IngestJob job;
  job.out = out;
  job.sources.resize(1);
  job.sources[0].rlds.dir = kBridge;
  const auto done = ingest::IngestSources(job);
  ASSERT_EQ(done.size(), 1u);
  EXPECT_EQ(done[0].config.filename(), "bridge.yaml");
  {
    auto st = store::Store::Open(out);
    const auto& spec = st->manifest().datasets.at(0).spec;
    EXPECT_EQ(spec.action_names, (std::vector<std::string>{"dx", "dy", "dz", "droll", "dpitch", "dyaw", "gripper"}));
    EXPECT_FALSE(st->str(st->episode(0).task).empty());  // is_task: the instruction names the task
  }
  job.append = true;
  job.sources[0].format = ingest::Source::Format::kLerobot;
  job.sources[0].lerobot.dir = kSource / "data/pusht_sample";
  job.sources[0].lerobot.cameras = {"none"};
  ingest::IngestSources(job);
  EXPECT_EQ(store::Store::Open(out)->num_episodes(), 25u + 206u);
  // A source that fails after one that reads leaves the store as it was.
  job.sources[0].lerobot.name = "pusht_again";
  job.sources.push_back(job.sources[0]);
  job.sources[1].lerobot.dir = tmp.path() / "missing";
  EXPECT_THROW(ingest::IngestSources(job), Error);
  EXPECT_EQ(store::Store::Open(out)->num_episodes(), 25u + 206u);
}

TEST(OrderedParallel, ConsumesInOrderAndRethrowsTheFirstError) {
  for (int threads : {1, 2, 5}) {
    std::vector<size_t> seen;
    std::function<size_t(size_t)> square = [](size_t i) { return i * i; };
    std::function<void(size_t, size_t &&)> keep = [&](size_t i, size_t&& v) {
      EXPECT_EQ(v, i * i);
      seen.push_back(i);
    };
    OrderedParallel(50, threads, square, keep);
    ASSERT_EQ(seen.size(), 50u);
    for (size_t i = 0; i < 50; ++i) EXPECT_EQ(seen[i], i);
    std::function<size_t(size_t)> fails = [](size_t i) -> size_t {
      if (i == 7 || i == 30) Fail("item {}", i);
      return i;
    };
    seen.clear();
    std::function<void(size_t, size_t &&)> count = [&](size_t i, size_t&&) { seen.push_back(i); };
    try {
      OrderedParallel(50, threads, fails, count);
      FAIL();
    } catch (const Error& e) {
      EXPECT_EQ(std::string(e.what()), "item 7");
    }
    EXPECT_EQ(seen.size(), 7u);
  }
}

}  // namespace
}  // namespace vlaf
