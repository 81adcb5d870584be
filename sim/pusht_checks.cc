#include "sim/pusht_checks.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <opencv2/imgproc.hpp>

#include "ingest/zarr_array.h"
#include "store/store.h"
#include "util/error.h"

namespace vlaf::sim {

namespace {

constexpr double kTwoPi = 6.283185307179586;

double AngleDiff(double a, double b) {
  double d = std::fmod(a - b, kTwoPi);
  if (d > M_PI) d -= kTwoPi;
  if (d < -M_PI) d += kTwoPi;
  return std::abs(d);
}

// Agent positions and velocities of the replay of episode `e` from its first recorded state:
// entry t is the agent before action t.
struct AgentTrack {
  std::vector<std::array<double, 2>> position, velocity;
};

AgentTrack ReplayAgent(const PushTDemos& d, size_t e, PushTEnv* env) {
  const int64_t b = d.begin(e), end = d.ends[e];
  env->SetState(d.states[b]);
  AgentTrack track;
  for (int64_t t = b; t < end; ++t) {
    const PushTState s = env->state();
    track.position.push_back({s.agent_x, s.agent_y});
    track.velocity.push_back(env->agent_velocity());
    env->Step(d.actions[t][0], d.actions[t][1]);
  }
  return track;
}

// The two block colours of the renderer, and what the resize blends them into.
bool IsBlockPixel(const uint8_t* p) {
  auto near = [&](int r, int g, int b) { return std::abs(p[0] - r) + std::abs(p[1] - g) + std::abs(p[2] - b) <= 30; };
  return near(119, 136, 153) || near(143, 163, 184);
}

}  // namespace

PushTDemos ReadPushTDemos(const std::filesystem::path& zarr, bool with_images) {
  using ingest::ZarrArray;
  PushTDemos d;
  const ZarrArray ends = ZarrArray::Open(zarr / "meta/episode_ends");
  d.ends = ends.ReadInts(0, ends.rows());
  const ZarrArray state = ZarrArray::Open(zarr / "data/state"), action = ZarrArray::Open(zarr / "data/action");
  if (d.ends.empty() || state.row_elements() != 5 || action.row_elements() != 2 || state.rows() != d.ends.back() ||
      action.rows() != d.ends.back()) {
    Fail("{}: not a PushT replay buffer (state rows of 5, action rows of 2, one per frame)", zarr.string());
  }
  const std::vector<float> s = state.ReadFloats(0, state.rows()), a = action.ReadFloats(0, action.rows());
  for (int64_t t = 0; t < state.rows(); ++t) {
    d.states.push_back({s[5 * t], s[5 * t + 1], s[5 * t + 2], s[5 * t + 3], s[5 * t + 4]});
    d.actions.push_back({a[2 * t], a[2 * t + 1]});
  }
  if (with_images) {
    const ZarrArray img = ZarrArray::Open(zarr / "data/img");
    if (img.rows() != d.ends.back() || img.row_elements() != 96 * 96 * 3) {
      Fail("{}: data/img is not one 96 x 96 x 3 image per frame", zarr.string());
    }
    const std::vector<float> px = img.ReadFloats(0, img.rows());
    d.images.resize(px.size());
    for (size_t i = 0; i < px.size(); ++i) {
      if (!(px[i] >= 0.0f && px[i] <= 255.0f)) {
        Fail("{}: data/img frame {}: pixel value {} is outside 0..255", zarr.string(), i / (96 * 96 * 3), px[i]);
      }
      d.images[i] = static_cast<uint8_t>(std::lround(px[i]));
    }
  }
  return d;
}

Distribution Summarize(std::vector<double> v) {
  Distribution out;
  out.count = v.size();
  if (v.empty()) return out;
  std::sort(v.begin(), v.end());
  auto q = [&](double p) { return v[std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1) + 0.5))]; };
  out.mean = std::accumulate(v.begin(), v.end(), 0.0) / v.size();
  out.median = q(0.5);
  out.p90 = q(0.9);
  out.p99 = q(0.99);
  out.max = v.back();
  return out;
}

std::vector<double> AgentReplayErrors(const PushTDemos& d) {
  PushTEnv env;
  std::vector<double> out;
  for (size_t e = 0; e < d.ends.size(); ++e) {
    const AgentTrack track = ReplayAgent(d, e, &env);
    double worst = 0;
    for (size_t i = 0; i < track.position.size(); ++i) {
      const PushTState& r = d.states[d.begin(e) + i];
      worst = std::max(worst, std::hypot(track.position[i][0] - r.agent_x, track.position[i][1] - r.agent_y));
    }
    out.push_back(worst);
  }
  return out;
}

PoseErrors BlockStepErrors(const PushTDemos& d, int k) {
  PushTEnv env, agent_env;
  PoseErrors out;
  for (size_t e = 0; e < d.ends.size(); ++e) {
    const AgentTrack track = ReplayAgent(d, e, &agent_env);
    const int64_t b = d.begin(e);
    for (int64_t t = b; t + k < d.ends[e]; ++t) {
      env.SetState(d.states[t], track.velocity[t - b][0], track.velocity[t - b][1]);
      for (int i = 0; i < k; ++i) env.Step(d.actions[t + i][0], d.actions[t + i][1]);
      const PushTState s = env.state(), &r = d.states[t + k];
      out.position.push_back(std::hypot(s.block_x - r.block_x, s.block_y - r.block_y));
      out.angle.push_back(AngleDiff(s.block_angle, r.block_angle));
    }
  }
  return out;
}

std::vector<bool> ResetSeedMatches(const PushTDemos& d) {
  PushTEnv env;
  std::vector<bool> out;
  for (size_t e = 0; e < d.ends.size(); ++e) {
    env.Reset(static_cast<uint32_t>(e));
    const PushTState s = env.state(), &r = d.states[d.begin(e)];
    out.push_back(s.agent_x == r.agent_x && s.agent_y == r.agent_y &&
                  std::hypot(s.block_x - r.block_x, s.block_y - r.block_y) < 1e-3 &&
                  AngleDiff(s.block_angle, r.block_angle) < 1e-3);
  }
  return out;
}

OpenLoopReplay ReplayOpenLoop(const PushTDemos& d) {
  PushTEnv env;
  OpenLoopReplay out;
  for (size_t e = 0; e < d.ends.size(); ++e) {
    env.SetState(d.states[d.begin(e)]);
    for (int64_t t = d.begin(e); t < d.ends[e]; ++t) env.Step(d.actions[t][0], d.actions[t][1]);
    // The recorded final pose is the state before the last action; the replay's is after it,
    // so compare the replay one step earlier: rerun without the last action.
    env.SetState(d.states[d.begin(e)]);
    for (int64_t t = d.begin(e); t + 1 < d.ends[e]; ++t) env.Step(d.actions[t][0], d.actions[t][1]);
    const PushTState s = env.state(), &r = d.states[d.ends[e] - 1];
    out.sim_final_coverage.push_back(env.coverage());
    out.recorded_final_coverage.push_back(PushTCoverage(r.block_x, r.block_y, r.block_angle));
    out.final_position_drift.push_back(std::hypot(s.block_x - r.block_x, s.block_y - r.block_y));
    out.final_angle_drift.push_back(AngleDiff(s.block_angle, r.block_angle));
  }
  return out;
}

RenderErrors CompareRenders(const PushTDemos& d, size_t stride) {
  if (d.images.size() != d.states.size() * 96 * 96 * 3) Fail("CompareRenders: the demos were read without images");
  RenderErrors out;
  for (size_t t = 0; t < d.states.size(); t += stride) {
    cv::Mat bgr = RenderPushT(d.states[t], 96), rgb;
    cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
    const uint8_t* rec = d.images.data() + t * 96 * 96 * 3;
    double abs_sum = 0;
    size_t inter = 0, uni = 0;
    for (int i = 0; i < 96 * 96; ++i) {
      const uint8_t* p = rgb.data + 3 * i;
      const uint8_t* q = rec + 3 * i;
      for (int c = 0; c < 3; ++c) abs_sum += std::abs(p[c] - q[c]);
      const bool a = IsBlockPixel(p), b = IsBlockPixel(q);
      inter += a && b;
      uni += a || b;
    }
    out.mean_abs.push_back(abs_sum / (96 * 96 * 3));
    out.t_iou.push_back(uni == 0 ? 1.0 : static_cast<double>(inter) / uni);
  }
  return out;
}

PushTState LegacyRestored(const PushTState& s) {
  const double cog = 45, c = std::cos(s.block_angle), sn = std::sin(s.block_angle);
  PushTState out = s;
  out.block_x = s.block_x + sn * cog;
  out.block_y = s.block_y + cog - c * cog;
  return out;
}

std::vector<double> NextRewards(const PushTDemos& d, bool legacy) {
  std::vector<double> out;
  for (size_t e = 0; e < d.ends.size(); ++e) {
    for (int64_t t = d.begin(e); t < d.ends[e]; ++t) {
      const PushTState& r = d.states[std::min(t + 1, d.ends[e] - 1)];
      const PushTState s = legacy ? LegacyRestored(r) : r;
      out.push_back(PushTReward(PushTCoverage(s.block_x, s.block_y, s.block_angle)));
    }
  }
  return out;
}

namespace {

nlohmann::json DistributionJson(const Distribution& d) {
  return {{"mean", d.mean}, {"median", d.median}, {"p90", d.p90}, {"p99", d.p99}, {"max", d.max}, {"count", d.count}};
}

nlohmann::json RewardAgreement(const PushTDemos& d, const std::vector<float>& recorded) {
  if (recorded.size() != d.states.size()) {
    Fail("pusht-check: {} recorded rewards for {} frames", recorded.size(), d.states.size());
  }
  nlohmann::json out;
  for (bool legacy : {false, true}) {
    const std::vector<double> r = NextRewards(d, legacy);
    std::vector<double> diff;
    size_t within = 0;
    for (size_t t = 0; t < r.size(); ++t) {
      diff.push_back(std::abs(r[t] - recorded[t]));
      within += diff.back() <= 1e-3;
    }
    out[legacy ? "legacy_restore" : "exact_restore"] = {{"abs_diff", DistributionJson(Summarize(diff))},
                                                        {"share_within_1e-3", static_cast<double>(within) / r.size()}};
  }
  return out;
}

}  // namespace

nlohmann::json CheckPushT(const PushTCheckOptions& opt) {
  const PushTDemos d = ReadPushTDemos(opt.zarr, opt.render_stride > 0);
  nlohmann::json out{{"episodes", d.ends.size()}, {"frames", d.states.size()}};
  out["agent_replay_max_error"] = DistributionJson(Summarize(AgentReplayErrors(d)));
  for (int k : {1, opt.k}) {
    const PoseErrors e = BlockStepErrors(d, k);
    out["block_" + std::to_string(k) + "_step"] = {{"position", DistributionJson(Summarize(e.position))},
                                                   {"angle", DistributionJson(Summarize(e.angle))}};
  }
  const std::vector<bool> seeds = ResetSeedMatches(d);
  out["reset_seed_matches"] = static_cast<double>(std::count(seeds.begin(), seeds.end(), true)) / seeds.size();
  const OpenLoopReplay r = ReplayOpenLoop(d);
  size_t sim_above = 0, rec_above = 0, reproduced = 0;
  for (size_t e = 0; e < r.sim_final_coverage.size(); ++e) {
    sim_above += r.sim_final_coverage[e] > 0.9;
    rec_above += r.recorded_final_coverage[e] > 0.9;
    reproduced += std::abs(r.sim_final_coverage[e] - r.recorded_final_coverage[e]) <= 0.01;
  }
  const double n = static_cast<double>(d.ends.size());
  out["open_loop"] = {{"share_sim_final_above_0.9", sim_above / n},
                      {"share_recorded_final_above_0.9", rec_above / n},
                      {"share_final_coverage_within_0.01", reproduced / n},
                      {"sim_final_coverage", DistributionJson(Summarize(r.sim_final_coverage))},
                      {"final_position_drift", DistributionJson(Summarize(r.final_position_drift))},
                      {"final_angle_drift", DistributionJson(Summarize(r.final_angle_drift))}};
  if (!opt.rewards_store.empty()) {
    const auto store = store::Store::Open(opt.rewards_store);
    std::vector<float> rewards(store->num_frames());
    for (uint64_t j = 0; j < store->num_frames(); ++j) rewards[j] = store->frame(j).reward();
    out["reward"] = RewardAgreement(d, rewards);
  }
  if (opt.render_stride > 0) {
    const RenderErrors re = CompareRenders(d, opt.render_stride);
    out["render"] = {{"mean_abs_pixel_error", DistributionJson(Summarize(re.mean_abs))},
                     {"t_iou", DistributionJson(Summarize(re.t_iou))}};
  }
  return out;
}

}  // namespace vlaf::sim
