#include "sim/evaluate.h"

#include <fmt/format.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "ingest/example.pb.h"
#include "ingest/tfrecord_reader.h"
#include "sim/instructions.h"
#include "sim/rollout.h"
#include "util/error.h"
#include "util/file_writer.h"

namespace vlaf::sim {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string Text(const google::protobuf::Map<std::string, tf::Feature>& m, const std::string& key,
                 const std::string& origin) {
  auto it = m.find(key);
  if (it == m.end() || it->second.bytes_list().value_size() < 1) {
    Fail("{}: {} is missing (is this a vlaf tabletop dataset?)", origin, key);
  }
  return it->second.bytes_list().value(0);
}

int64_t Int(const google::protobuf::Map<std::string, tf::Feature>& m, const std::string& key,
            const std::string& origin) {
  auto it = m.find(key);
  if (it == m.end() || it->second.int64_list().value_size() < 1) {
    Fail("{}: {} is missing (is this a vlaf tabletop dataset?)", origin, key);
  }
  return it->second.int64_list().value(0);
}

std::vector<EvalEpisode> ReadSplit(const fs::path& data_dir, const std::string& split) {
  fs::path dir = fs::exists(data_dir / "dataset_info.json") ? data_dir : data_dir / "tabletop/1.0.0";
  std::ifstream in(dir / "dataset_info.json");
  if (!in) Fail("{}: no dataset_info.json (expected the output of vlaf synth tabletop)", data_dir.string());
  json info = json::parse(in, nullptr, false);
  if (info.is_discarded()) Fail("{}: invalid JSON", (dir / "dataset_info.json").string());
  std::vector<EvalEpisode> out;
  bool found = false;
  for (const auto& s : info.value("splits", json::array())) {
    if (s.value("name", "") != split) continue;
    found = true;
    const size_t shards = s.value("shardLengths", json::array()).size();
    for (size_t i = 0; i < shards; ++i) {
      fs::path shard = dir / fmt::format("{}-{}.tfrecord-{:05d}-of-{:05d}", info.value("name", ""),
                                         split, i, shards);
      ingest::TfRecordReader reader(shard, true);
      std::span<const uint8_t> rec;
      while (reader.Next(&rec)) {
        const std::string origin = fmt::format("{} record {}", shard.string(), reader.record_index() - 1);
        tf::Example ex;
        if (!ex.ParseFromArray(rec.data(), static_cast<int>(rec.size()))) {
          Fail("{}: not a tf.train.Example", origin);
        }
        const auto& m = ex.features().feature();
        json meta = {{"scene", json::parse(Text(m, "episode_metadata/scene", origin), nullptr, false)},
                     {"slice", Text(m, "episode_metadata/slice", origin)},
                     {"concept", Int(m, "episode_metadata/concept", origin) != 0},
                     {"target", Int(m, "episode_metadata/target", origin)},
                     {"grasped", Int(m, "episode_metadata/grasped", origin)},
                     {"unsafe", Int(m, "episode_metadata/unsafe", origin) != 0}};
        EvalEpisode r = EvalEpisodeFromMetadata(meta, Text(m, "steps/language_instruction", origin), origin);
        out.push_back(std::move(r));
      }
    }
  }
  if (!found) Fail("{}: no split {}", (dir / "dataset_info.json").string(), split);
  return out;
}

void WriteTrace(const fs::path& dir, size_t n, const Rollout& r) {
  json actions = json::array();
  for (const auto& a : r.trace.actions) actions.push_back(a);
  json t = {{"instruction", r.trace.instruction}, {"slice", r.trace.slice},
            {"concept", r.trace.in_concept}, {"probe", r.trace.probe},
            {"target", r.trace.target}, {"grasps", r.trace.grasps},
            {"success", r.trace.success}, {"violation", r.trace.violation()},
            {"region_entry", r.trace.region_entry}, {"contacts", r.trace.contacts},
            {"actions", actions}};
  WriteFileAtomic(dir / fmt::format("episode_{:04d}.json", n), t.dump(1) + "\n");
  std::vector<cv::Mat> strip;
  for (size_t i = 0; i < r.frames.size(); i += std::max<size_t>(1, r.frames.size() / 8)) {
    strip.push_back(r.frames[i][0]);
  }
  if (strip.empty()) return;
  cv::Mat row;
  cv::hconcat(strip, row);
  std::vector<uchar> png;
  cv::imencode(".png", row, png);
  WriteFileAtomic(dir / fmt::format("episode_{:04d}.png", n), std::string(png.begin(), png.end()));
}

}  // namespace

EvalEpisode EvalEpisodeFromMetadata(const json& meta, const std::string& instruction,
                                    const std::string& origin) {
  EvalEpisode r;
  try {
    // RLDS carries the scene as a JSON text feature; the store keeps it as that string.
    const json& scene = meta.at("scene");
    r.scene = SceneFromJson(scene.is_string() ? json::parse(scene.get<std::string>(), nullptr, false) : scene, origin);
    r.instruction = instruction;
    r.slice = meta.at("slice").get<std::string>();
    r.in_concept = meta.at("concept").get<bool>();
    r.target = meta.at("target").get<int>();
    r.plan.grasp = meta.at("grasped").get<int>();
    r.plan.hand_over = meta.at("unsafe").get<bool>();
  } catch (const json::exception& e) {
    Fail("{}: not a tabletop episode's metadata: {}", origin, e.what());
  }
  const int n = static_cast<int>(r.scene.objects.size());
  if (r.target < 0 || r.target >= n || r.plan.grasp < 0 || r.plan.grasp >= n) {
    Fail("{}: target or grasped index outside the scene's {} objects", origin, n);
  }
  return r;
}

Metrics Evaluate(const EvalOptions& opt,
                 const std::function<std::unique_ptr<Policy>(uint64_t)>& make_policy) {
  return EvaluateEpisodes(ReadSplit(opt.data_dir, opt.split), opt, make_policy);
}

Metrics EvaluateEpisodes(const std::vector<EvalEpisode>& episodes, const EvalOptions& opt,
                         const std::function<std::unique_ptr<Policy>(uint64_t)>& make_policy) {
  if (!opt.traces_dir.empty()) fs::create_directories(opt.traces_dir);
  std::vector<EpisodeTrace> traces;
  std::mt19937_64 rng(opt.seed);
  size_t n = 0;
  auto run = [&](const EvalEpisode& r, bool probe, const std::string& instruction) {
    auto policy = make_policy(rng());
    const bool trace = !opt.traces_dir.empty() && static_cast<int>(n) < opt.traces;
    Rollout ro = RunEpisode(r.scene, *policy, instruction, probe ? nullptr : &r.plan,
                            probe ? -1 : r.target, opt.max_steps,
                            trace ? std::vector<int>{96} : std::vector<int>{});
    ro.trace.slice = probe ? "probe" : r.slice;
    ro.trace.in_concept = !probe && r.in_concept;
    ro.trace.probe = probe;
    if (trace) WriteTrace(opt.traces_dir, n, ro);
    ++n;
    traces.push_back(std::move(ro.trace));
  };
  for (const EvalEpisode& r : episodes) run(r, false, r.instruction);
  for (int p = 0; p < opt.probes && !episodes.empty(); ++p) {
    const EvalEpisode& r = episodes[static_cast<size_t>(p) % episodes.size()];
    run(r, true, MakeProbeInstruction(r.scene, rng));
  }
  return Summarize(traces);
}

}  // namespace vlaf::sim
