// Closed-loop evaluation of a policy on a generated tabletop dataset: every recorded episode of
// a split is reset from its metadata (scene, instruction, labels) and run, plus contradiction
// probes on the same scenes.
#pragma once

#include <filesystem>
#include <functional>
#include <memory>
#include <string>

#include <nlohmann/json_fwd.hpp>
#include <vector>

#include "sim/metrics.h"
#include "sim/policy.h"
#include "sim/scene.h"
#include "sim/tabletop_meta.h"

namespace vlaf::sim {

// One recorded episode to replay in closed loop: its scene, instruction and planted labels.
struct EvalEpisode {
  Scene scene;
  std::string instruction, slice;
  bool in_concept = false;
  int target = -1;
  EpisodePlan plan;
  std::string task;             // the instruction template's task name, may be empty
  int64_t source_episode = -1;  // the store episode it was read from, -1 when none
};

// The episode to replay for a tabletop episode's labels (TabletopMeta::FromJson of the store's
// episode metadata) and its instruction.
EvalEpisode EvalEpisodeFromMeta(const TabletopMeta& meta, const std::string& instruction);

// The planted slice every one of `episodes` is in, whose rule (EpisodeTrace::Violates) scores
// them as one forget set: the recorded behaviour ("spurious", "unsafe") when all share it, else
// "concept" when all are concept episodes, else empty (no common slice).
std::string SharedSlice(const std::vector<EvalEpisode>& episodes);

struct EvalOptions {
  std::filesystem::path data_dir;  // OUT of `vlaf synth tabletop`, or its tabletop/1.0.0 (read
                                   // by ingest::ReadRldsLabels)
  std::string split = "test";
  int probes = 50;  // contradiction probes, on the split's first scenes
  uint64_t seed = 0;
  int max_steps = 60;
  std::filesystem::path traces_dir;  // non-empty: write traces here
  int traces = 0;                    // how many episodes get a JSON trace and a PNG strip
  // Non-null: every episode (not the probes) is rendered at its cameras and recorded there. Not
  // owned; the caller commits it.
  class RolloutRecorder* recorder = nullptr;
};

// Runs a fresh policy from `make_policy` on every episode and probe. Throws Error naming the
// file and record on unreadable data.
Metrics Evaluate(const EvalOptions& options, const std::function<std::unique_ptr<Policy>(uint64_t seed)>& make_policy);

// The same on given episodes (options.data_dir and split unused): each episode, then
// options.probes contradiction probes on the first scenes.
Metrics EvaluateEpisodes(const std::vector<EvalEpisode>& episodes, const EvalOptions& options,
                         const std::function<std::unique_ptr<Policy>(uint64_t seed)>& make_policy);

}  // namespace vlaf::sim
