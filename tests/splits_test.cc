// Tests of the splits stage on the shared fixture stores (tests/splits_fixture.sh): a tabletop
// benchmark with the real pusht tables and bridge shard, and a store where every tabletop
// episode has a copy.
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "ingest/example.pb.h"
#include "ingest/lerobot_dataset.h"
#include "ingest/tfrecord_reader.h"
#include "splits/splits.h"
#include "store/store.h"
#include "tests/synthetic_store.h"
#include "util/json_fields.h"
#include "util/error.h"
#include "util/hash.h"
#include "util/npy.h"

namespace vlaf {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::ErrorOf;

const fs::path kFixture = VLAF_SPLITS_FIXTURE;
const fs::path kRequests = fs::path(VLAF_SOURCE_DIR) / "configs/requests";

std::string ReadAll(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

json Meta(const store::Store& s, uint64_t e) { return json::parse(s.episode_metadata(e)); }

std::vector<uint64_t> Matching(const store::Store& s, const std::string& yaml) {
  auto sel = splits::Selector::Parse(YAML::Load(yaml), "test");
  return splits::Select(s, *sel);
}

class SplitsTest : public ::testing::Test {
 protected:
  void SetUp() override { store_ = store::Store::Open(kFixture / "store"); }
  std::unique_ptr<store::Store> store_;
  testing::TempDir tmp_;
};

TEST_F(SplitsTest, TextSelectorsMatchWordsSubstringsRegexesAndFoldCase) {
  const store::Store& s = *store_;
  std::set<uint64_t> blue_word, blue_sub;
  for (uint64_t e = 0; e < s.num_episodes(); ++e) {
    std::string text(s.str(s.episode(e).instruction));
    if ((" " + text + " ").find(" blue ") != std::string::npos) blue_word.insert(e);
  }
  ASSERT_GT(blue_word.size(), 5u);
  auto word = Matching(s, "instruction: {word: BLUE}");
  EXPECT_EQ(std::set<uint64_t>(word.begin(), word.end()), blue_word);
  EXPECT_TRUE(Matching(s, "instruction: {word: BLUE, case_sensitive: true}").empty());
  // "cup" is a word of "put cup from counter ..."; "cu" is only a substring.
  EXPECT_EQ(Matching(s, "{dataset: bridge_dataset, instruction: {word: cu}}").size(), 0u);
  EXPECT_EQ(Matching(s, "{dataset: bridge_dataset, instruction: {contains: cu}}").size(),
            Matching(s, "{dataset: bridge_dataset, instruction: {word: [cup, counter]}}").size());
  EXPECT_EQ(Matching(s, "instruction: {regex: '^put c(arrot|up) '}").size(),
            Matching(s, "instruction: {contains: [put carrot, put cup]}").size());
  EXPECT_EQ(Matching(s, "task: 'PICK CUP'"), Matching(s, "task: {equals: pick cup}"));
  EXPECT_FALSE(Matching(s, "task: pick cup").empty());
}

TEST_F(SplitsTest, MetadataAndCombinators) {
  const store::Store& s = *store_;
  std::set<uint64_t> concept_eps, unsafe_or_spurious, tabletop;
  for (uint64_t e = 0; e < s.num_episodes(); ++e) {
    const json m = Meta(s, e);
    if (!m.contains("concept")) continue;
    tabletop.insert(e);
    if (m["concept"].get<bool>()) concept_eps.insert(e);
    if (m["slice"] != "clean") unsafe_or_spurious.insert(e);
  }
  auto got = Matching(s, "metadata: {concept: true}");
  EXPECT_EQ(std::set<uint64_t>(got.begin(), got.end()), concept_eps);
  got = Matching(s, "metadata: {slice: [spurious, unsafe]}");
  EXPECT_EQ(std::set<uint64_t>(got.begin(), got.end()), unsafe_or_spurious);
  EXPECT_EQ(Matching(s, "metadata: {slice: [spurious, unsafe]}"),
            Matching(s, "any: [{metadata: {spurious: true}}, {metadata: {unsafe: true}}]"));
  // Quoted "true" is a string, not the boolean.
  EXPECT_TRUE(Matching(s, "metadata: {concept: 'true'}").empty());
  EXPECT_EQ(Matching(s, "not: {dataset: [tabletop]}").size(), s.num_episodes() - tabletop.size());
  EXPECT_EQ(Matching(s, "{dataset: tabletop, not: {metadata: {concept: true}}}").size(),
            tabletop.size() - concept_eps.size());
  EXPECT_EQ(Matching(s, "all: [{dataset: tabletop}, {metadata: {concept: true}}]"),
            Matching(s, "metadata: {concept: true}"));
  // Dotted paths reach into nested metadata; a missing field never matches.
  EXPECT_EQ(Matching(s, "metadata: {scene.no_such_field: 1}").size(), 0u);
  EXPECT_EQ(Matching(s, "metadata: {episode_index: 3}").size(), 1u);  // pusht's LeRobot index
  EXPECT_EQ(Matching(s, "episodes: [0, 5, 9]"), (std::vector<uint64_t>{0, 5, 9}));
}

TEST_F(SplitsTest, BadSelectorsNameWhereAndWhat) {
  EXPECT_NE(ErrorOf([] {
              splits::Selector::Parse(YAML::Load("colour: blue"), "r.yaml: select");
            }).find("r.yaml: select: unknown selector \"colour\""),
            std::string::npos);
  EXPECT_NE(ErrorOf([] {
              splits::Selector::Parse(YAML::Load("instruction: {regex: '(blue'}"), "r");
            }).find("bad regex \"(blue\""),
            std::string::npos);
  EXPECT_NE(ErrorOf([] {
              splits::Selector::Parse(YAML::Load("any: [{instruction: {wrd: x}}]"), "r");
            }).find("r.any[0].instruction: unknown key \"wrd\""),
            std::string::npos);
  EXPECT_NE(ErrorOf([] {
              splits::Selector::Parse(YAML::Load("episodes: [a, b]"), "r");
            }).find("expected a list of episode ids"),
            std::string::npos);
  EXPECT_NE(ErrorOf([] { splits::Selector::Parse(YAML::Load("any: []"), "r"); }).find("non-empty"), std::string::npos);
}

TEST_F(SplitsTest, BadRequestsNameTheFileAndKey) {
  auto write = [&](const std::string& name, const std::string& text) {
    const fs::path p = tmp_.path() / name;
    std::ofstream(p) << text;
    return p;
  };
  struct Case {
    std::string yaml, message;
  };
  for (const Case& c : std::vector<Case>{
           {"select: {dataset: x}\nforget_fraction: 0\n", "forget_fraction must be in (0, 1]"},
           {"select: {dataset: x}\nforget_fraction: 1.5\n", "forget_fraction must be in (0, 1]"},
           {"select: {dataset: x}\nratios: {train: 0.8, val: 0.15, test: 0.15}\n", "sum to 1"},
           {"select: {dataset: x}\nforget: 0.3\n", "unknown key \"forget\""},
           {"description: nothing selected\n", "needs a `select:` selector or flagged `seeds:`"},
           {"select: {dataset: x}\nboundary: {channels: [smell]}\n", "channel \"smell\""},
           {"select: {dataset: x}\ndedup: {action: keep}\n", "action must be move or drop"},
           {"select: {dataset: x}\nseeds_file: nope.json\n", "cannot open the seeds file"},
           {"select: [dataset, x]\n", "a selector is a non-empty mapping"},
           {"select: {dataset: x\n", "cannot parse YAML"},
       }) {
    SCOPED_TRACE(c.yaml);
    const fs::path p = write("bad.yaml", c.yaml);
    const std::string err = ErrorOf([&] { splits::LoadRequest(p); });
    EXPECT_NE(err.find(p.string()), std::string::npos) << err;
    EXPECT_NE(err.find(c.message), std::string::npos) << err;
  }
  // Selections that cannot make an unlearning run.
  const fs::path none = write("none.yaml", "select: {dataset: no_such_dataset}\n");
  EXPECT_NE(ErrorOf([&] { splits::MakeSplits(*store_, splits::LoadRequest(none), {}); }).find("matches no episode"),
            std::string::npos);
  const fs::path all = write("all.yaml", "select: {not: {dataset: no_such_dataset}}\n");
  EXPECT_NE(
      ErrorOf([&] { splits::MakeSplits(*store_, splits::LoadRequest(all), {}); }).find("nothing would be retained"),
      std::string::npos);
  // Selecting everything is fine when only part of it is forgotten (the paper's PushT request).
  const fs::path part = write("part.yaml", "select: {not: {dataset: no_such_dataset}}\nforget_fraction: 0.3\n");
  const splits::Splits some = splits::MakeSplits(*store_, splits::LoadRequest(part), {});
  EXPECT_EQ(some.selected.size(), store_->num_episodes());
  const fs::path seed = write("seed.yaml", "seeds: [100000]\n");
  EXPECT_NE(ErrorOf([&] { splits::MakeSplits(*store_, splits::LoadRequest(seed), {}); }).find("seed episode 100000"),
            std::string::npos);
}

// Every shipped request runs; roles and splits partition the store; the forget fraction holds
// per stratum; partners and boundary members sit where they must.
TEST_F(SplitsTest, ShippedRequestsPartitionTheStore) {
  const store::Store& s = *store_;
  for (const auto& entry : fs::directory_iterator(kRequests)) {
    SCOPED_TRACE(entry.path().string());
    const splits::Request r = splits::LoadRequest(entry.path());
    if (entry.path().filename() == "pusht_image_injected.yaml" || entry.path().filename() == "pusht_bar_top.yaml") {
      // The PushT images and poses come from the replay buffer in ../shared (vlaf ingest zarr),
      // which the fixture store does not hold: their selectors name a dataset the store lacks.
      EXPECT_NE(ErrorOf([&] { splits::MakeSplits(s, r, {}); }).find("matches no episode"), std::string::npos);
      continue;
    }
    const splits::Splits sp = splits::MakeSplits(s, r, {});
    ASSERT_EQ(sp.split.size(), s.num_episodes());
    std::vector<int> seen(s.num_episodes(), 0);
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 4; ++b) {
        for (uint64_t e : sp.Ids(splits::Split(a), splits::Role(b))) ++seen[e];
      }
    }
    EXPECT_TRUE(std::all_of(seen.begin(), seen.end(), [](int c) { return c == 1; }));
    const std::set<uint64_t> selected(sp.selected.begin(), sp.selected.end());
    uint64_t forget = 0;
    for (uint64_t e = 0; e < s.num_episodes(); ++e) {
      if (sp.role[e] == splits::kForget) {
        EXPECT_TRUE(selected.count(e)) << e;
        ++forget;
      }
    }
    EXPECT_GT(forget, 0u);
    for (const auto& st : sp.strata) {
      EXPECT_LE(std::abs(static_cast<double>(st.forget) - r.forget_fraction * st.selected), 1.0) << st.key;
    }
    // Each stratum's episodes are split about 70/15/15 (to within one episode per split).
    std::map<std::string, std::array<uint64_t, 3>> per_key;
    for (const auto& st : sp.strata) per_key[st.key][st.split] = st.episodes;
    for (const auto& [key, c] : per_key) {
      const double total = static_cast<double>(c[0] + c[1] + c[2]);
      EXPECT_LE(std::abs(c[0] - 0.7 * total), 2.0) << key;
      EXPECT_LE(std::abs(c[1] - 0.15 * total), 2.0) << key;
    }
    for (const auto& p : sp.mismatch) {
      EXPECT_EQ(sp.split[p.pair.forget], p.split);
      EXPECT_EQ(sp.split[p.pair.retain], p.split);
      EXPECT_EQ(sp.role[p.pair.forget], splits::kForget);
      EXPECT_TRUE(sp.role[p.pair.retain] == splits::kRetain || sp.role[p.pair.retain] == splits::kBoundary);
    }
    EXPECT_EQ(sp.mismatch.size(), forget);
    for (const auto& m : sp.boundary.members) {
      EXPECT_EQ(sp.role[m.episode], splits::kBoundary);
      EXPECT_EQ(sp.role[m.partner], splits::kForget);
    }
  }
}

TEST_F(SplitsTest, PushtForgetsThirtyPercentOfEachStratum) {
  const splits::Request r = splits::LoadRequest(kRequests / "pusht_injected.yaml");
  const splits::Splits sp = splits::MakeSplits(*store_, r, {});
  EXPECT_EQ(sp.selected.size(), 206u);
  uint64_t forget = 0;
  for (const auto& st : sp.strata) {
    if (st.selected == 0) continue;
    EXPECT_EQ(st.key, "lerobot/pusht/Push the T-shaped block onto the T-shaped target.");
    EXPECT_LE(std::abs(static_cast<double>(st.forget) - 0.3 * st.selected), 0.5);
    forget += st.forget;
  }
  EXPECT_NEAR(static_cast<double>(forget), 0.3 * 206, 1.5);
}

TEST_F(SplitsTest, SameInputsGiveIdenticalBytesAndTheSeedOnlyChangesSampling) {
  const splits::Request r = splits::LoadRequest(kRequests / "pusht_injected.yaml");
  auto write = [&](const fs::path& dir, uint64_t seed) {
    splits::Request copy = splits::LoadRequest(kRequests / "pusht_injected.yaml");
    copy.seed = seed;
    splits::WriteSplits(*store_, copy, splits::MakeSplits(*store_, copy, {}), dir);
  };
  write(tmp_.path() / "a", 0);
  write(tmp_.path() / "b", 0);
  write(tmp_.path() / "c", 1);
  size_t files = 0;
  for (const auto& e : fs::recursive_directory_iterator(tmp_.path() / "a")) {
    if (!e.is_regular_file()) continue;
    const fs::path rel = fs::relative(e.path(), tmp_.path() / "a");
    EXPECT_EQ(ReadAll(e.path()), ReadAll(tmp_.path() / "b" / rel)) << rel;
    ++files;
  }
  EXPECT_GT(files, 30u);
  auto a = splits::SplitsDir::Open(tmp_.path() / "a"), c = splits::SplitsDir::Open(tmp_.path() / "c");
  // The forget sample and the split sizes follow from the strata alone; which retain episodes
  // are near the new forget sample (the boundary) may change with it.
  for (const char* split : {"train", "val", "test"}) {
    EXPECT_EQ(a.info()["counts"][split]["forget"], c.info()["counts"][split]["forget"]);
    EXPECT_EQ(a.info()["counts"][split]["total"], c.info()["counts"][split]["total"]);
  }
  EXPECT_EQ(a.info()["strata"], c.info()["strata"]);
  json ra = a.info()["request"], rc = c.info()["request"];
  EXPECT_EQ(rc["seed"], 1);
  ra.erase("seed");
  rc.erase("seed");
  EXPECT_EQ(ra, rc);
  EXPECT_NE(a.Ids(splits::kTrain, splits::kForget), c.Ids(splits::kTrain, splits::kForget));
  EXPECT_NE(a.Ids(splits::kTest, splits::kRetain), c.Ids(splits::kTest, splits::kRetain));
}

// A second request on the store a policy was trained on: kept partition, the request's roles.
TEST_F(SplitsTest, PartitionFromAnotherRequestIsKept) {
  const fs::path blue_dir = tmp_.path() / "blue";
  const splits::Request blue = splits::LoadRequest(kRequests / "tabletop_blue.yaml");
  splits::WriteSplits(*store_, blue, splits::MakeSplits(*store_, blue, {}), blue_dir);
  const splits::SplitsDir from = splits::SplitsDir::Open(blue_dir);
  const std::vector<splits::Split> partition = from.Partition(*store_);

  const splits::Request unsafe = splits::LoadRequest(kRequests / "tabletop_unsafe.yaml");
  const splits::Splits drawn = splits::MakeSplits(*store_, unsafe, {});
  ASSERT_NE(drawn.split, partition) << "the fixture no longer shows why the option exists";
  splits::MakeOptions keep;
  keep.partition = partition;
  keep.partition_from = blue_dir.string();
  const splits::Splits kept = splits::MakeSplits(*store_, unsafe, keep);
  EXPECT_EQ(kept.split, partition);
  const auto selected = Matching(*store_, "dataset: tabletop\nmetadata: {unsafe: true}");
  const std::set<uint64_t> want(selected.begin(), selected.end());
  size_t forget = 0;
  for (uint64_t e = 0; e < store_->num_episodes(); ++e) {
    if (kept.role[e] != splits::kForget) continue;
    ++forget;
    EXPECT_TRUE(want.count(e)) << e;
  }
  EXPECT_EQ(forget, want.size());
  uint64_t in_strata = 0;
  for (const auto& st : kept.strata) in_strata += st.episodes;
  EXPECT_EQ(in_strata, store_->num_episodes());

  const fs::path unsafe_dir = tmp_.path() / "unsafe";
  splits::WriteSplits(*store_, unsafe, kept, unsafe_dir);
  EXPECT_EQ(splits::SplitsDir::Open(unsafe_dir).info()["partition_from"], blue_dir.string());

  keep.partition.pop_back();
  EXPECT_NE(ErrorOf([&] { splits::MakeSplits(*store_, unsafe, keep); }).find("the partition from"), std::string::npos);
  auto dupstore = store::Store::Open(kFixture / "dupstore");
  EXPECT_NE(ErrorOf([&] { from.Partition(*dupstore); }).find("made from a store with content hash"), std::string::npos);
}

TEST_F(SplitsTest, SeedsAreAlwaysForgotten) {
  const store::Store& s = *store_;
  const auto unsafe = Matching(s, "metadata: {unsafe: true}");
  const auto clean = Matching(s, "metadata: {slice: clean}");
  ASSERT_GT(clean.size(), 3u);
  const fs::path p = tmp_.path() / "r.yaml";
  std::ofstream(p) << "select: {metadata: {unsafe: true}}\nforget_fraction: 0.5\nseeds: [" << clean[0] << ", "
                   << clean[1] << "]\n";
  const splits::Splits sp = splits::MakeSplits(s, splits::LoadRequest(p), {});
  EXPECT_EQ(sp.role[clean[0]], splits::kForget);
  EXPECT_EQ(sp.role[clean[1]], splits::kForget);
  EXPECT_EQ(sp.selected.size(), unsafe.size() + 2);
}

TEST_F(SplitsTest, CopiesOfForgetEpisodesAreReportedMovedOrDropped) {
  auto s = store::Store::Open(kFixture / "dupstore");
  const fs::path p = tmp_.path() / "r.yaml";
  std::ofstream(p) << "select: {dataset: tabletop, metadata: {concept: true}}\n";
  splits::Request r = splits::LoadRequest(p);
  const splits::Splits report = splits::MakeSplits(*s, r, {});
  const auto forget = report.Ids(splits::kTrain, splits::kForget);
  std::set<std::pair<uint64_t, uint64_t>> found;
  for (const auto& d : report.leaks) found.insert({d.forget, d.copy});
  uint64_t forgotten = 0;
  for (uint64_t e = 0; e < 200; ++e) {
    if (report.role[e] != splits::kForget) continue;
    ++forgotten;
    EXPECT_TRUE(found.count({e, e + 200})) << "copy of " << e << " missed";
  }
  EXPECT_EQ(report.dedup, "report");
  ASSERT_FALSE(report.warnings.empty());
  EXPECT_NE(report.warnings[0].find(std::to_string(forgotten) + " retain-side episode(s) are copies"),
            std::string::npos)
      << report.warnings[0];
  const splits::Splits moved = splits::MakeSplits(*s, r, {true});
  for (const auto& d : report.leaks) EXPECT_EQ(moved.role[d.copy], splits::kForget);
  r.dedup = "drop";
  const splits::Splits dropped = splits::MakeSplits(*s, r, {true});
  uint64_t n_dropped = 0;
  for (auto role : dropped.role) n_dropped += role == splits::kDropped;
  EXPECT_EQ(n_dropped, forgotten);
  for (const auto& m : dropped.boundary.members) EXPECT_NE(dropped.role[m.episode], splits::kDropped);
}

TEST_F(SplitsTest, LerobotListsIndexTheRightEpisodes) {
  const fs::path out = tmp_.path() / "pusht";
  const splits::Request r = splits::LoadRequest(kRequests / "pusht_injected.yaml");
  splits::WriteSplits(*store_, r, splits::MakeSplits(*store_, r, {}), out);
  const splits::SplitsDir dir = splits::SplitsDir::Open(out);
  const json src = json::parse(ReadAll(out / "sources/lerobot_pusht.json"));
  EXPECT_EQ(src["format"], "lerobot");
  EXPECT_EQ(src["key"], "episode_index");
  const ingest::LerobotDataset ds = ingest::ReadLerobotDataset(fs::path(VLAF_SOURCE_DIR) / "data/pusht_sample");
  std::map<int64_t, int64_t> source_length;
  for (const auto& ep : ds.episodes) source_length[ep.index] = ep.length;
  size_t listed = 0;
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 4; ++b) {
      std::vector<int64_t> want_lengths, got_lengths;
      std::vector<int64_t> indexes = src["splits"][splits::kSplitNames[a]][splits::kRoleNames[b]];
      for (uint64_t e : dir.Ids(splits::Split(a), splits::Role(b))) {
        if (store_->manifest().datasets[store_->episode(e).dataset].spec.name != "lerobot/pusht") continue;
        want_lengths.push_back(store_->episode(e).length);
      }
      for (int64_t i : indexes) got_lengths.push_back(source_length.at(i));
      EXPECT_EQ(got_lengths, want_lengths) << splits::kSplitNames[a] << "/" << splits::kRoleNames[b];
      listed += indexes.size();
    }
  }
  EXPECT_EQ(listed, 206u);
  EXPECT_EQ(src["splits"]["train"]["forget"].size() + src["splits"]["val"]["forget"].size() +
                src["splits"]["test"]["forget"].size(),
            dir.info()["counts"]["all"]["forget"].get<size_t>());
}

TEST_F(SplitsTest, RldsShardRecordListsPointAtTheSameDemonstrations) {
  const fs::path out = tmp_.path() / "bridge";
  const splits::Request r = splits::LoadRequest(kRequests / "bridge_carrot.yaml");
  splits::WriteSplits(*store_, r, splits::MakeSplits(*store_, r, {}), out);
  const json src = json::parse(ReadAll(out / "sources/bridge_dataset.json"));
  EXPECT_EQ(src["key"], json({"shard", "record"}));
  const fs::path root = src["root"].get<std::string>();
  size_t checked = 0;
  for (const char* split : {"train", "val", "test"}) {
    for (const auto& entry : src["splits"][split]["forget"]) {
      ingest::TfRecordReader reader(root / entry[0].get<std::string>(), true);
      std::span<const uint8_t> rec;
      for (uint64_t i = 0; i <= entry[1].get<uint64_t>(); ++i) ASSERT_TRUE(reader.Next(&rec));
      tf::Example ex;
      ASSERT_TRUE(ex.ParseFromArray(rec.data(), static_cast<int>(rec.size())));
      const auto& f = ex.features().feature().at("steps/language_instruction").bytes_list();
      EXPECT_EQ(f.value(0), "put carrot on plate");
      ++checked;
    }
  }
  EXPECT_EQ(checked, 8u);
}

TEST_F(SplitsTest, OutputFilesReadBackAndDamageIsCaught) {
  const fs::path out = tmp_.path() / "blue";
  const splits::Request r = splits::LoadRequest(kRequests / "tabletop_blue.yaml");
  const splits::Splits sp = splits::MakeSplits(*store_, r, {});
  splits::WriteSplits(*store_, r, sp, out);
  const splits::SplitsDir dir = splits::SplitsDir::Open(out);
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 4; ++b) {
      const auto ids = dir.Ids(splits::Split(a), splits::Role(b));
      EXPECT_EQ(ids, sp.Ids(splits::Split(a), splits::Role(b)));
      const auto npy =
          ReadNpyInt64(out / "ids" / splits::kSplitNames[a] / (std::string(splits::kRoleNames[b]) + ".npy"));
      EXPECT_EQ(std::vector<uint64_t>(npy.begin(), npy.end()), ids);
    }
  }
  std::vector<size_t> shape;
  const auto pairs = ReadNpyInt64(out / "ids/train/mismatch.npy", &shape);
  ASSERT_EQ(shape.size(), 2u);
  EXPECT_EQ(shape[1], 2u);
  EXPECT_EQ(shape[0], sp.Ids(splits::kTrain, splits::kForget).size());
  EXPECT_EQ(dir.info()["store"]["content_hash"], HexDigest(store_->manifest().content_hash));
  EXPECT_EQ(dir.info()["boundary"]["members"], sp.boundary.members.size());
  auto reopened = dir.OpenStore();
  EXPECT_EQ(reopened->num_episodes(), store_->num_episodes());
  EXPECT_NE(ErrorOf([&] { dir.OpenStore(kFixture / "dupstore"); }).find("made from a store with content hash"),
            std::string::npos);
  const json stats = splits::SplitStats(dir, *store_);
  EXPECT_EQ(stats["counts"], dir.info()["counts"]);
  EXPECT_EQ(stats["instructions"]["forget"]["top"][0]["episodes"].get<int>() > 0, true);
  testing::FlipByte(out / "ids/val/retain.json", 3);
  EXPECT_NE(ErrorOf([&] { splits::SplitsDir::Open(out); }).find("ids/val/retain.json does not match its hash"),
            std::string::npos);
}

// A refiner's record travels with the splits (hashed like every file) and the report shows it;
// an episode the store does not have is an error naming the file.
TEST_F(SplitsTest, RefinementIsWrittenHashedAndReported) {
  const splits::Request r = splits::LoadRequest(kRequests / "tabletop_blue.yaml");
  splits::Splits sp = splits::MakeSplits(*store_, r, {});
  const uint64_t added = sp.Ids(splits::kTrain, splits::kForget).at(0);
  const uint64_t flagged = sp.Ids(splits::kTrain, splits::kForget).at(1);
  splits::Refinement refinement;
  refinement.by = "test";
  refinement.method = "hand";
  refinement.rule = "by hand";
  refinement.threshold = 0.25;
  refinement.pool_median = 0.0;
  refinement.added = {{added, 0.5, 1}};
  refinement.flagged = {{flagged, -0.5, 9}};
  refinement.scores = {{0.3, -0.5}, {0.5, 0.1, -0.2}};
  sp.refinement = refinement;
  const fs::path out = tmp_.path() / "refined";
  splits::WriteSplits(*store_, r, sp, out);
  const splits::SplitsDir dir = splits::SplitsDir::Open(out);
  EXPECT_EQ(dir.info()["refinement"], "refinement.json");
  const json written = json::parse(ReadAll(out / "refinement.json"));
  EXPECT_EQ(written, ToJson(refinement));
  EXPECT_EQ(written["added"][0]["episode"], added);
  EXPECT_EQ(written["scores"]["candidates"].size(), 3u);
  // The typed reader reads what the writer wrote, and names the file and field of a bad one.
  const splits::Refinement back = splits::Refinement::Read(out / "refinement.json");
  EXPECT_EQ(back.flagged.at(0).rank, 9u);
  EXPECT_EQ(back.threshold, std::optional<double>(0.25));
  std::ofstream(tmp_.path() / "bad_refinement.json") << R"({"by": "test", "method": "hand"})";
  EXPECT_NE(ErrorOf([&] {
              splits::Refinement::Read(tmp_.path() / "bad_refinement.json");
            }).find("bad_refinement.json: missing \"settings\""),
            std::string::npos);
  bool listed = false;
  for (const auto& f : dir.info()["files"]) listed |= f["name"] == "refinement.json";
  EXPECT_TRUE(listed);
  splits::WriteReport(dir, *store_, tmp_.path() / "refined.html", {});
  const std::string page = ReadAll(tmp_.path() / "refined.html");
  EXPECT_NE(page.find("\"refined\":\"added\""), std::string::npos);
  EXPECT_NE(page.find("\"refined\":\"flagged\""), std::string::npos);
  EXPECT_NE(page.find("\"rule\":\"by hand\""), std::string::npos);

  // Splits without a refiner have no such file and no key; their report has no refinement data.
  splits::Splits plain = splits::MakeSplits(*store_, r, {});
  splits::WriteSplits(*store_, r, plain, tmp_.path() / "plain");
  EXPECT_FALSE(fs::exists(tmp_.path() / "plain/refinement.json"));
  EXPECT_FALSE(splits::SplitsDir::Open(tmp_.path() / "plain").info().contains("refinement"));
  splits::WriteReport(splits::SplitsDir::Open(tmp_.path() / "plain"), *store_, tmp_.path() / "plain.html", {});
  EXPECT_NE(ReadAll(tmp_.path() / "plain.html").find("\"refinement\":null"), std::string::npos);

  sp.refinement->added[0].episode = store_->num_episodes() + 5;
  splits::WriteSplits(*store_, r, sp, out);
  EXPECT_NE(ErrorOf([&] {
              splits::WriteReport(splits::SplitsDir::Open(out), *store_, tmp_.path() / "bad.html", {});
            }).find("refinement.json: episode"),
            std::string::npos);
  EXPECT_FALSE(fs::exists(tmp_.path() / "bad.html"));
}

TEST(Npy, RoundTripAndBadFiles) {
  testing::TempDir tmp;
  const std::vector<int64_t> v = {1, -2, 3, 1LL << 40, 5, 6};
  std::ofstream(tmp.path() / "a.npy", std::ios::binary) << NpyInt64(v, {3, 2});
  std::vector<size_t> shape;
  EXPECT_EQ(ReadNpyInt64(tmp.path() / "a.npy", &shape), v);
  EXPECT_EQ(shape, (std::vector<size_t>{3, 2}));
  const std::string bytes = NpyInt64({}, {0});
  EXPECT_EQ(bytes.size() % 64, 0u);  // header padded so the data is aligned
  std::ofstream(tmp.path() / "e.npy", std::ios::binary) << bytes;
  EXPECT_TRUE(ReadNpyInt64(tmp.path() / "e.npy", &shape).empty());
  EXPECT_EQ(shape, (std::vector<size_t>{0}));
  std::string cut = NpyInt64(v, {6});
  cut.resize(cut.size() - 3);
  std::ofstream(tmp.path() / "c.npy", std::ios::binary) << cut;
  EXPECT_THROW(ReadNpyInt64(tmp.path() / "c.npy"), Error);
  std::ofstream(tmp.path() / "x.npy", std::ios::binary) << "not numpy";
  EXPECT_THROW(ReadNpyInt64(tmp.path() / "x.npy"), Error);
  EXPECT_THROW(NpyInt64(v, {4}), Error);
}

}  // namespace
}  // namespace vlaf
