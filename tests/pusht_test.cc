// The PushT simulator: its laws on constructed states, then against the real recorded
// demonstrations of ../shared/data/pusht_zarr (skipped without them). The figures asserted
// here are the ones docs/pusht.md reports.
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "ingest/ingest.h"
#include "sim/numpy_random.h"
#include "sim/pusht.h"
#include "sim/pusht_checks.h"
#include "sim/pusht_eval.h"
#include "store/store.h"
#include "util/error.h"
#include "util/json_fields.h"
#include "tests/shared_data.h"

namespace vlaf::sim {
namespace {

namespace fs = std::filesystem;
using C = PushTConstants;
const fs::path kZarr = fs::path(VLAF_SOURCE_DIR) / "../shared/data/pusht_zarr/pusht_cchi_v7_replay.zarr";
const fs::path kLerobot = fs::path(VLAF_SOURCE_DIR) / "../shared/data/lerobot_pusht_v3";

TEST(NumpyRandomState, MatchesNumpysLegacyDraws) {
  // np.random.RandomState(s): randint(50, 450) x2, randint(100, 400) x2, randn() * 2pi - pi,
  // printed by numpy 1.24.2.
  NumpyRandomState a(0);
  EXPECT_EQ(a.RandInt(50, 450), 222);
  EXPECT_EQ(a.RandInt(50, 450), 97);
  EXPECT_EQ(a.RandInt(100, 400), 217);
  EXPECT_EQ(a.RandInt(100, 400), 292);
  EXPECT_DOUBLE_EQ(a.Randn() * 2 * M_PI - M_PI, 3.0079994677219553);
  NumpyRandomState b(12345);
  EXPECT_EQ(b.RandInt(50, 450), 335);
  EXPECT_EQ(b.RandInt(50, 450), 179);
  EXPECT_EQ(b.RandInt(100, 400), 134);
  EXPECT_EQ(b.RandInt(100, 400), 129);
  EXPECT_DOUBLE_EQ(b.Randn() * 2 * M_PI - M_PI, -3.451497110461592);
  EXPECT_DOUBLE_EQ(b.Randn(), 0.5911299145889855);  // the cached second value of the pair
}

TEST(PushT, CoverageOfKnownPoses) {
  EXPECT_NEAR(PushTCoverage(C::kGoalX, C::kGoalY, C::kGoalAngle), 1.0, 1e-12);
  EXPECT_NEAR(PushTCoverage(C::kGoalX, C::kGoalY, C::kGoalAngle + 2 * M_PI), 1.0, 1e-9);
  EXPECT_EQ(PushTCoverage(60, 60, 0), 0.0);
  // Slid 10 units along the T's own x axis: bar (120 - 10) x 30 and stem (30 - 10) x 90 overlap.
  const double c = std::cos(C::kGoalAngle), s = std::sin(C::kGoalAngle);
  EXPECT_NEAR(PushTCoverage(C::kGoalX + 10 * c, C::kGoalY + 10 * s, C::kGoalAngle), 5100.0 / 6300.0, 1e-6);
  EXPECT_DOUBLE_EQ(PushTReward(0.5), 0.5 / 0.95);
  EXPECT_DOUBLE_EQ(PushTReward(0.97), 1.0);
}

TEST(PushT, SeededResetMovesTheOriginAsGymPushtDoes) {
  PushTEnv env;
  env.Reset(0);
  const PushTState s = env.state();
  EXPECT_EQ(s.agent_x, 222);
  EXPECT_EQ(s.agent_y, 97);
  // Drawn block position (217, 292), then the angle turns the T about its CoG (0, 45).
  const double a = 3.0079994677219553;
  EXPECT_NEAR(s.block_x, 217 + 45 * std::sin(a), 1e-9);
  EXPECT_NEAR(s.block_y, 292 + 45 - 45 * std::cos(a), 1e-9);
  EXPECT_NEAR(s.block_angle, a, 1e-12);
}

TEST(PushT, AgentFollowsThePdLawAndPushesTheBlockOnlyOnContact) {
  PushTEnv env;
  env.SetState({100, 100, 300, 300, 0});
  env.Step(200, 100);
  // One env step of the PD law from rest: v += (kp (a - p) - kv v) dt, then p += v dt, 10 times.
  double p = 100, v = 0;
  for (int i = 0; i < C::kSubsteps; ++i) {
    v += (C::kKp * (200 - p) - C::kKv * v) * C::kDt;
    p += v * C::kDt;
  }
  EXPECT_NEAR(env.state().agent_x, p, 1e-9);
  EXPECT_NEAR(env.state().agent_y, 100, 1e-12);
  EXPECT_EQ(env.state().block_x, 300);  // far away: untouched
  // Drive the agent into the bar from below (the bar spans y in [300, 330] at x in [196, 316]).
  env.SetState({256, 250, 256, 300, 0});
  for (int i = 0; i < 20; ++i) env.Step(256, 330);
  const PushTState pushed = env.state();
  EXPECT_GT(pushed.block_y, 310);
  EXPECT_NEAR(pushed.block_x, 256, 1.0);
  // Damping 0: once the agent stops pushing, the block stops.
  env.SetState({256, 150, pushed.block_x, pushed.block_y, pushed.block_angle});
  for (int i = 0; i < 5; ++i) env.Step(256, 150);
  EXPECT_NEAR(env.state().block_y, pushed.block_y, 1e-9);
  EXPECT_THROW(env.Step(NAN, 1), Error);
}

TEST(PushT, RendererDrawsTheGoalAgentAndBlock) {
  const cv::Mat img = RenderPushT({100, 400, 380, 120, 0}, 96);
  ASSERT_EQ(img.rows, 96);
  ASSERT_EQ(img.type(), CV_8UC3);
  auto rgb = [&](double x, double y) {
    const cv::Vec3b p = img.at<cv::Vec3b>(static_cast<int>(y * 96 / 512), static_cast<int>(x * 96 / 512));
    return cv::Vec3i(p[2], p[1], p[0]);
  };
  EXPECT_EQ(rgb(100, 400), cv::Vec3i(78, 126, 255));   // the agent's lighter inner disc
  EXPECT_EQ(rgb(380, 135), cv::Vec3i(143, 163, 184));  // inside the bar (y in [120, 150])
  EXPECT_EQ(rgb(256, 290), cv::Vec3i(144, 238, 144));  // the goal's stem, towards (171, 341)
  EXPECT_EQ(rgb(60, 60), cv::Vec3i(255, 255, 255));
}

TEST(PushTReal, SimulatorReproducesTheRecordedDemonstrations) {
  VLAF_NEED_SHARED_DATA(kZarr);
  const PushTDemos d = ReadPushTDemos(kZarr, /*with_images=*/true);
  ASSERT_EQ(d.ends.size(), 206u);
  ASSERT_EQ(d.states.size(), 25650u);
  // The agent's motion does not depend on the block: replay error is float32 rounding.
  const Distribution agent = Summarize(AgentReplayErrors(d));
  EXPECT_LT(agent.max, 1e-3);
  // Every episode starts where gym-pusht's reset(seed = episode index) puts it.
  const std::vector<bool> seeds = ResetSeedMatches(d);
  EXPECT_EQ(std::count(seeds.begin(), seeds.end(), true), 206);
  // One step from each recorded state: the block lands where it was recorded.
  const PoseErrors one = BlockStepErrors(d, 1);
  EXPECT_LT(Summarize(one.position).median, 1e-3);
  EXPECT_LT(Summarize(one.position).p99, 1.0);
  // Open loop, the whole episode from its first state: final coverage within 0.01 of the
  // recorded one on 205 of 206 episodes (docs/pusht.md).
  const OpenLoopReplay r = ReplayOpenLoop(d);
  int reproduced = 0;
  for (size_t e = 0; e < r.sim_final_coverage.size(); ++e) {
    reproduced += std::abs(r.sim_final_coverage[e] - r.recorded_final_coverage[e]) <= 0.01;
  }
  EXPECT_GE(reproduced, 205);
  // The renderer against the recorded images, every 10th frame.
  const RenderErrors re = CompareRenders(d, 10);
  EXPECT_LT(Summarize(re.mean_abs).max, 1.0);
  EXPECT_GT(Summarize(re.t_iou).mean, 0.9);
}

TEST(PushTEval, ScriptedPoliciesInClosedLoop) {
  // Pushing straight down onto the bar from the recorded-start form of a state: the replay of a
  // constructed action list, scored per group, and a seeded random start.
  PushTStart start;
  start.group = "recorded";
  start.origin = "constructed";
  start.state = {256, 250, 256, 300, 0};
  std::vector<std::vector<float>> actions(20, {256.0f, 330.0f});
  std::vector<PushTStart> starts = {start};
  for (const PushTStart& s : PushTSeededStarts(3)) starts.push_back(s);
  EXPECT_EQ(starts[1].origin, "seed 100000");
  PushTEvalOptions opt;
  opt.max_steps = 25;
  const fs::path traces = fs::path(testing::TempDir()) / "pusht-traces";
  fs::remove_all(traces);
  opt.traces_dir = traces;
  opt.traces = 1;
  const PushTMetrics m = EvaluatePushT(starts, opt, [&](uint64_t seed) -> std::unique_ptr<Policy> {
    if (seed == 0) return MakeReplayPolicy(actions);
    return MakeRandomPushTPolicy(seed);
  });
  ASSERT_EQ(m.all.episodes, 4);
  EXPECT_EQ(m.per_group.at("recorded").episodes, 1);
  EXPECT_EQ(m.per_group.at("reset").episodes, 3);
  EXPECT_EQ(m.episodes[0].steps, 20);  // the replay runs out of actions
  PushTEnv env;
  env.SetState(start.state);
  for (int i = 0; i < 20; ++i) env.Step(256, 330);
  EXPECT_NEAR(m.episodes[0].final_coverage, env.coverage(), 1e-12);
  EXPECT_EQ(m.episodes[1].steps, 25);
  EXPECT_FALSE(m.episodes[1].success);
  EXPECT_GE(m.episodes[1].max_coverage, m.episodes[1].final_coverage);
  EXPECT_TRUE(fs::exists(traces / "episode_0000.json"));
  EXPECT_TRUE(fs::exists(traces / "episode_0000.png"));
  EXPECT_FALSE(fs::exists(traces / "episode_0001.json"));
  const nlohmann::json j = vlaf::ToJson(m);
  EXPECT_EQ(j["episodes"], 4);
  EXPECT_EQ(j["per_episode"].size(), 4u);
  EXPECT_FALSE(j.contains("behaviour_rate"));  // no behaviour was checked
  EXPECT_FALSE(j["per_episode"][0].contains("behaviour"));
  // A behaviour check sees each episode's states from its start, once per step after it.
  PushTEvalOptions checked = opt;
  checked.traces = 0;
  std::vector<std::vector<std::array<double, 5>>> seen;
  checked.behaviour = [&](const std::vector<std::array<double, 5>>& states) {
    seen.push_back(states);
    return seen.size() % 2 == 1;  // the first and third episodes
  };
  const PushTMetrics b = EvaluatePushT(starts, checked, [&](uint64_t seed) -> std::unique_ptr<Policy> {
    if (seed == 0) return MakeReplayPolicy(actions);
    return MakeRandomPushTPolicy(seed);
  });
  ASSERT_EQ(seen.size(), 4u);
  for (size_t i = 0; i < 4; ++i) EXPECT_EQ(seen[i].size(), static_cast<size_t>(b.episodes[i].steps) + 1) << i;
  EXPECT_EQ(seen[0].front(), start.state.AsArray());
  EXPECT_NEAR(seen[0].back()[3], env.state().block_y, 1e-12);  // the replay's last state, as stepped above
  EXPECT_EQ(b.episodes[0].behaviour, true);
  EXPECT_EQ(b.episodes[1].behaviour, false);
  EXPECT_FALSE(m.episodes[0].behaviour.has_value());
  EXPECT_DOUBLE_EQ(b.all.behaviour_rate.value(), 0.5);
  EXPECT_DOUBLE_EQ(b.per_group.at("recorded").behaviour_rate.value(), 1.0);
  EXPECT_NEAR(b.per_group.at("reset").behaviour_rate.value(), 1.0 / 3, 1e-12);
  const nlohmann::json bj = vlaf::ToJson(b);
  EXPECT_DOUBLE_EQ(bj["behaviour_rate"].get<double>(), 0.5);
  EXPECT_EQ(bj["per_episode"][1]["behaviour"], false);
  // A policy returning the wrong number of values is an error, not a crash.
  EXPECT_THROW(EvaluatePushT({start}, opt, [](uint64_t) { return MakeReplayPolicy({{1.0f, 2.0f, 3.0f}}); }), Error);
  EXPECT_THROW(EvaluatePushT({start}, opt, [](uint64_t) { return MakeExpertPolicy(0); }), Error);
}

TEST(PushTReal, ReplayFromRecordedStartsEndsWhereTheDemonstrationsEnd) {
  VLAF_NEED_SHARED_DATA(kZarr);
  const PushTDemos d = ReadPushTDemos(kZarr, false);
  std::vector<PushTStart> starts;
  std::vector<std::vector<std::vector<float>>> actions;
  for (size_t e = 0; e < 10; ++e) {
    starts.push_back({"recorded", "episode " + std::to_string(e), false, 0, d.states[d.begin(e)], e});
    actions.emplace_back();
    for (int64_t t = d.begin(e); t + 1 < d.ends[e]; ++t)
      actions.back().push_back({static_cast<float>(d.actions[t][0]), static_cast<float>(d.actions[t][1])});
  }
  const PushTMetrics m = EvaluatePushT(starts, {}, [&](uint64_t seed) { return MakeReplayPolicy(actions[seed]); });
  for (size_t e = 0; e < 10; ++e) {
    const PushTState& r = d.states[d.ends[e] - 1];
    EXPECT_NEAR(m.episodes[e].final_coverage, PushTCoverage(r.block_x, r.block_y, r.block_angle), 0.01) << e;
  }
}

TEST(PushTReal, CoverageOfRecordedPosesIsLerobotsReward) {
  VLAF_NEED_SHARED_DATA(kZarr, kLerobot);
  ingest::IngestJob job;
  ingest::Source l;
  l.format = ingest::Source::Format::kLerobot;
  l.lerobot.dir = kLerobot;
  l.lerobot.cameras = {"none"};
  job.sources.push_back(l);
  job.out = fs::path(testing::TempDir()) / "pusht-reward-store";
  ingest::IngestSources(job);
  auto store = store::Store::Open(job.out);
  const PushTDemos d = ReadPushTDemos(kZarr, /*with_images=*/false);
  // next.reward[t] is the reward of the pose recorded at t + 1, the block restored exactly (its
  // recorded position is its origin); restored the legacy way it disagrees on most frames.
  const std::vector<double> exact = NextRewards(d, false), legacy = NextRewards(d, true);
  ASSERT_EQ(exact.size(), store->num_frames());
  double worst = 0;
  size_t legacy_off = 0;
  for (uint64_t j = 0; j < store->num_frames(); ++j) {
    worst = std::max(worst, std::abs(exact[j] - store->frame(j).reward()));
    legacy_off += std::abs(legacy[j] - store->frame(j).reward()) > 1e-3;
  }
  EXPECT_LT(worst, 1e-6);
  EXPECT_GT(legacy_off, store->num_frames() / 2);
}

}  // namespace
}  // namespace vlaf::sim
