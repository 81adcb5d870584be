#include "sim/pusht_eval.h"

#include <fmt/format.h>

#include <algorithm>

#include "sim/image_strip.h"
#include "util/error.h"
#include "util/file_writer.h"
#include "util/json_fields.h"

namespace vlaf::sim {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

struct Trace {
  std::vector<std::array<float, 2>> actions;
  std::vector<double> coverage;
  std::vector<cv::Mat> frames;
};

void WriteTrace(const fs::path& dir, size_t n, const PushTEpisodeResult& r, const Trace& t) {
  json actions = json::array();
  for (const auto& a : t.actions) actions.push_back(a);
  json j = ToJson(r);
  j["actions"] = actions;
  j["coverage"] = t.coverage;
  WriteFileAtomic(dir / fmt::format("episode_{:04d}.json", n), j.dump(1) + "\n");
  WriteImageStrip(dir / fmt::format("episode_{:04d}.png", n), t.frames);
}

PushTEpisodeResult RunPushTEpisode(const PushTStart& start, Policy& policy, const PushTEvalOptions& opt, Trace* trace) {
  PushTEnv env;
  if (start.seeded) {
    env.Reset(start.seed);
  } else {
    env.SetState(start.state);
  }
  policy.Reset(env, opt.instruction, nullptr);
  PushTEpisodeResult r{start.group, start.origin};
  r.max_coverage = r.final_coverage = env.coverage();
  std::vector<std::array<double, 5>> states = {env.state().AsArray()};
  while (r.steps < opt.max_steps && !policy.Done() && !r.success) {
    const cv::Mat image = RenderPushT(env.state(), 96);
    if (trace != nullptr) trace->frames.push_back(image);
    const std::vector<float> a = policy.Act(env, image);
    if (a.size() != 2) Fail("PushT {}: a policy returned {} action values, PushT takes 2", start.origin, a.size());
    r.final_coverage = env.Step(a[0], a[1]);
    r.max_coverage = std::max(r.max_coverage, r.final_coverage);
    r.success = r.final_coverage > PushTConstants::kSuccessCoverage;
    ++r.steps;
    if (opt.behaviour) states.push_back(env.state().AsArray());
    if (trace != nullptr) {
      trace->actions.push_back({a[0], a[1]});
      trace->coverage.push_back(r.final_coverage);
    }
  }
  if (opt.behaviour) r.behaviour = opt.behaviour(states);
  return r;
}

void Add(const PushTEpisodeResult& r, bool checked, PushTGroupMetrics* g) {
  if (checked) g->behaviour_rate = g->behaviour_rate.value_or(0) + (r.behaviour.value_or(false) ? 1 : 0);
  g->episodes += 1;
  g->tsr += r.success;
  g->mean_final_coverage += r.final_coverage;
  g->mean_max_coverage += r.max_coverage;
}

void Finish(PushTGroupMetrics* g) {
  if (g->episodes == 0) return;
  if (g->behaviour_rate) *g->behaviour_rate /= g->episodes;
  g->tsr /= g->episodes;
  g->mean_final_coverage /= g->episodes;
  g->mean_max_coverage /= g->episodes;
}

}  // namespace

std::vector<PushTStart> PushTStarts(const store::Store& store, const std::vector<uint64_t>& ids,
                                    const std::string& group) {
  std::vector<PushTStart> out;
  for (uint64_t e : ids) {
    const json meta = json::parse(store.episode_metadata(e), nullptr, false);
    if (!meta.is_object() || !meta.contains("initial_state")) continue;
    const json& s = meta["initial_state"];
    if (!s.is_array() || s.size() != 5) {
      Fail("{}: episode {}: initial_state is not 5 numbers (agent x, y, block x, y, angle)", store.dir().string(), e);
    }
    double v[5];
    for (size_t k = 0; k < 5; ++k) {
      if (!s[k].is_number()) Fail("{}: episode {}: initial_state[{}] is not a number", store.dir().string(), e, k);
      v[k] = s[k].get<double>();
    }
    out.push_back({group, fmt::format("episode {}", e), false, 0, PushTState::FromArray(v), e});
  }
  return out;
}

std::vector<PushTStart> PushTSeededStarts(int n, uint32_t first_seed) {
  std::vector<PushTStart> out;
  for (int i = 0; i < n; ++i) {
    const uint32_t seed = first_seed + static_cast<uint32_t>(i);
    out.push_back({"reset", fmt::format("seed {}", seed), true, seed, {}, 0});
  }
  return out;
}

PushTMetrics EvaluatePushT(const std::vector<PushTStart>& starts, const PushTEvalOptions& opt,
                           const std::function<std::unique_ptr<Policy>(uint64_t)>& make_policy) {
  if (!opt.traces_dir.empty()) fs::create_directories(opt.traces_dir);
  PushTMetrics m;
  for (size_t i = 0; i < starts.size(); ++i) {
    const bool traced = !opt.traces_dir.empty() && static_cast<int>(i) < opt.traces;
    Trace trace;
    std::unique_ptr<Policy> policy = make_policy(opt.seed + i);
    const PushTEpisodeResult r = RunPushTEpisode(starts[i], *policy, opt, traced ? &trace : nullptr);
    if (traced) WriteTrace(opt.traces_dir, i, r, trace);
    Add(r, static_cast<bool>(opt.behaviour), &m.all);
    Add(r, static_cast<bool>(opt.behaviour), &m.per_group[r.group]);
    m.episodes.push_back(r);
  }
  Finish(&m.all);
  for (auto& [group, g] : m.per_group) Finish(&g);
  return m;
}

PushTMetrics RunPushTEval(const PushTRunOptions& o) {
  auto store = store::Store::Open(o.store);
  std::vector<uint64_t> ids;
  for (uint64_t e = 0; e < store->num_episodes(); ++e) ids.push_back(e);
  std::vector<PushTStart> starts = PushTStarts(*store, ids, "recorded");
  if (starts.empty())
    Fail("{}: no episode has a PushT initial_state (ingest it with vlaf ingest zarr)", o.store.string());
  if (o.max_episodes > 0 && static_cast<int>(starts.size()) > o.max_episodes)
    starts.resize(static_cast<size_t>(o.max_episodes));
  std::vector<std::vector<std::vector<float>>> recorded;  // per recorded start: its actions
  for (const PushTStart& s : starts) {
    const store::EpisodeRecord& ep = store->episode(s.episode);
    if (store->action_dim() < 2)
      Fail("{}: actions have {} dimensions, PushT takes 2", o.store.string(), store->action_dim());
    std::vector<std::vector<float>> actions;
    for (uint64_t j = ep.first_frame; j < ep.first_frame + ep.length; ++j) {
      const float* a = store->frame(j).action();
      actions.push_back({a[0], a[1]});
    }
    recorded.push_back(std::move(actions));
  }
  if (!o.make_policy) {
    if (o.policy == "replay" && o.resets > 0)
      Fail("the replay policy has recorded actions for recorded starts only; pass --resets 0");
    if (o.policy != "replay" && o.policy != "random") Fail("PushT policy \"{}\" is not replay or random", o.policy);
  }
  const std::string dataset = store->manifest().datasets[store->episode(starts.front().episode).dataset].spec.name;
  for (const PushTStart& s : PushTSeededStarts(o.resets, o.first_seed)) starts.push_back(s);
  PushTEvalOptions eval = o.eval;
  if (eval.instruction.empty()) eval.instruction = std::string(store->str(store->episode(0).instruction));
  return EvaluatePushT(starts, eval, [&](uint64_t seed) -> std::unique_ptr<Policy> {
    if (o.make_policy) return o.make_policy(dataset, seed);
    if (o.policy == "random") return MakeRandomPushTPolicy(seed);
    return MakeReplayPolicy(recorded.at(static_cast<size_t>(seed - eval.seed)));
  });
}

}  // namespace vlaf::sim
