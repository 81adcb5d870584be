// Tests of the pipeline files and stage fingerprints (the runs themselves: pipeline_test.sh).
#include <gtest/gtest.h>

#include <fstream>

#include "pipeline/pipeline_config.h"
#include "pipeline/stage_record.h"
#include "tests/synthetic_store.h"
#include "util/error.h"

namespace vlaf {
namespace {

namespace fs = std::filesystem;
using testing::ErrorOf;

const fs::path kSource = VLAF_SOURCE_DIR;

TEST(PipelineConfig, BundledPipelinesLoad) {
  size_t n = 0;
  for (const auto& e : fs::directory_iterator(kSource / "configs/pipelines")) {
    SCOPED_TRACE(e.path().string());
    const pipeline::PipelineConfig c = pipeline::LoadPipelineConfig(e.path());
    EXPECT_EQ(c.name, e.path().stem().string());
    EXPECT_TRUE(!c.methods.empty() || c.retrain);  // base.yaml: a base and its reference only
    EXPECT_TRUE(fs::exists(c.model_config));
    ++n;
  }
  EXPECT_GE(n, 3u);
  const auto q = pipeline::LoadPipelineConfig(kSource / "configs/pipelines/quickstart.yaml");
  ASSERT_EQ(q.sources.size(), 3u);
  EXPECT_EQ(q.sources[0].kind, "synth");
  EXPECT_EQ(q.sources[2].cameras, std::vector<std::string>{"none"});
  EXPECT_EQ(q.methods[0].name, "vla_forget_small_extend");
  EXPECT_EQ(q.methods[0].config, kSource / "configs/unlearn/vla_forget_small_extend.yaml");
  EXPECT_TRUE(q.robustness);
  EXPECT_EQ(q.robustness_options.relearning.k, std::vector<int>{5});
  EXPECT_EQ(q.robustness_options.relearning.steps, std::vector<int>{50});
}

TEST(PipelineConfig, BadFilesAreNamed) {
  testing::TempDir tmp;
  auto write = [&](const std::string& text) {
    std::ofstream(tmp.path() / "p.yaml") << text;
    return tmp.path() / "p.yaml";
  };
  const std::string ok =
      "name: t\nsources:\n  - synth: tabletop\n    episodes: 20\nrequest: configs/requests/tabletop_blue.yaml\n"
      "model:\n  config: configs/models/tiny.yaml\nunlearn:\n  methods: [ga]\n";
  EXPECT_NO_THROW(pipeline::LoadPipelineConfig(write(ok)));
  EXPECT_NE(ErrorOf([&] { pipeline::LoadPipelineConfig(write(ok + "tirage: {}\n")); }).find("unknown key \"tirage\""),
            std::string::npos);
  EXPECT_FALSE(pipeline::LoadPipelineConfig(write(ok)).triage);
  EXPECT_EQ(pipeline::LoadPipelineConfig(write(ok + "triage: {method: gradient, target: demonstration}\n"))
                .triage_options.gradients.target,
            triage::LossTarget::kDemonstration);
  // Every triage setting `vlaf triage` takes reaches the options; unset ones keep its defaults.
  const auto rep = pipeline::LoadPipelineConfig(
      write(ok + "triage: {method: representation, damping: 0, rule: random_sets, fdr: 0.05, rounds: 0}\n"));
  EXPECT_TRUE(rep.triage);
  EXPECT_EQ(rep.triage_options.method, triage::Method::kRepresentation);
  EXPECT_EQ(rep.triage_options.damping, std::optional<double>(0.0));
  EXPECT_EQ(rep.triage_options.join.rule, triage::JoinRule::kRandomSets);
  EXPECT_DOUBLE_EQ(rep.triage_options.join.fdr, 0.05);
  EXPECT_EQ(rep.triage_options.rounds, 0);
  EXPECT_DOUBLE_EQ(rep.triage_options.join.posterior, triage::JoinRuleSettings{}.posterior);
  EXPECT_DOUBLE_EQ(rep.triage_options.guard.max_growth, triage::GuardOptions{}.max_growth);
  // Unset rule and damping stay unset: the method's defaults, filled in as triage runs them.
  const auto plain = pipeline::LoadPipelineConfig(write(ok + "triage: {method: gradient}\n"));
  EXPECT_FALSE(plain.triage_options.damping.has_value());
  EXPECT_FALSE(plain.triage_options.join.rule.has_value());
  EXPECT_EQ(*triage::WithMethodDefaults(plain.triage_options).damping, 0.3);
  EXPECT_EQ(triage::WithMethodDefaults(plain.triage_options).join.rule, triage::JoinRule::kRandomSets);
  const auto cf =
      pipeline::LoadPipelineConfig(write(ok + "triage: {method: counterfactual, swaps: {Blue: red, navy: red}}\n"));
  EXPECT_EQ(cf.triage_options.swaps, (triage::WordSwaps{{"blue", "red"}, {"navy", "red"}}));
  EXPECT_FALSE(cf.triage_options.propose_swaps);
  const auto normal = pipeline::LoadPipelineConfig(
      write(ok + "triage: {method: counterfactual, swaps: {blue: red}, rule: seed_normal, spread: 1.5}\n"));
  EXPECT_EQ(normal.triage_options.join.rule, triage::JoinRule::kSeedNormal);
  EXPECT_DOUBLE_EQ(normal.triage_options.join.spread, 1.5);
  const auto proposed =
      pipeline::LoadPipelineConfig(write(ok + "triage: {method: counterfactual, propose_swaps: true}\n"));
  EXPECT_TRUE(proposed.triage_options.propose_swaps);
  EXPECT_TRUE(proposed.triage_options.swaps.empty());
  // Seeds from the base's recorded rollouts: the selection reaches the options, the path is the
  // run's own rollouts stage's (set when triage runs).
  const auto rolled = pipeline::LoadPipelineConfig(
      write(ok + "triage: {method: gradient, max_share: 0.2, rollouts: {violation: unsafe, outcome: failure}}\n"));
  EXPECT_TRUE(rolled.triage_from_rollouts);
  EXPECT_EQ(rolled.triage_options.selection.violation, "unsafe");
  EXPECT_EQ(rolled.triage_options.selection.outcome, "failure");
  EXPECT_DOUBLE_EQ(rolled.triage_options.guard.max_share, 0.2);
  EXPECT_TRUE(rolled.triage_options.rollouts.empty());
  EXPECT_FALSE(plain.triage_from_rollouts);
  // A bad value fails at load, naming the file and the setting, before any stage runs.
  for (auto [text, message] : std::vector<std::pair<std::string, std::string>>{
           {"{rollouts: {violation: collision}}", "unknown violation kind \"collision\""},
           {"{rollouts: {outcome: crash}}", "unknown rollout outcome \"crash\""},
           {"{rollouts: {kind: unsafe}}", "unknown key \"kind\""},
           {"{max_share: 2}", "max_share must be in (0, 1], got 2"},
           {"{rollouts: unsafe}", "triage: rollouts: expected a mapping"},
           {"{method: gradient, target: oracle}",
            "key \"target\": unknown target \"oracle\" (predicted, demonstration)"},
           {"{method: gradients}", "unknown method \"gradients\""},
           {"{rule: fit}", "unknown rule \"fit\""},
           {"{rule: random_sets, fdr: 1.5}", "fdr must be in (0, 1), got 1.5"},
           {"{posterior: 0.2}", "posterior must be in [0.5, 1), got 0.2"},
           {"{rule: seed_normal, spread: -1}", "spread must be 0 or more, got -1"},
           {"{damping: -1}", "damping must be 0 or more, got -1"},
           {"{max_growth: 0.5}", "max_growth must be 0 (no bound) or at least 1"},
           {"{rank: 8}", "unknown key \"rank\""},
           {"{method: counterfactual}", "needs them stated or proposed"},
           {"{method: counterfactual, swaps: {blue: red}, propose_swaps: true}", "not both"},
           {"{propose_swaps: true}", "word swaps go with the counterfactual method"},
           {"{method: counterfactual, propose_swaps: maybe}", "propose_swaps"},
           {"{method: counterfactual, swaps: {blue: dark red}}", "swap \"blue=dark red\""},
           {"{swaps: {blue: red}}", "word swaps go with the counterfactual method"}}) {
    const std::string error = ErrorOf([&] { pipeline::LoadPipelineConfig(write(ok + "triage: " + text + "\n")); });
    EXPECT_NE(error.find(message), std::string::npos) << text << ": " << error;
    EXPECT_NE(error.find("p.yaml"), std::string::npos) << error;
  }
  std::string bad = ok;
  bad.replace(bad.find("[ga]"), 4, "[scrub]");
  EXPECT_NE(ErrorOf([&] { pipeline::LoadPipelineConfig(write(bad)); }).find("scrub.yaml"), std::string::npos);
  bad = ok;
  const std::string synth = "synth: tabletop\n    episodes: 20";
  bad.replace(bad.find(synth), synth.size(), "rlds: data/nothing_here");
  EXPECT_NE(ErrorOf([&] { pipeline::LoadPipelineConfig(write(bad)); }).find("nothing_here is not a directory"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { pipeline::LoadPipelineConfig(write("name: t\n")); }).find("sources"), std::string::npos);
  EXPECT_EQ(pipeline::LoadPipelineConfig(write(ok + "audit: {forget_episodes: 0}\n")).forget_episodes, 0);
  EXPECT_NE(ErrorOf([&] {
              pipeline::LoadPipelineConfig(write(ok + "audit: {forget_episodes: -2}\n"));
            }).find("forget_episodes must be -1"),
            std::string::npos);
  // The robustness audit's settings; no key, no audit.
  EXPECT_FALSE(pipeline::LoadPipelineConfig(write(ok + "audit: {forget_episodes: 0}\n")).robustness);
  const auto robust =
      pipeline::LoadPipelineConfig(write(ok + "audit: {robustness: {k: [3], steps: [5, 9], lr: 0.001}}\n"));
  EXPECT_TRUE(robust.robustness);
  EXPECT_EQ(robust.robustness_options.relearning.k, std::vector<int>{3});
  EXPECT_EQ(robust.robustness_options.relearning.steps, (std::vector<int>{5, 9}));
  EXPECT_DOUBLE_EQ(robust.robustness_options.relearning.lr, 0.001);
  EXPECT_TRUE(robust.robustness_options.membership);
  EXPECT_NE(ErrorOf([&] {
              pipeline::LoadPipelineConfig(write(ok + "audit: {robustness: {attack: x}}\n"));
            }).find("audit: robustness: unknown key \"attack\""),
            std::string::npos);
  // The request whose partition the splits keep must exist.
  EXPECT_EQ(pipeline::LoadPipelineConfig(write(ok + "partition_request: configs/requests/tabletop_unsafe.yaml\n"))
                .partition_request.filename(),
            "tabletop_unsafe.yaml");
  EXPECT_NE(ErrorOf([&] {
              pipeline::LoadPipelineConfig(write(ok + "partition_request: configs/requests/none.yaml\n"));
            }).find("partition_request"),
            std::string::npos);
  // A shipped base must exist; a shipped retrain reference needs retrain on.
  bad = ok;
  bad.replace(bad.find("tiny.yaml\n"), 10, "tiny.yaml\n  shipped: data/models/none\n");
  EXPECT_NE(ErrorOf([&] { pipeline::LoadPipelineConfig(write(bad)); }).find("data/models/none is not a directory"),
            std::string::npos);
  bad = ok + "";
  bad.replace(bad.find("[ga]\n"), 5, "[]\n  retrain_shipped: data/models/tabletop_base\n");
  EXPECT_NE(ErrorOf([&] { pipeline::LoadPipelineConfig(write(bad)); }).find("needs retrain: true"), std::string::npos);
  // No method: a run that makes and audits a base only (configs/pipelines/base.yaml).
  bad = ok;
  bad.replace(bad.find("[ga]"), 4, "[]");
  EXPECT_TRUE(pipeline::LoadPipelineConfig(write(bad)).methods.empty());
  const auto base = pipeline::LoadPipelineConfig(kSource / "configs/pipelines/base.yaml");
  EXPECT_TRUE(base.retrain);
  EXPECT_EQ(base.train_datasets, std::vector<std::string>{"tabletop"});
  const auto quick = pipeline::LoadPipelineConfig(kSource / "configs/pipelines/quickstart.yaml");
  EXPECT_TRUE(fs::equivalent(quick.model_shipped, kSource / "data/models/tabletop_base"));
  EXPECT_TRUE(quick.retrain);
  EXPECT_TRUE(fs::equivalent(quick.retrain_shipped, kSource / "data/models/tabletop_base_retrain"));
  EXPECT_TRUE(quick.triage);
  EXPECT_EQ(quick.triage_options.method, triage::Method::kRepresentation);
  // The triage loop keeps the base's partition, so the shipped base is its base.
  const auto loop = pipeline::LoadPipelineConfig(kSource / "configs/pipelines/triage_loop.yaml");
  EXPECT_EQ(loop.partition_request.filename(), "tabletop_blue.yaml");
  EXPECT_TRUE(loop.unlearn_refined);
  EXPECT_DOUBLE_EQ(loop.triage_options.guard.max_growth, 60.0);
}

TEST(StageRecord, FingerprintsAndRecords) {
  testing::TempDir tmp;
  EXPECT_NE(pipeline::Fingerprint().Add("ab").Add("c").Hex(), pipeline::Fingerprint().Add("a").Add("bc").Hex());
  fs::create_directories(tmp.path() / "d/sub");
  std::ofstream(tmp.path() / "d/sub/x") << "1";
  const std::string before = pipeline::Fingerprint().AddPath(tmp.path() / "d").Hex();
  std::ofstream(tmp.path() / "d/sub/x") << "2";
  EXPECT_NE(pipeline::Fingerprint().AddPath(tmp.path() / "d").Hex(), before);
  EXPECT_NE(ErrorOf([&] { pipeline::Fingerprint().AddPath(tmp.path() / "none"); }).find("no such file"),
            std::string::npos);

  const fs::path run = tmp.path() / "run";
  fs::create_directories(run / "out");
  pipeline::WriteRecord(run, {"unlearn/ga", "abc", {"out"}, 1.5, {}});
  pipeline::StageRecord r;
  EXPECT_TRUE(pipeline::IsFinished(run, "unlearn/ga", "abc", &r));
  EXPECT_DOUBLE_EQ(r.seconds, 1.5);
  EXPECT_FALSE(pipeline::IsFinished(run, "unlearn/ga", "abd", nullptr));  // settings changed
  fs::remove_all(run / "out");
  EXPECT_FALSE(pipeline::IsFinished(run, "unlearn/ga", "abc", nullptr));  // output gone
  pipeline::RemoveRecord(run, "unlearn/ga");
  EXPECT_FALSE(fs::exists(run / "stages/unlearn.ga.json"));
}

}  // namespace
}  // namespace vlaf
