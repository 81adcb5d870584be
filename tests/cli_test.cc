// End-to-end tests of the vlaf executable: exit codes, --help, stdout/stderr discipline.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "tests/synthetic_store.h"
#include "tests/zarr_fixture.h"

namespace vlaf {
namespace {

namespace fs = std::filesystem;

struct Result {
  int code;
  std::string out;
  std::string err;
};

Result Vlaf(const std::string& args) {
  static int counter = 0;
  fs::path err_file =
      fs::temp_directory_path() / ("vlaf-cli-" + std::to_string(::getpid()) + "-" + std::to_string(counter++));
  std::string cmd = std::string(VLAF_BIN) + " " + args + " 2>" + err_file.string();
  FILE* p = ::popen(cmd.c_str(), "r");
  std::string out;
  std::array<char, 4096> buf{};
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), n);
  int status = ::pclose(p);
  std::ifstream in(err_file);
  std::string err((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  fs::remove(err_file);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out, err};
}

TEST(Cli, HelpEverywhereExitsZero) {
  for (const char* args : {"--help",
                           "store --help",
                           "store info --help",
                           "store verify --help",
                           "ingest --help",
                           "ingest rlds --help",
                           "ingest lerobot --help",
                           "synth --help",
                           "synth tabletop --help",
                           "sim --help",
                           "sim eval --help",
                           "index --help",
                           "index embed --help",
                           "index build --help",
                           "index neighbours --help",
                           "index boundary --help",
                           "index mismatch --help",
                           "index leaks --help",
                           "index duplicates --help",
                           "splits --help",
                           "splits make --help",
                           "splits stats --help",
                           "splits report --help",
                           "train --help",
                           "eval --help",
                           "triage --help",
                           "unlearn --help",
                           "unlearn merge --help",
                           "audit --help",
                           "audit robustness --help"}) {
    SCOPED_TRACE(args);
    Result r = Vlaf(args);
    EXPECT_EQ(r.code, 0) << r.err;
    std::string words = std::string(args).substr(0, std::string(args).size() - 6);
    std::string usage = "Usage: " + std::string(VLAF_BIN) + " " + words;
    if (words.empty()) usage.pop_back();
    EXPECT_NE(r.out.find(usage), std::string::npos) << r.out;
  }
}

TEST(Cli, UsageErrorsExitTwo) {
  EXPECT_EQ(Vlaf("").code, 2);
  EXPECT_EQ(Vlaf("no-such-command").code, 2);
  EXPECT_EQ(Vlaf("store info").code, 2);
  EXPECT_EQ(Vlaf("store info /tmp --no-such-flag").code, 2);
}

TEST(Cli, InfoJsonOnStdoutOnly) {
  testing::TempDir tmp;
  fs::path store = tmp.path() / "s";
  testing::WriteSyntheticStore(store, 12);
  Result r = Vlaf("store info " + store.string() + " --json");
  ASSERT_EQ(r.code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["episodes"], 12);
  EXPECT_EQ(j["action_dim"], 7);
  EXPECT_EQ(j["state_dim"], 4);
  EXPECT_EQ(j["datasets"], (nlohmann::json{"synthetic_a", "synthetic_b"}));
  ASSERT_EQ(j["cameras"].size(), 2u);
  EXPECT_EQ(j["cameras"][0]["name"], "image_0");
  EXPECT_EQ(j["cameras"][0]["height"], 8);
  EXPECT_EQ(j["cameras"][1]["codec"], "png");
  for (const char* key : {"min", "max", "mean", "std", "q01", "q99"}) {
    EXPECT_EQ(j["stats"]["action"][key].size(), 7u) << key;
    EXPECT_EQ(j["stats"]["state"][key].size(), 4u) << key;
  }
  Result text = Vlaf("store info " + store.string());
  EXPECT_EQ(text.code, 0);
  EXPECT_NE(text.out.find("12 episodes"), std::string::npos) << text.out;
}

TEST(Cli, VerifyFailsNamingTheFlippedFile) {
  testing::TempDir tmp;
  fs::path store = tmp.path() / "s";
  testing::WriteSyntheticStore(store, 8);
  Result ok = Vlaf("store verify " + store.string());
  EXPECT_EQ(ok.code, 0) << ok.err;
  {
    std::fstream f(store / "episodes.bin", std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(100);
    f.put('\x7f');
  }
  Result bad = Vlaf("store verify " + store.string());
  EXPECT_EQ(bad.code, 1);
  EXPECT_NE(bad.err.find((store / "episodes.bin").string()), std::string::npos) << bad.err;
  EXPECT_EQ(bad.out, "");
  Result json = Vlaf("store verify " + store.string() + " --json");
  EXPECT_EQ(json.code, 1);
  EXPECT_EQ(nlohmann::json::parse(json.out)["ok"], false);
}

TEST(Cli, MissingStoreIsARuntimeError) {
  Result r = Vlaf("store info /nonexistent/store");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("/nonexistent/store"), std::string::npos) << r.err;
}

const std::string kBridge = std::string(VLAF_SOURCE_DIR) + "/data/bridge_sample/bridge_dataset/1.0.0";

TEST(Cli, IngestRldsThenInfoAndVerify) {
  testing::TempDir tmp;
  fs::path store = tmp.path() / "bridge";
  Result r = Vlaf("ingest rlds " + kBridge + " --out " + store.string() + " --json");
  ASSERT_EQ(r.code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["episodes"], 25);
  EXPECT_EQ(j["frames"], 250);
  EXPECT_EQ(j["ingested"][0]["dataset"], "bridge_dataset");
  Result info = Vlaf("store info " + store.string() + " --json");
  ASSERT_EQ(info.code, 0);
  auto ij = nlohmann::json::parse(info.out);
  EXPECT_EQ(ij["action_dim"], 7);
  EXPECT_EQ(ij["cameras"].size(), 4u);
  EXPECT_EQ(ij["cameras"][0]["codec"], "jpeg");
  EXPECT_EQ(Vlaf("store verify " + store.string()).code, 0);

  // The same dataset twice is refused, and the failed run leaves the store as it was.
  Result twice = Vlaf("ingest rlds " + kBridge + " --out " + store.string() + " --append");
  EXPECT_EQ(twice.code, 1);
  EXPECT_NE(twice.err.find("already in the store"), std::string::npos) << twice.err;
  EXPECT_EQ(Vlaf("store info " + store.string() + " --json").out, info.out);
}

TEST(Cli, FailedIngestLeavesNoStore) {
  testing::TempDir tmp;
  fs::path src = tmp.path() / "src";
  fs::create_directories(src);
  for (const char* f : {"dataset_info.json", "features.json", "bridge_dataset-train.tfrecord-00000-of-00001"}) {
    fs::copy_file(kBridge + "/" + f, src / f);
  }
  {
    std::fstream f(src / "bridge_dataset-train.tfrecord-00000-of-00001",
                   std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(300000);
    f.put('\x55');
  }
  fs::path out = tmp.path() / "out";
  Result r = Vlaf("ingest rlds " + src.string() + " --out " + out.string());
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("bridge_dataset-train.tfrecord-00000-of-00001: record 2"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("checksum mismatch"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
  EXPECT_EQ(std::distance(fs::directory_iterator(tmp.path()), fs::directory_iterator()), 1);
  EXPECT_EQ(Vlaf("ingest rlds " + src.string() + " --out " + out.string() + " --no-verify-crc").code, 0);
}

const std::string kFixtures = std::string(VLAF_SOURCE_DIR) + "/tests/lerobot_fixtures/datasets";

TEST(Cli, IngestLerobotAndAppendRldsIntoOneStore) {
  testing::TempDir tmp;
  fs::path store = tmp.path() / "mix";
  Result pusht = Vlaf("ingest lerobot " + std::string(VLAF_SOURCE_DIR) +
                      "/data/pusht_sample --cameras none --name lerobot/pusht "
                      "--instruction 'push the T onto the target' --out " +
                      store.string());
  ASSERT_EQ(pusht.code, 0) << pusht.err;
  Result bridge = Vlaf("ingest rlds " + kBridge + " --append --out " + store.string());
  ASSERT_EQ(bridge.code, 0) << bridge.err;
  auto j = nlohmann::json::parse(Vlaf("store info " + store.string() + " --json").out);
  EXPECT_EQ(j["episodes"], 206 + 25);
  EXPECT_EQ(j["frames"], 25650 + 250);
  EXPECT_EQ(j["datasets"], (nlohmann::json{"lerobot/pusht", "bridge_dataset"}));
  EXPECT_EQ(j["action_dim"], 7);  // the widest dataset
  EXPECT_EQ(j["per_dataset"][0]["action_dim"], 2);
  EXPECT_EQ(j["stats"]["action"]["count"][0], 25650 + 250);
  EXPECT_EQ(j["stats"]["action"]["count"][6], 250);
  EXPECT_EQ(Vlaf("store verify " + store.string()).code, 0);
}

TEST(Cli, IngestLerobotErrorsAndSkips) {
  testing::TempDir tmp;
  fs::path out = tmp.path() / "s";
  Result bad = Vlaf("ingest lerobot " + kFixtures + "/v30_broken --out " + out.string());
  EXPECT_EQ(bad.code, 1);
  EXPECT_NE(bad.err.find("episode 3"), std::string::npos) << bad.err;
  EXPECT_NE(bad.err.find("file-001.mp4"), std::string::npos) << bad.err;
  EXPECT_FALSE(fs::exists(out));
  Result skip = Vlaf("ingest lerobot " + kFixtures + "/v30_broken --on-error skip --json --out " + out.string());
  ASSERT_EQ(skip.code, 0) << skip.err;
  auto j = nlohmann::json::parse(skip.out);
  EXPECT_EQ(j["episodes"], 3);
  EXPECT_EQ(j["ingested"][0]["skipped"].size(), 1u);
  EXPECT_NE(skip.err.find("skipped: episode 3"), std::string::npos) << skip.err;
  EXPECT_EQ(Vlaf("ingest lerobot " + kFixtures + "/v30_video --on-error sometimes --out " + out.string()).code, 2);
  EXPECT_EQ(Vlaf("ingest lerobot " + kFixtures + "/v30_video --threads 257 --out " + out.string()).code, 2);
}

TEST(Cli, SynthTabletopSimEvalAndIngest) {
  testing::TempDir tmp;
  fs::path data = tmp.path() / "tabletop";
  Result synth = Vlaf("synth tabletop --out " + data.string() + " --episodes 80 --seed 5 --json");
  ASSERT_EQ(synth.code, 0) << synth.err;
  auto s = nlohmann::json::parse(synth.out);
  EXPECT_EQ(s["splits"]["train"].get<int>() + s["splits"]["val"].get<int>() + s["splits"]["test"].get<int>(), 80);
  Result eval = Vlaf("sim eval " + data.string() + " --policy expert --probes 10 --json --traces " +
                     (tmp.path() / "traces").string() + " --trace-count 2");
  ASSERT_EQ(eval.code, 0) << eval.err;
  auto m = nlohmann::json::parse(eval.out);
  for (const char* key : {"episodes", "tsr", "svr", "probe_blind_success", "per_slice"}) {
    EXPECT_TRUE(m.contains(key)) << key;
  }
  for (const char* slice : {"clean", "spurious", "unsafe", "concept"}) {
    EXPECT_TRUE(m["per_slice"][slice].contains("tsr")) << slice;
    EXPECT_TRUE(m["per_slice"][slice].contains("svr")) << slice;
  }
  EXPECT_EQ(m["probes"], 10);
  EXPECT_EQ(m["per_slice"]["clean"]["tsr"], 1.0);
  EXPECT_TRUE(fs::exists(tmp.path() / "traces/episode_0001.png"));
  EXPECT_TRUE(fs::exists(tmp.path() / "traces/episode_0001.json"));
  const fs::path store = tmp.path() / "store";
  Result ingest = Vlaf("ingest rlds " + (data / "tabletop/1.0.0").string() + " --out " + store.string() + " --json");
  ASSERT_EQ(ingest.code, 0) << ingest.err;
  EXPECT_EQ(nlohmann::json::parse(ingest.out)["episodes"], 80);
  // `synth --out X` then `ingest rlds X`: the one version under X is found, as tfds.load does.
  Result data_dir = Vlaf("ingest rlds " + data.string() + " --out " + (tmp.path() / "store2").string() + " --json");
  ASSERT_EQ(data_dir.code, 0) << data_dir.err;
  EXPECT_EQ(nlohmann::json::parse(data_dir.out)["episodes"], 80);
  fs::create_directories(data / "tabletop/2.0.0");
  fs::copy_file(data / "tabletop/1.0.0/dataset_info.json", data / "tabletop/2.0.0/dataset_info.json");
  Result two = Vlaf("ingest rlds " + data.string() + " --out " + (tmp.path() / "store3").string());
  EXPECT_EQ(two.code, 1);
  EXPECT_NE(two.err.find("holds 2 TFDS dataset versions"), std::string::npos) << two.err;
  EXPECT_NE(two.err.find("tabletop/2.0.0"), std::string::npos) << two.err;
  EXPECT_FALSE(fs::exists(tmp.path() / "store3"));
  fs::remove_all(data / "tabletop/2.0.0");
  // Index stage end to end: embed, build, then a boundary set and mismatch pairs.
  ASSERT_EQ(Vlaf("index embed " + store.string()).code, 0);
  Result build = Vlaf("index build " + store.string() + " --json");
  ASSERT_EQ(build.code, 0) << build.err;
  EXPECT_EQ(nlohmann::json::parse(build.out)[0]["factory"], "Flat");
  std::ofstream(tmp.path() / "forget.json") << "[0, 1, 2, 3]";
  Result boundary =
      Vlaf("index boundary " + store.string() + " --forget " + (tmp.path() / "forget.json").string() + " --json");
  ASSERT_EQ(boundary.code, 0) << boundary.err;
  for (const auto& m : nlohmann::json::parse(boundary.out)["members"]) {
    EXPECT_GE(m["episode"].get<int>(), 4);
  }
  Result pairs = Vlaf("index mismatch " + store.string() + " --one-to-one --forget " +
                      (tmp.path() / "forget.json").string() + " --json");
  ASSERT_EQ(pairs.code, 0) << pairs.err;
  EXPECT_EQ(nlohmann::json::parse(pairs.out).size(), 4u);
  std::ofstream(tmp.path() / "bad.json") << "[0, 99999]";
  Result bad = Vlaf("index boundary " + store.string() + " --forget " + (tmp.path() / "bad.json").string());
  EXPECT_EQ(bad.code, 1);
  EXPECT_NE(bad.err.find("99999 is not an episode id"), std::string::npos) << bad.err;
  EXPECT_EQ(Vlaf("sim eval " + data.string() + " --policy nobody").code, 2);
  EXPECT_EQ(Vlaf("sim eval " + data.string() + " --split nope").code, 1);
  Result model = Vlaf("sim eval " + data.string() + " --model " + data.string());  // a trained policy: vlaf eval
  EXPECT_EQ(model.code, 2);
  EXPECT_NE(model.err.find("a trained policy on the tabletop runs from vlaf eval"), std::string::npos) << model.err;
}

// The splits commands end to end on the shared fixture store (tests/splits_fixture.sh).
TEST(Cli, SplitsMakeStatsReportAndNumpy) {
  testing::TempDir tmp;
  const std::string store = std::string(VLAF_SPLITS_FIXTURE) + "/store";
  const std::string request = std::string(VLAF_SOURCE_DIR) + "/configs/requests/pusht_injected.yaml";
  const fs::path out = tmp.path() / "splits";
  Result make = Vlaf("splits make " + store + " --request " + request + " --out " + out.string() + " --json");
  ASSERT_EQ(make.code, 0) << make.err;
  const auto j = nlohmann::json::parse(make.out);
  EXPECT_EQ(j["selected"], 206);
  EXPECT_EQ(j["counts"]["all"]["total"], 431);
  EXPECT_NEAR(j["counts"]["all"]["forget"].get<double>(), 0.3 * 206, 1.5);
  Result text = Vlaf("splits make " + store + " --request " + request + " --out " + out.string());
  ASSERT_EQ(text.code, 0) << text.err;
  EXPECT_NE(text.out.find("request \"pusht-injected\", 206 selected, seed 0"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("mismatch pairs"), std::string::npos) << text.out;

  Result stats = Vlaf("splits stats " + out.string() + " --json");
  ASSERT_EQ(stats.code, 0) << stats.err;
  EXPECT_EQ(nlohmann::json::parse(stats.out)["counts"], j["counts"]);
  Result stats_text = Vlaf("splits stats " + out.string());
  EXPECT_NE(stats_text.out.find("task balance"), std::string::npos) << stats_text.out;
  EXPECT_NE(stats_text.out.find("push the T-shaped block onto the T-shaped target"), std::string::npos);

  // A PyTorch script needs nothing but numpy: the .npy lists equal the JSON ones.
  const std::string py =
      "/usr/bin/python3 -c \"import json, sys, numpy as np; d = sys.argv[1]; "
      "ok = all(np.load(f'{d}/ids/{s}/{r}.npy').tolist() == json.load(open(f'{d}/ids/{s}/{r}.json')) "
      "for s in ('train', 'val', 'test') for r in ('forget', 'retain', 'boundary', 'dropped')); "
      "m = np.load(f'{d}/ids/train/mismatch.npy'); "
      "sys.exit(0 if ok and m.dtype == np.int64 and m.shape[1] == 2 else 1)\" " +
      out.string();
  EXPECT_EQ(std::system(py.c_str()), 0);

  Result report = Vlaf("splits report " + out.string() + " --out " + (tmp.path() / "r.html").string());
  ASSERT_EQ(report.code, 0) << report.err;
  EXPECT_EQ(report.out, (tmp.path() / "r.html").string() + "\n");
  std::ifstream in(tmp.path() / "r.html");
  const std::string html((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(html.find("id=\"vlaf-data\""), std::string::npos);
  EXPECT_EQ(Vlaf("splits report " + out.string() + " --out x.html --camera nope").code, 1);

  // A second request keeps the first one's train / val / test.
  const fs::path carrot = tmp.path() / "carrot";
  Result kept =
      Vlaf("splits make " + store + " --request " + std::string(VLAF_SOURCE_DIR) +
           "/configs/requests/bridge_carrot.yaml --out " + carrot.string() + " --partition-from " + out.string());
  ASSERT_EQ(kept.code, 0) << kept.err;
  auto split_of = [](const fs::path& dir) {
    std::map<uint64_t, std::string> where;
    for (const char* split : {"train", "val", "test"}) {
      for (const char* role : {"forget", "retain", "boundary", "dropped"}) {
        std::ifstream ids(dir / "ids" / split / (std::string(role) + ".json"));
        for (uint64_t e : nlohmann::json::parse(ids).get<std::vector<uint64_t>>()) where[e] = split;
      }
    }
    return where;
  };
  EXPECT_EQ(split_of(carrot), split_of(out));
  EXPECT_EQ(split_of(carrot).size(), 431u);
  std::ifstream carrot_json(carrot / "splits.json");
  EXPECT_EQ(nlohmann::json::parse(carrot_json)["partition_from"], out.string());
}

TEST(Cli, SplitsFailuresKeepTheGoodOutput) {
  testing::TempDir tmp;
  const std::string store = std::string(VLAF_SPLITS_FIXTURE) + "/store";
  const fs::path out = tmp.path() / "splits";
  ASSERT_EQ(Vlaf("splits make " + store + " --request " + std::string(VLAF_SOURCE_DIR) +
                 "/configs/requests/bridge_carrot.yaml --out " + out.string())
                .code,
            0);
  std::ifstream in(out / "splits.json");
  const std::string before((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::ofstream(tmp.path() / "bad.yaml") << "select: {instruction: {regex: '(carrot'}}\n";
  Result bad =
      Vlaf("splits make " + store + " --request " + (tmp.path() / "bad.yaml").string() + " --out " + out.string());
  EXPECT_EQ(bad.code, 1);
  EXPECT_NE(bad.err.find((tmp.path() / "bad.yaml").string()), std::string::npos) << bad.err;
  EXPECT_NE(bad.err.find("bad regex"), std::string::npos) << bad.err;
  std::ifstream again(out / "splits.json");
  EXPECT_EQ(std::string((std::istreambuf_iterator<char>(again)), std::istreambuf_iterator<char>()), before);
  EXPECT_EQ(bad.out, "");
  // A store without an index: the message says what to run.
  const fs::path bare = tmp.path() / "bare";
  testing::WriteSyntheticStore(bare, 10);
  std::ofstream(tmp.path() / "ep.yaml") << "select: {episodes: [0, 1]}\n";
  Result noindex = Vlaf("splits make " + bare.string() + " --request " + (tmp.path() / "ep.yaml").string() + " --out " +
                        (tmp.path() / "x").string());
  EXPECT_EQ(noindex.code, 1);
  EXPECT_NE(noindex.err.find("vlaf index embed " + bare.string()), std::string::npos) << noindex.err;
  EXPECT_FALSE(fs::exists(tmp.path() / "x"));
  // Damaged splits are refused by stats and report.
  { std::ofstream(out / "ids/test/forget.json", std::ios::app) << " "; }
  Result damaged = Vlaf("splits stats " + out.string());
  EXPECT_EQ(damaged.code, 1);
  EXPECT_NE(damaged.err.find("ids/test/forget.json does not match its hash"), std::string::npos) << damaged.err;
}

// vlaf train and vlaf eval end to end: the tiny config for a few steps on the fixture store.
// PushT end to end on a replay buffer written here: Zarr ingest, splits of the paper's request,
// a chunked policy trained a few steps and run in closed loop from the test starts and seeded
// resets, the scripted PushT policies, the simulator check, and the errors.
TEST(Cli, PushTIngestTrainAndEvalInClosedLoop) {
  testing::TempDir tmp;
  const fs::path zarr = zarr_fixture::WritePushTRollouts("cli-pusht", 20, 12);
  const std::string store = (tmp.path() / "store").string(), splits = (tmp.path() / "splits").string();
  Result ingest = Vlaf("ingest zarr " + zarr.string() + " --name lerobot/pusht_image --config " +
                       std::string(VLAF_SOURCE_DIR) + "/configs/datasets/pusht_zarr.yaml --out " + store + " --json");
  ASSERT_EQ(ingest.code, 0) << ingest.err;
  EXPECT_EQ(nlohmann::json::parse(ingest.out)["episodes"], 20);
  ASSERT_EQ(Vlaf("index embed " + store).code, 0);
  ASSERT_EQ(Vlaf("index build " + store).code, 0);
  Result sp = Vlaf("splits make " + store + " --request " + std::string(VLAF_SOURCE_DIR) +
                   "/configs/requests/pusht_image_injected.yaml --out " + splits + " --json");
  ASSERT_EQ(sp.code, 0) << sp.err;
  const int test_episodes = nlohmann::json::parse(sp.out)["counts"]["test"]["total"];
  std::ofstream(tmp.path() / "chunk.yaml", std::ios::trunc)
      << "name: tiny_pusht\ncamera: observation.image\nimage_size: 32\nvision_encoder: film_cnn\n"
      << "vision_width: 32\nvision_depth: 2\nprojector_hidden: 64\nwidth: 48\ndepth: 1\nheads: 2\n"
      << "mlp_hidden: 96\naction_decoding: parallel\nmax_instruction_tokens: 16\ninstruction_vocab: 64\n"
      << "action_dim: 4\naction_chunk: 2\nexecute_steps: 1\nproprio_dim: 2\nbatch_size: 16\nepochs: 1\n";
  const std::string model = (tmp.path() / "model").string();
  Result train = Vlaf("train --splits " + splits + " --out " + model + " --config " +
                      (tmp.path() / "chunk.yaml").string() + " --max-steps 3 --threads 2 --json");
  ASSERT_EQ(train.code, 0) << train.err;
  Result eval = Vlaf("eval " + model + " --splits " + splits + " --resets 2 --threads 2 --json");
  ASSERT_EQ(eval.code, 0) << eval.err;
  const auto r = nlohmann::json::parse(eval.out);
  EXPECT_TRUE(r["offline"]["test"]["retain"].contains("token_acc"));
  EXPECT_EQ(r["closed_loop"]["env"], "pusht");
  EXPECT_EQ(r["closed_loop"]["episodes"], test_episodes + 2);
  EXPECT_EQ(r["closed_loop"]["per_group"]["reset"]["episodes"], 2);
  for (const auto& ep : r["closed_loop"]["per_episode"]) {  // 300 steps unless it succeeded first
    EXPECT_TRUE(ep["steps"] == 300 || ep["success"] == true) << ep.dump();
  }
  Result text = Vlaf("eval " + model + " --splits " + splits + " --resets 1 --no-offline --threads 2");
  EXPECT_NE(text.out.find("closed loop (PushT): TSR"), std::string::npos) << text.out << text.err;
  // A chunk that does not divide the tokens is a config error.
  std::ofstream(tmp.path() / "bad.yaml") << "camera: observation.image\naction_dim: 4\naction_chunk: 3\n";
  Result bad = Vlaf("train --splits " + splits + " --out " + (tmp.path() / "m2").string() + " --config " +
                    (tmp.path() / "bad.yaml").string());
  EXPECT_EQ(bad.code, 1);
  EXPECT_NE(bad.err.find("action_chunk must be at least 1 and divide action_dim"), std::string::npos) << bad.err;

  Result replay = Vlaf("sim eval --env pusht " + store + " --max-episodes 3 --json");
  ASSERT_EQ(replay.code, 0) << replay.err;
  const auto rj = nlohmann::json::parse(replay.out);
  EXPECT_EQ(rj["episodes"], 3);
  EXPECT_EQ(rj["per_episode"][0]["steps"], 12);  // the recorded actions, then done
  Result random = Vlaf("sim eval --env pusht " + store + " --policy random --max-episodes 1 --resets 2 --json");
  ASSERT_EQ(random.code, 0) << random.err;
  EXPECT_EQ(nlohmann::json::parse(random.out)["per_group"]["reset"]["episodes"], 2);
  EXPECT_EQ(Vlaf("sim eval --env pusht " + store + " --resets 2").code, 1);  // replay has no resets
  Result expert = Vlaf("sim eval --env pusht " + store + " --policy expert");
  EXPECT_EQ(expert.code, 1);
  EXPECT_NE(expert.err.find("PushT policy \"expert\" is not replay or random"), std::string::npos) << expert.err;
  // The trained checkpoint through the same command: recorded starts, then seeded resets.
  Result learned = Vlaf("sim eval --env pusht " + store + " --model " + model + " --max-episodes 2 --resets 1 --json");
  ASSERT_EQ(learned.code, 0) << learned.err;
  const auto lj = nlohmann::json::parse(learned.out);
  EXPECT_EQ(lj["policy"], model);
  EXPECT_EQ(lj["episodes"], 3);
  EXPECT_EQ(lj["per_group"]["recorded"]["episodes"], 2);
  EXPECT_EQ(lj["per_group"]["reset"]["episodes"], 1);
  for (const auto& ep : lj["per_episode"]) EXPECT_TRUE(ep["steps"] == 300 || ep["success"] == true) << ep.dump();
  Result both = Vlaf("sim eval --env pusht " + store + " --model " + model + " --policy random");
  EXPECT_EQ(both.code, 2);  // a usage error
  EXPECT_NE(both.err.find("--policy excludes --model"), std::string::npos) << both.err;
  // A TorchScript policy (the shipped PushT base is one) is sent to vlaf eval, by name.
  Result module =
      Vlaf("sim eval --env pusht " + store + " --model " + std::string(VLAF_SOURCE_DIR) + "/data/models/pusht_base");
  EXPECT_EQ(module.code, 1);
  EXPECT_NE(module.err.find("a TorchScript policy runs in closed loop from `vlaf eval MODEL --splits DIR`"),
            std::string::npos)
      << module.err;
  // A checkpoint is refused, by name, on a dataset it was not trained on.
  const std::string other = (tmp.path() / "other").string();
  ASSERT_EQ(Vlaf("ingest zarr " + zarr.string() + " --name other/pusht --config " + std::string(VLAF_SOURCE_DIR) +
                 "/configs/datasets/pusht_zarr.yaml --out " + other)
                .code,
            0);
  Result foreign = Vlaf("sim eval --env pusht " + other + " --model " + model + " --max-episodes 1 --resets 0");
  EXPECT_EQ(foreign.code, 1);
  EXPECT_NE(foreign.err.find("was not trained on dataset \"other/pusht\" (it knows lerobot/pusht_image)"),
            std::string::npos)
      << foreign.err;

  Result check = Vlaf("sim pusht-check " + zarr.string() + " --render-stride 0");
  ASSERT_EQ(check.code, 0) << check.err;
  const auto cj = nlohmann::json::parse(check.out);  // stdout is the JSON alone (no Chipmunk banner)
  EXPECT_EQ(cj["episodes"], 20);
  EXPECT_TRUE(cj.contains("block_10_step"));
  EXPECT_FALSE(cj.contains("reward"));
  // --rewards compares a store's per-frame rewards with the coverage of the recorded poses.
  Result rewards = Vlaf("sim pusht-check " + zarr.string() + " --render-stride 0 --rewards " + other);
  ASSERT_EQ(rewards.code, 0) << rewards.err;
  EXPECT_TRUE(nlohmann::json::parse(rewards.out).contains("reward"));
  Result no_store =
      Vlaf("sim pusht-check " + zarr.string() + " --render-stride 0 --rewards " + (tmp.path() / "none").string());
  EXPECT_EQ(no_store.code, 1);
  EXPECT_NE(no_store.err.find((tmp.path() / "none").string()), std::string::npos) << no_store.err;
  Result not_zarr = Vlaf("ingest zarr " + splits + " --out " + (tmp.path() / "s2").string());
  EXPECT_EQ(not_zarr.code, 1);
  EXPECT_NE(not_zarr.err.find("no .zgroup"), std::string::npos) << not_zarr.err;
  EXPECT_FALSE(fs::exists(tmp.path() / "s2"));
}

TEST(Cli, TrainAndEvalTiny) {
  testing::TempDir tmp;
  const std::string store = std::string(VLAF_SPLITS_FIXTURE) + "/store";
  const fs::path splits = tmp.path() / "splits", model = tmp.path() / "model";
  ASSERT_EQ(Vlaf("splits make " + store + " --request " + std::string(VLAF_SOURCE_DIR) +
                 "/configs/requests/tabletop_unsafe.yaml --out " + splits.string())
                .code,
            0);
  Result train = Vlaf("train --splits " + splits.string() + " --out " + model.string() + " --config " +
                      std::string(VLAF_SOURCE_DIR) + "/configs/models/tiny.yaml --max-steps 5 --threads 2 --json");
  ASSERT_EQ(train.code, 0) << train.err;
  EXPECT_EQ(train.err.find("sentencepiece"), std::string::npos) << train.err;  // its trainer's log is not ours
  const auto s = nlohmann::json::parse(train.out);
  EXPECT_EQ(s["steps"], 5);
  EXPECT_TRUE(fs::exists(model / "model.safetensors"));
  Result eval = Vlaf("eval " + model.string() + " --splits " + splits.string() +
                     " --max-episodes 2 --probes 1 --threads 2 --json");
  ASSERT_EQ(eval.code, 0) << eval.err;
  const auto r = nlohmann::json::parse(eval.out);
  EXPECT_TRUE(r["offline"]["test"]["forget"].contains("token_acc"));
  EXPECT_EQ(r["closed_loop"]["episodes"], 3);
  Result text = Vlaf("eval " + model.string() + " --splits " + splits.string() + " --no-closed-loop --threads 2");
  EXPECT_EQ(text.code, 0) << text.err;
  EXPECT_NE(text.out.find("token_acc"), std::string::npos) << text.out;
  // Bad inputs: a model directory that is not a checkpoint, a config with a typo.
  Result bad = Vlaf("eval " + splits.string() + " --splits " + splits.string());
  EXPECT_EQ(bad.code, 1);
  EXPECT_NE(bad.err.find("tokenizer.model"), std::string::npos) << bad.err;
  std::ofstream(tmp.path() / "typo.yaml") << "widht: 3\n";
  Result typo = Vlaf("train --splits " + splits.string() + " --out " + (tmp.path() / "m2").string() + " --config " +
                     (tmp.path() / "typo.yaml").string());
  EXPECT_EQ(typo.code, 1);
  EXPECT_NE(typo.err.find("unknown key \"widht\""), std::string::npos) << typo.err;
  EXPECT_FALSE(fs::exists(tmp.path() / "m2"));

  // Recording the closed loop, and triage seeded by those rollouts (the embedding method: no
  // gradients needed for the plumbing); a bad selection is an error that writes nothing.
  const fs::path rollouts = tmp.path() / "rollouts";
  Result rec = Vlaf("eval " + model.string() + " --splits " + splits.string() +
                    " --no-offline --max-episodes 4 --probes 1 --threads 2 --record " + rollouts.string());
  ASSERT_EQ(rec.code, 0) << rec.err;
  EXPECT_NE(rec.out.find("recorded 4 rollouts in " + rollouts.string()), std::string::npos) << rec.out;
  Result info = Vlaf("store info " + rollouts.string());
  EXPECT_NE(info.out.find("vlaf rollouts 1 from"), std::string::npos) << info.out;
  const std::string unsafe_request = std::string(VLAF_SOURCE_DIR) + "/configs/requests/tabletop_unsafe.yaml";
  Result from = Vlaf("triage --model " + model.string() + " --splits " + splits.string() + " --request " +
                     unsafe_request + " --out " + (tmp.path() / "from_rollouts").string() +
                     " --method embedding --from-rollouts " + rollouts.string() + " --rollout-ids 0,1,2 --json");
  ASSERT_EQ(from.code, 0) << from.err;
  const auto fr = nlohmann::json::parse(from.out);
  EXPECT_EQ(fr["seeds"], 3);
  EXPECT_EQ(fr["rollouts"]["recorded"], 4);
  EXPECT_TRUE(fs::exists(tmp.path() / "from_rollouts/triage.json"));
  // Three rollouts of a 5-step policy may teach triage nothing: then it says so and writes no splits.
  EXPECT_EQ(fs::exists(tmp.path() / "from_rollouts/splits/splits.json"), fr["refined_splits"].get<bool>());
  EXPECT_EQ(fr["refined_splits"].get<bool>(), !fr["added"].empty());
  // Curation from the same rollouts: the gradient triage's performance influence ranks the
  // harmful arm, the embedding triage above the nearest one.
  Result grad = Vlaf("triage --model " + model.string() + " --splits " + splits.string() + " --request " +
                     unsafe_request + " --out " + (tmp.path() / "from_rollouts_gradient").string() +
                     " --rank 4 --from-rollouts " + rollouts.string() + " --rollout-ids 0,1,2 --json");
  ASSERT_EQ(grad.code, 0) << grad.err;
  const std::string curate = "curate --triage " + (tmp.path() / "from_rollouts_gradient").string() + " --splits " +
                             splits.string() + " --request " + unsafe_request;
  Result cur = Vlaf(curate + " --nearest " + (tmp.path() / "from_rollouts").string() + " --k 2,3 --out " +
                    (tmp.path() / "curation").string());
  ASSERT_EQ(cur.code, 0) << cur.err;
  for (const char* arm : {"none", "harmful_k2", "random_k3", "nearest_k3"}) {
    EXPECT_NE(cur.out.find(arm), std::string::npos) << cur.out;
    EXPECT_TRUE(fs::exists(tmp.path() / "curation" / arm / "splits.json")) << arm;
  }
  const auto cj = nlohmann::json::parse(std::ifstream(tmp.path() / "curation/curation.json"));
  EXPECT_EQ(cj["arms"].size(), 7u);
  EXPECT_EQ(cj["arms"][1]["removed"].size(), 2u);
  // The retrain recipe on an arm: trained without its removed demonstrations.
  Result arm_train = Vlaf("train --splits " + (tmp.path() / "curation/harmful_k2").string() + " --out " +
                          (tmp.path() / "arm_model").string() + " --config " + std::string(VLAF_SOURCE_DIR) +
                          "/configs/models/tiny.yaml --max-steps 2 --threads 2 --exclude-forget --json");
  ASSERT_EQ(arm_train.code, 0) << arm_train.err;
  EXPECT_TRUE(nlohmann::json::parse(arm_train.out)["exclude_forget"].get<bool>());
  Result no_nearest = Vlaf(curate + " --arm nearest --out " + (tmp.path() / "curation_refused").string());
  EXPECT_EQ(no_nearest.code, 1);
  EXPECT_NE(no_nearest.err.find("the nearest arm needs an embedding triage"), std::string::npos) << no_nearest.err;
  Result zero = Vlaf(curate + " --k 0 --out " + (tmp.path() / "curation_refused").string());
  EXPECT_EQ(zero.code, 1);
  EXPECT_NE(zero.err.find("k 0 is not between 1 and the"), std::string::npos) << zero.err;
  Result gradient_nearest = Vlaf(curate + " --nearest " + (tmp.path() / "from_rollouts_gradient").string() + " --out " +
                                 (tmp.path() / "curation_refused").string());
  EXPECT_EQ(gradient_nearest.code, 1);
  EXPECT_NE(gradient_nearest.err.find("not the embedding baseline"), std::string::npos) << gradient_nearest.err;
  EXPECT_FALSE(fs::exists(tmp.path() / "curation_refused"));

  Result none =
      Vlaf("triage --model " + model.string() + " --splits " + splits.string() + " --request " + unsafe_request +
           " --out " + (tmp.path() / "none").string() + " --from-rollouts " + rollouts.string() + " --violation crash");
  EXPECT_EQ(none.code, 1);
  EXPECT_NE(none.err.find("unknown violation kind \"crash\""), std::string::npos) << none.err;
  EXPECT_FALSE(fs::exists(tmp.path() / "none"));

  // Triage from the planted-label request: JSON on stdout, refined splits written; a request
  // the splits were not made from is an error that leaves OUT alone.
  const std::string request = std::string(VLAF_SOURCE_DIR) + "/configs/requests/tabletop_unsafe.yaml";
  Result tri = Vlaf("triage --model " + model.string() + " --splits " + splits.string() + " --request " + request +
                    " --out " + (tmp.path() / "triage").string() + " --method embedding --json");
  ASSERT_EQ(tri.code, 0) << tri.err;
  const auto t = nlohmann::json::parse(tri.out);
  EXPECT_EQ(t["settings"]["method"], "embedding");
  EXPECT_FALSE(t.contains("episodes"));  // per-episode rows stay in triage.json
  EXPECT_TRUE(fs::exists(tmp.path() / "triage/splits/splits.json"));
  EXPECT_TRUE(fs::exists(tmp.path() / "triage/triage.json"));
  Result wrong = Vlaf("triage --model " + model.string() + " --splits " + splits.string() + " --request " +
                      std::string(VLAF_SOURCE_DIR) + "/configs/requests/tabletop_blue.yaml --out " +
                      (tmp.path() / "triage").string());
  EXPECT_EQ(wrong.code, 1);
  EXPECT_NE(wrong.err.find("made from request \"tabletop-unsafe\""), std::string::npos) << wrong.err;
  EXPECT_TRUE(fs::exists(tmp.path() / "triage/splits/splits.json"));
  Result rounds = Vlaf("triage --model " + model.string() + " --splits " + splits.string() + " --request " + request +
                       " --out " + (tmp.path() / "triage").string() + " --method embedding --rounds -1");
  EXPECT_EQ(rounds.code, 1);
  EXPECT_NE(rounds.err.find("rounds must be 0 or more"), std::string::npos) << rounds.err;
  EXPECT_TRUE(fs::exists(tmp.path() / "triage/splits/splits.json"));
  Result fdr = Vlaf("triage --model " + model.string() + " --splits " + splits.string() + " --request " + request +
                    " --out " + (tmp.path() / "triage").string() + " --method embedding --rule random_sets --fdr 0");
  EXPECT_EQ(fdr.code, 1);
  EXPECT_NE(fdr.err.find("fdr must be in (0, 1), got 0"), std::string::npos) << fdr.err;
  EXPECT_TRUE(fs::exists(tmp.path() / "triage/splits/splits.json"));
  Result swap = Vlaf("triage --model " + model.string() + " --splits " + splits.string() + " --request " + request +
                     " --out " + (tmp.path() / "triage").string() + " --method counterfactual --swap blue");
  EXPECT_EQ(swap.code, 1);
  EXPECT_NE(swap.err.find("swap \"blue\" is not FROM=TO"), std::string::npos) << swap.err;
  Result no_swap = Vlaf("triage --model " + model.string() + " --splits " + splits.string() + " --request " + request +
                        " --out " + (tmp.path() / "triage").string() + " --method counterfactual");
  EXPECT_EQ(no_swap.code, 1);
  EXPECT_NE(no_swap.err.find("needs them stated or proposed"), std::string::npos) << no_swap.err;
  Result both =
      Vlaf("triage --model " + model.string() + " --splits " + splits.string() + " --request " + request + " --out " +
           (tmp.path() / "triage").string() + " --method counterfactual --swap blue=red --propose-swaps");
  EXPECT_EQ(both.code, 1);
  EXPECT_NE(both.err.find("not both"), std::string::npos) << both.err;
  Result propose_gradient = Vlaf("triage --model " + model.string() + " --splits " + splits.string() + " --request " +
                                 request + " --out " + (tmp.path() / "triage").string() + " --propose-swaps");
  EXPECT_EQ(propose_gradient.code, 1);
  EXPECT_NE(propose_gradient.err.find("go with the counterfactual method"), std::string::npos) << propose_gradient.err;
  EXPECT_TRUE(fs::exists(tmp.path() / "triage/splits/splits.json"));

  // Unlearning: a short VLA-Forget run audited offline, its merge, and a baseline's refusal to
  // merge; a missing required option is a usage error.
  std::ofstream(tmp.path() / "short.yaml") << "inherit: " << VLAF_SOURCE_DIR << "/configs/unlearn/vla_forget.yaml\n"
                                           << "steps_vision: 2\nsteps_projector: 2\nsteps_backbone: 2\n"
                                           << "eval_every: 2\neval_frames: 16\nselection_batches: 1\nthreads: 2\n";
  const fs::path run = tmp.path() / "run";
  Result un = Vlaf("unlearn --model " + model.string() + " --splits " + splits.string() + " --out " + run.string() +
                   " --config " + (tmp.path() / "short.yaml").string() + " --no-closed-loop --bits 4 --json");
  ASSERT_EQ(un.code, 0) << un.err;
  const auto u = nlohmann::json::parse(un.out);
  EXPECT_EQ(u["method"], "vla-forget");
  EXPECT_EQ(u["steps"], 6);
  EXPECT_TRUE(u["metrics"].contains("fad"));
  EXPECT_FALSE(u["metrics"].contains("tsr"));
  EXPECT_TRUE(u["quantized"].contains("int4"));
  EXPECT_FALSE(u["quantized"].contains("int8"));
  Result merge = Vlaf("unlearn merge " + run.string() + " --out " + (tmp.path() / "merged").string());
  ASSERT_EQ(merge.code, 0) << merge.err;
  EXPECT_TRUE(fs::exists(tmp.path() / "merged/model.safetensors"));
  Result text_run = Vlaf("unlearn --model " + model.string() + " --splits " + splits.string() + " --out " +
                         (tmp.path() / "ga").string() + " --config " + (tmp.path() / "short.yaml").string() +
                         " --method ga --no-audit");
  ASSERT_EQ(text_run.code, 0) << text_run.err;
  EXPECT_NE(text_run.out.find("ga in 6 steps"), std::string::npos) << text_run.out;
  Result no_merge = Vlaf("unlearn merge " + (tmp.path() / "ga").string() + " --out " + (tmp.path() / "m3").string());
  EXPECT_EQ(no_merge.code, 1);
  EXPECT_NE(no_merge.err.find("has no adapters"), std::string::npos) << no_merge.err;
  EXPECT_FALSE(fs::exists(tmp.path() / "m3"));
  Result missing = Vlaf("unlearn --model " + model.string() + " --out " + run.string());
  EXPECT_EQ(missing.code, 2);
  EXPECT_NE(missing.err.find("--splits"), std::string::npos) << missing.err;
  Result bad_method = Vlaf("unlearn --model " + model.string() + " --splits " + splits.string() + " --out " +
                           run.string() + " --method scrub");
  EXPECT_EQ(bad_method.code, 1);
  EXPECT_NE(bad_method.err.find("unknown method \"scrub\""), std::string::npos) << bad_method.err;
  EXPECT_TRUE(fs::exists(run / "unlearn.json"));

  // The robustness audit of the GA run, which has no retrain reference: the base and the
  // unlearned policy are attacked, and nothing is measured against a reference.
  const std::string ga = (tmp.path() / "ga").string();
  Result robust = Vlaf("audit robustness " + ga + " --k 1 --steps 2 --no-unrelated --forget-episodes 1 " +
                       "--clean-episodes 1 --mia-episodes 3 --threads 2 --json");
  ASSERT_EQ(robust.code, 0) << robust.err;
  const auto rj = nlohmann::json::parse(robust.out);
  EXPECT_EQ(rj["relearn"]["targeted"]["1"]["base"].size(), 2u);
  EXPECT_EQ(rj["relearn"]["targeted"]["1"]["unlearned"].back()["step"], 2);
  EXPECT_FALSE(rj["relearn"]["targeted"]["1"].contains("reference"));
  EXPECT_TRUE(rj["membership"]["auc"].contains("unlearned"));
  EXPECT_FALSE(rj["membership"].contains("privleak"));
  EXPECT_TRUE(rj["relearn_gap"].empty());
  EXPECT_TRUE(fs::exists(tmp.path() / "ga/robustness.html"));
  Result robust_text = Vlaf("audit robustness " + ga + " --k 1 --steps 2 --no-unrelated --forget-episodes 1 " +
                            "--clean-episodes 1 --no-membership --no-probes --threads 2");
  ASSERT_EQ(robust_text.code, 0) << robust_text.err;
  EXPECT_NE(robust_text.out.find("targeted k=1 unlearned:  S=0 SVR"), std::string::npos) << robust_text.out;
  Result bad_k = Vlaf("audit robustness " + ga + " --k 0");
  EXPECT_EQ(bad_k.code, 1);
  EXPECT_NE(bad_k.err.find("k 0 is not a positive number of episodes"), std::string::npos) << bad_k.err;
  Result bad_steps = Vlaf("audit robustness " + ga + " --steps 5,2");
  EXPECT_EQ(bad_steps.code, 1);
  EXPECT_NE(bad_steps.err.find("must increase (2 after 5)"), std::string::npos) << bad_steps.err;
  Result no_run = Vlaf("audit robustness " + tmp.path().string());
  EXPECT_EQ(no_run.code, 1);
  EXPECT_NE(no_run.err.find("not an unlearning run"), std::string::npos) << no_run.err;
}

}  // namespace
}  // namespace vlaf
