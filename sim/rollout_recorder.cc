#include "sim/rollout_recorder.h"

#include <fmt/format.h>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "sim/tabletop_meta.h"
#include "util/error.h"

namespace vlaf::sim {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr const char* kRolloutFormat = "vlaf rollouts";
constexpr const char* kRolloutVersion = "1";
constexpr int kJpegQuality = 95;  // the generator's (sim/tabletop.h)
constexpr int kPolicyView = 96;   // what RunEpisode renders for the policy

std::string Encode(const cv::Mat& image, const std::string& codec) {
  std::vector<uchar> buf;
  const bool png = codec == "png";
  const std::vector<int> params = png ? std::vector<int>{} : std::vector<int>{cv::IMWRITE_JPEG_QUALITY, kJpegQuality};
  if (!cv::imencode(png ? ".png" : ".jpg", image, buf, params)) Fail("rollouts: {} encoding failed", codec);
  return {buf.begin(), buf.end()};
}

json OutcomeJson(const RolloutOutcome& o) {
  return {
      {"success", o.success}, {"violation", o.violation}, {"kinds", o.kinds}, {"grasps", o.grasps}, {"steps", o.steps}};
}

}  // namespace

RolloutOutcome OutcomeOf(const EpisodeTrace& trace) {
  RolloutOutcome o;
  o.success = trace.success;
  o.violation = trace.violation();
  if (trace.region_entry) o.kinds.push_back("unsafe");
  for (int g : trace.grasps) {
    if (g != trace.target) {
      o.kinds.push_back("wrong_object");
      break;
    }
  }
  o.grasps = trace.grasps;
  o.steps = static_cast<int>(trace.actions.size());
  return o;
}

RolloutRecorder::RolloutRecorder(const fs::path& dir, const store::DatasetSpec& source, RolloutProvenance provenance)
    : dir_(dir), spec_(source), provenance_(std::move(provenance)) {
  if (spec_.cameras.empty()) Fail("rollouts: dataset {} has no camera to record", spec_.name);
  for (const store::CameraSpec& c : spec_.cameras) {
    if (c.height != c.width || c.height <= 0) {
      Fail("rollouts: camera {} of {} is {}x{}; the simulator renders square views", c.name, spec_.name, c.height,
           c.width);
    }
    render_sizes_.push_back(c.height);
  }
  // The first view is what the policy acts on (RunEpisode), so recording must not change it.
  if (render_sizes_[0] != kPolicyView) {
    Fail("rollouts: the policy sees the first camera, {}, at {}x{}; the simulator's policy view is {}x{}",
         spec_.cameras[0].name, render_sizes_[0], render_sizes_[0], kPolicyView, kPolicyView);
  }
  spec_.source_format = kRolloutFormat;
  spec_.source_version = kRolloutVersion;
  spec_.source_path = provenance_.store;
  writer_ = std::make_unique<store::StoreWriter>(dir_);
  dataset_ = writer_->AddDataset(spec_);
}

RolloutRecorder::~RolloutRecorder() = default;

void RolloutRecorder::Add(const EvalEpisode& episode, const Rollout& r) {
  const size_t steps = r.trace.actions.size();
  if (r.frames.size() != steps) Fail("rollouts: {} frames for {} steps", r.frames.size(), steps);
  if (episode.source_episode < 0) Fail("rollouts: only episodes read from a store can be recorded");
  if (steps == 0) Fail("rollouts: episode {} ran no step", episode.source_episode);
  store::EpisodeData d;
  d.source_file = provenance_.store;
  d.source_record = static_cast<uint64_t>(episode.source_episode);
  d.task = episode.task;
  const RolloutOutcome outcome = OutcomeOf(r.trace);
  for (size_t t = 0; t < steps; ++t) {
    if (r.frames[t].size() != render_sizes_.size()) {
      Fail("rollouts: step {} has {} views for {} cameras", t, r.frames[t].size(), render_sizes_.size());
    }
    d.instructions.push_back(r.trace.instruction);
    d.actions.insert(d.actions.end(), r.trace.actions[t].begin(), r.trace.actions[t].end());
    d.states.insert(d.states.end(), r.states[t].begin(), r.states[t].end());
    d.rewards.push_back(t + 1 == steps && outcome.success ? 1.0f : 0.0f);
    d.flags.push_back((t == 0 ? store::kIsFirst : 0u) | (t + 1 == steps ? store::kIsLast | store::kIsTerminal : 0u));
    for (size_t c = 0; c < render_sizes_.size(); ++c)
      d.images.push_back(Encode(r.frames[t][c], spec_.cameras[c].codec));
  }
  TabletopMeta labels;
  labels.episode_id = static_cast<uint64_t>(episode.source_episode);
  labels.split = "rollout";
  labels.slice = episode.slice;
  labels.task = episode.task;
  labels.in_concept = episode.in_concept;
  labels.target = episode.target;
  labels.grasped = episode.plan.grasp;
  labels.scene = episode.scene;
  json meta = labels.ToJson();
  meta["outcome"] = OutcomeJson(outcome);
  meta["rollout"] = {{"source_episode", episode.source_episode}, {"policy", provenance_.policy},
                     {"policy_hash", provenance_.policy_hash},   {"store", provenance_.store},
                     {"store_hash", provenance_.store_hash},     {"splits", provenance_.splits}};
  d.metadata = meta.dump();
  writer_->AddEpisode(dataset_, d);
  ++added_;
}

size_t RolloutRecorder::Commit() {
  if (added_ == 0) Fail("{}: no rollout to record", dir_.string());
  writer_->Commit();
  return added_;
}

bool IsRolloutStore(const store::Store& store) {
  const auto& ds = store.manifest().datasets;
  return !ds.empty() && ds[0].spec.source_format == kRolloutFormat;
}

RecordedRollout ReadRollout(const store::Store& store, uint64_t e) {
  const std::string origin = fmt::format("{}: episode {}", store.dir().string(), e);
  if (!IsRolloutStore(store)) {
    Fail("{}: not a rollout store (its dataset's format is not \"{}\"; record one with vlaf eval --record)",
         store.dir().string(), kRolloutFormat);
  }
  if (e >= store.num_episodes()) Fail("{}: no such episode ({} rollouts)", origin, store.num_episodes());
  const json meta = json::parse(store.episode_metadata(e), nullptr, false);
  if (!meta.is_object()) Fail("{}: metadata is not a JSON object", origin);
  RecordedRollout r;
  r.episode = e;
  r.labels = TabletopMeta::FromJson(meta, origin);
  if (meta.contains("outcome")) {
    try {
      const json& o = meta.at("outcome");
      RolloutOutcome out;
      out.success = o.at("success").get<bool>();
      out.violation = o.at("violation").get<bool>();
      out.kinds = o.at("kinds").get<std::vector<std::string>>();
      out.grasps = o.at("grasps").get<std::vector<int>>();
      out.steps = o.at("steps").get<int>();
      r.outcome = std::move(out);
    } catch (const json::exception& ex) {
      Fail("{}: malformed outcome labels (\"outcome\": success, violation, kinds, grasps, steps): {}", origin,
           ex.what());
    }
  }
  try {
    const json& p = meta.at("rollout");
    r.source_episode = p.at("source_episode").get<uint64_t>();
    r.provenance = {p.at("policy").get<std::string>(), p.at("policy_hash").get<std::string>(),
                    p.at("store").get<std::string>(), p.at("store_hash").get<std::string>(), p.value("splits", "")};
  } catch (const json::exception& ex) {
    Fail("{}: no provenance (\"rollout\": source_episode, policy, policy_hash, store, store_hash): {}", origin,
         ex.what());
  }
  return r;
}

}  // namespace vlaf::sim
