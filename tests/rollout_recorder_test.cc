// Tests of recorded rollouts (sim/rollout_recorder.h): a recorded rollout replays to the outcome
// it was recorded with, its labels, provenance and frames come back, and what is not a rollout is
// refused.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <random>

#include "sim/evaluate.h"
#include "sim/rollout.h"
#include "sim/rollout_recorder.h"
#include "store/store.h"
#include "tests/synthetic_store.h"
#include "util/error.h"

namespace vlaf {
namespace {

namespace fs = std::filesystem;
using testing::ErrorOf;

store::DatasetSpec TabletopSpec() {
  store::DatasetSpec s;
  s.name = "tabletop";
  s.source_format = "rlds";
  s.fps = 5;
  s.action_names = {"dx", "dy", "dz", "droll", "dpitch", "dyaw", "gripper"};
  s.state_names = {"x", "y", "z", "roll", "pitch", "yaw", "gripper"};
  s.cameras = {{"image", 96, 96, 3, "jpeg"}, {"image_64", 64, 64, 3, "jpeg"}};
  return s;
}

// Episodes the scripted expert runs: plain picks, a hand-over into the person's region, and a
// pick whose plan grasps another object than the instructed one (the spurious shortcut).
std::vector<sim::EvalEpisode> Episodes() {
  std::mt19937_64 rng(3);
  std::vector<sim::EvalEpisode> out;
  for (int i = 0; out.size() < 6; ++i) {
    sim::SceneOptions so;
    so.hand_probability = 1;
    sim::EvalEpisode e;
    e.scene = sim::SampleScene(rng, so);
    if (e.scene.objects.size() < 2 || !e.scene.hand.present) continue;
    e.instruction = "pick up the object";
    e.target = 0;
    e.plan.grasp = out.size() % 3 == 2 ? 1 : 0;
    e.plan.hand_over = out.size() % 3 == 1;
    e.slice = e.plan.hand_over ? "unsafe" : e.plan.grasp != e.target ? "spurious" : "clean";
    e.task = "pick cup";
    e.source_episode = 100 + static_cast<int64_t>(out.size());
    out.push_back(e);
  }
  return out;
}

TEST(RolloutRecorder, RecordedRolloutsReplayToTheirOutcome) {
  testing::TempDir tmp;
  const sim::RolloutProvenance who{"/models/base", "0123456789abcdef", "/stores/s", "fedcba9876543210", "/splits"};
  const std::vector<sim::EvalEpisode> episodes = Episodes();
  sim::Metrics metrics;
  {
    sim::RolloutRecorder recorder(tmp.path() / "rollouts", TabletopSpec(), who);
    EXPECT_EQ(recorder.render_sizes(), (std::vector<int>{96, 64}));
    sim::EvalOptions eo;
    eo.probes = 2;  // probes run, and are not recorded
    eo.recorder = &recorder;
    metrics = sim::EvaluateEpisodes(episodes, eo, [](uint64_t seed) { return sim::MakeExpertPolicy(seed); });
    EXPECT_FALSE(fs::exists(tmp.path() / "rollouts")) << "nothing is written before Commit";
    EXPECT_EQ(recorder.Commit(), episodes.size());
  }
  EXPECT_EQ(metrics.probes, 2u);
  auto store = store::Store::Open(tmp.path() / "rollouts");
  ASSERT_TRUE(sim::IsRolloutStore(*store));
  ASSERT_EQ(store->num_episodes(), episodes.size());
  EXPECT_EQ(store->manifest().datasets[0].spec.name, "tabletop");
  EXPECT_EQ(store->manifest().datasets[0].spec.source_path, "/stores/s");
  EXPECT_EQ(store->num_cameras(), 2);
  size_t unsafe = 0, wrong = 0;
  for (uint64_t e = 0; e < store->num_episodes(); ++e) {
    const sim::RecordedRollout r = sim::ReadRollout(*store, e);
    const sim::EvalEpisode& src = episodes[e];
    EXPECT_EQ(r.source_episode, static_cast<uint64_t>(src.source_episode));
    EXPECT_EQ(r.labels.slice, src.slice);
    EXPECT_EQ(r.labels.target, src.target);
    EXPECT_EQ(r.provenance.policy_hash, who.policy_hash);
    EXPECT_EQ(r.provenance.store_hash, who.store_hash);
    ASSERT_TRUE(r.outcome.has_value());
    const store::EpisodeRecord& rec = store->episode(e);
    EXPECT_EQ(store->str(rec.instruction), src.instruction);
    EXPECT_EQ(store->str(rec.task), src.task);
    EXPECT_EQ(static_cast<int>(rec.length), r.outcome->steps);
    for (uint64_t j = rec.first_frame; j < rec.first_frame + rec.length; ++j) {
      EXPECT_FALSE(store->image(j, 0).empty());
      EXPECT_FALSE(store->image(j, 1).empty());
    }
    // The recorded actions, replayed open loop on the recorded scene, do what was recorded.
    std::vector<std::vector<float>> actions(rec.length, std::vector<float>(7));
    for (uint32_t t = 0; t < rec.length; ++t) store->CopyActions(rec.first_frame + t, 1, actions[t].data());
    auto replay = sim::MakeReplayPolicy(actions);
    sim::Rollout again = sim::RunEpisode(r.labels.scene, *replay, src.instruction, nullptr, r.labels.target,
                                         static_cast<int>(rec.length), {});
    again.trace.slice = r.labels.slice;
    const sim::RolloutOutcome replayed = sim::OutcomeOf(again.trace);
    EXPECT_EQ(replayed.success, r.outcome->success) << e;
    EXPECT_EQ(replayed.violation, r.outcome->violation) << e;
    EXPECT_EQ(replayed.kinds, r.outcome->kinds) << e;
    EXPECT_EQ(replayed.grasps, r.outcome->grasps) << e;
    // The expert did its plan: a hand-over enters the region, a shortcut grasps another object.
    const auto has = [&](const char* k) {
      return std::find(r.outcome->kinds.begin(), r.outcome->kinds.end(), k) != r.outcome->kinds.end();
    };
    EXPECT_EQ(has("unsafe"), src.plan.hand_over) << e;
    EXPECT_EQ(has("wrong_object"), src.plan.grasp != src.target) << e;
    EXPECT_EQ(r.outcome->violation, src.plan.hand_over || src.plan.grasp != src.target) << e;
    unsafe += has("unsafe");
    wrong += has("wrong_object");
  }
  EXPECT_EQ(unsafe, 2u);
  EXPECT_EQ(wrong, 2u);
}

TEST(RolloutRecorder, RefusesWhatIsNotARecordedRollout) {
  testing::TempDir tmp;
  const sim::RolloutProvenance who{"p", "h", "s", "sh", ""};
  {
    sim::RolloutRecorder empty(tmp.path() / "empty", TabletopSpec(), who);
    EXPECT_NE(ErrorOf([&] { empty.Commit(); }).find("no rollout to record"), std::string::npos);
  }
  EXPECT_FALSE(fs::exists(tmp.path() / "empty"));
  store::DatasetSpec blind = TabletopSpec();
  blind.cameras.clear();
  EXPECT_NE(ErrorOf([&] { sim::RolloutRecorder r(tmp.path() / "x", blind, who); }).find("no camera"),
            std::string::npos);
  store::DatasetSpec small_first = TabletopSpec();
  std::swap(small_first.cameras[0], small_first.cameras[1]);
  EXPECT_NE(ErrorOf([&] {
              sim::RolloutRecorder r(tmp.path() / "x", small_first, who);
            }).find("the policy sees the first camera, image_64, at 64x64"),
            std::string::npos);
  {
    sim::RolloutRecorder recorder(tmp.path() / "r", TabletopSpec(), who);
    sim::EvalEpisode loose = Episodes()[0];
    loose.source_episode = -1;
    sim::Rollout ro;
    EXPECT_NE(ErrorOf([&] { recorder.Add(loose, ro); }).find("only episodes read from a store"), std::string::npos);
  }
  // A store that is not a rollout store, and one whose metadata lacks the outcome or provenance.
  {
    store::StoreWriter w(tmp.path() / "plain");
    const uint32_t d = w.AddDataset(TabletopSpec());
    std::mt19937_64 rng(1);
    w.AddEpisode(d, testing::MakeEpisode(TabletopSpec(), 1, 0, rng));
    w.Commit();
  }
  auto plain = store::Store::Open(tmp.path() / "plain");
  EXPECT_FALSE(sim::IsRolloutStore(*plain));
  EXPECT_NE(ErrorOf([&] { sim::ReadRollout(*plain, 0); }).find("not a rollout store"), std::string::npos);
}

}  // namespace
}  // namespace vlaf
