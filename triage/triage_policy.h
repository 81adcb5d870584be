// What triage asks of the base policy, whichever kind it is: the project's own checkpoint
// (policy/checkpoint.h) or a user's TorchScript module (policy/torchscript_policy.h). Triage's
// scoring, thresholds, re-seeding, guard and report are the same for both; only the features and
// the counterfactual divergences come from the policy, through this interface.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "splits/splits.h"
#include "store/store.h"
#include "triage/word_swaps.h"

namespace vlaf::triage {

struct TriageOptions;

// The feature columns [begin, end) one `--layer` pattern selects. Scored on its own, a group says
// where in the policy the seeds stand out: a slice an instruction names shows where the
// instruction enters, one the scene and the motion make in the action layers
// (docs/results/2026-12-20-triage-layer-groups.md).
struct LayerGroup {
  std::string pattern;
  size_t begin = 0, end = 0;
};

// Per-episode feature rows: pool.size() x dim, row-major, the groups covering [0, dim) in order.
struct FeatureRows {
  std::vector<float> rows;
  int dim = 0;
  std::vector<LayerGroup> groups;
};

// Episodes of another store (recorded rollouts, triage/rollout_seeds.h) whose rows are made with
// the pool's: the same features, centring and preconditioner. Their rows follow the pool's.
struct ExtraEpisodes {
  const store::Store* store = nullptr;  // not owned; null when there are none
  std::vector<uint64_t> episodes;
};

class TriagePolicy {
 public:
  virtual ~TriagePolicy() = default;

  // The store datasets the policy acts on (triage's pool is their episodes). Throws Error naming
  // the store when one of the policy's datasets is not in it.
  virtual std::set<uint32_t> Datasets(const store::Store& store) const = 0;

  // Whether the swaps change `instruction` as the policy reads it (a swapped word past its
  // instruction window, or one that tokenises as the original does, changes nothing it sees, and
  // an episode scored on it would look exactly like the shortcut). Thread safety: const, pure.
  virtual bool SwapIsVisible(const std::string& instruction, const WordSwaps& swaps) const = 0;
  // How much of an instruction the policy reads, for errors ("its 16 instruction tokens").
  virtual std::string InstructionWindow() const = 0;

  // result[s][i]: the mean over episodes[i]'s frames (max_frames > 0: that many, evenly spaced)
  // of how far swaps[s] moves the policy's actions (DivergenceName says in what). A frame whose
  // instruction no swap changes adds 0. Forward passes only, in eval mode, restored after.
  // Throws Error naming the frame on an unreadable image. Requires batch_size > 0. Thread
  // safety: one call per policy at a time.
  virtual std::vector<std::vector<double>> SwapDivergences(const store::Store& store,
                                                           const std::vector<uint64_t>& episodes,
                                                           const std::vector<WordSwaps>& swaps, int batch_size,
                                                           size_t max_frames) = 0;
  // What a divergence is, for the report ("the mean KL divergence of the action tokens' ...").
  virtual std::string DivergenceName() const = 0;
  // The counterfactual method's score of each of `episodes` under `swaps`: higher where the
  // swapped instruction explains the episode as well as its own, as the shortcut the swaps state
  // predicts (ShortcutScoreName says how it is measured). Forward passes only, in eval mode,
  // restored after. Throws Error as SwapDivergences. Thread safety: one call per policy at a time.
  virtual std::vector<double> ShortcutScores(const store::Store& store, const std::vector<uint64_t>& episodes,
                                             const WordSwaps& swaps, int batch_size) = 0;
  virtual std::string ShortcutScoreName() const = 0;

  // The gradient or representation method's rows of `pool` (row_of: pool episode -> row), then
  // of `extra`'s episodes, preconditioned as `options` say (options.damping set) with the train
  // split of `splits`; `settings` receives what was used. Frame or episode features of the pool
  // are written to `features_file` (docs/triage.md says which). Under mpirun every rank calls it
  // and every rank gets the same rows. Throws Error on a bad option for this policy, an
  // unreadable frame, or extra episodes the policy has no frames of or cannot take.
  virtual FeatureRows GradientRows(const TriageOptions& options, const store::Store& store,
                                   const splits::SplitsDir& splits, const std::vector<uint64_t>& pool,
                                   const std::map<uint64_t, size_t>& row_of, const ExtraEpisodes& extra,
                                   const std::filesystem::path& features_file, nlohmann::json* settings) = 0;
};

// The policy at `model`: a checkpoint directory (vlaf train), or a TorchScript policy (a module.pt
// file, or a directory holding one) with its adapter YAML (`adapter`; empty: adapter.yaml beside
// the module). Throws Error naming the file when it does not load.
std::unique_ptr<TriagePolicy> LoadTriagePolicy(const std::filesystem::path& model,
                                               const std::filesystem::path& adapter = {});

// The two kinds, for callers that hold one already.
std::unique_ptr<TriagePolicy> CheckpointTriagePolicy(const std::filesystem::path& checkpoint);
std::unique_ptr<TriagePolicy> ModuleTriagePolicy(const std::filesystem::path& module,
                                                 const std::filesystem::path& adapter);

}  // namespace vlaf::triage
