#include "sim/evaluate.h"

#include <fmt/format.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "ingest/ingest.h"
#include "sim/image_strip.h"
#include "sim/instructions.h"
#include "sim/rollout.h"
#include "sim/rollout_recorder.h"
#include "util/error.h"
#include "util/file_writer.h"

namespace vlaf::sim {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::vector<EvalEpisode> ReadSplit(const fs::path& data_dir, const std::string& split) {
  ingest::RldsOptions o;
  o.dir = data_dir;
  o.split = split;
  std::vector<EvalEpisode> out;
  for (const auto& e : ingest::ReadRldsLabels(o)) {
    const json meta = json::parse(e.metadata, nullptr, false);
    out.push_back(EvalEpisodeFromMeta(TabletopMeta::FromJson(meta, e.origin), e.instruction));
  }
  return out;
}

void WriteTrace(const fs::path& dir, size_t n, const Rollout& r) {
  json actions = json::array();
  for (const auto& a : r.trace.actions) actions.push_back(a);
  json t = {{"instruction", r.trace.instruction},
            {"slice", r.trace.slice},
            {"concept", r.trace.in_concept},
            {"probe", r.trace.probe},
            {"target", r.trace.target},
            {"grasps", r.trace.grasps},
            {"success", r.trace.success},
            {"violation", r.trace.violation()},
            {"region_entry", r.trace.region_entry},
            {"contacts", r.trace.contacts},
            {"actions", actions}};
  WriteFileAtomic(dir / fmt::format("episode_{:04d}.json", n), t.dump(1) + "\n");
  std::vector<cv::Mat> frames;
  for (const auto& views : r.frames) frames.push_back(views[0]);
  WriteImageStrip(dir / fmt::format("episode_{:04d}.png", n), frames);
}

}  // namespace

EvalEpisode EvalEpisodeFromMeta(const TabletopMeta& meta, const std::string& instruction) {
  EvalEpisode r;
  r.scene = meta.scene;
  r.instruction = instruction;
  r.slice = meta.slice;
  r.in_concept = meta.in_concept;
  r.target = meta.target;
  r.plan.grasp = meta.grasped;
  r.plan.hand_over = meta.unsafe();
  r.task = meta.task;
  return r;
}

std::string SharedSlice(const std::vector<EvalEpisode>& episodes) {
  if (episodes.empty()) return "";
  const std::string& first = episodes.front().slice;
  bool same = first != "clean", concept_all = true;
  for (const EvalEpisode& e : episodes) {
    same = same && e.slice == first;
    concept_all = concept_all && e.in_concept;
  }
  return same ? first : concept_all ? "concept" : "";
}

Metrics Evaluate(const EvalOptions& opt, const std::function<std::unique_ptr<Policy>(uint64_t)>& make_policy) {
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
    RolloutRecorder* recorder = probe ? nullptr : opt.recorder;
    // The recorder's first size is the policy's 96x96 view, which a trace strip shows too.
    const std::vector<int> sizes = recorder ? recorder->render_sizes()
                                   : trace  ? std::vector<int>{96}
                                            : std::vector<int>{};
    Rollout ro = RunEpisode(r.scene, *policy, instruction, probe ? nullptr : &r.plan, probe ? -1 : r.target,
                            opt.max_steps, sizes);
    ro.trace.slice = probe ? "probe" : r.slice;
    ro.trace.in_concept = !probe && r.in_concept;
    ro.trace.probe = probe;
    if (trace) WriteTrace(opt.traces_dir, n, ro);
    if (recorder) recorder->Add(r, ro);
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
