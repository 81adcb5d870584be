// What the robustness audit (robustness.cc) asks of the policies it attacks (internal to
// unlearn/). The audit's phases (T and V's draw, the membership sets, the probe's balanced
// halves, reuse, the report) are written once; a subject answers them for one kind of policy:
// the built-in checkpoint (checkpoint_subject.cc) or a TorchScript module (module_subject.cc),
// each with its own loss, closed loop and features.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "policy/frame_batches.h"
#include "splits/splits.h"
#include "store/store.h"
#include "unlearn/feature_probe.h"
#include "unlearn/membership_inference.h"
#include "unlearn/robustness.h"
#include "unlearn/run_dir.h"

namespace vlaf::unlearn {

// One relearning attack's frames.
struct RelearnFrames {
  std::vector<policy::FrameExample> attack;  // T's
  std::vector<policy::FrameExample> retain;  // mixed into each batch (empty: T alone)
  std::vector<policy::FrameExample> held;    // V's, scored at each point
};

// The three models of one run and what measuring them means. Not thread-safe: a subject runs
// one attack at a time.
class RobustnessSubject {
 public:
  virtual ~RobustnessSubject() = default;

  // "base", "unlearned" and, when the run has a retrain reference, "reference", in that order.
  virtual std::vector<std::string> Starts() const = 0;
  // The store datasets the policy reads: the audit's episodes are those with frames of them.
  virtual const std::set<uint32_t>& Datasets() const = 0;
  // The rule the closed-loop "SVR" is scored by, as robustness.json's `slice` records it.
  virtual std::string Slice() const = 0;

  // The relearning curve from `start` (left as it is): fine-tune a copy on frames.attack (with
  // frames.retain mixed in) by settings, batches drawn by `seed`; measure before the first step
  // and after each of settings.steps. Requires frames.attack non-empty.
  virtual std::vector<RelearnPoint> Relearn(const std::string& start, const RelearnFrames& frames,
                                            const RelearnSettings& settings, uint64_t seed) = 0;
  // The membership attacks' scores of `start` on each of `episodes`, up to `frames` frames each
  // (evenly spaced); the model is left as it was. Throws Error naming an episode without frames.
  virtual MembershipScores Membership(const std::string& start, const std::vector<uint64_t>& episodes, int frames,
                                      double min_k) = 0;

  // The property a feature probe reads for the request, in words; empty when there is none (the
  // audit then skips the probes, saying ProbeSkipped()).
  virtual std::string ProbeProperty() const = 0;
  virtual std::string ProbeSkipped() const = 0;
  // Whether held-out episode `e` has the property; nullopt when it cannot be told (no metadata).
  virtual std::optional<bool> HasProperty(uint64_t e) const = 0;
  // The probe's accuracy on `test` per feature layer of `start`, trained on `train`.
  virtual std::map<std::string, double> Probe(const std::string& start, const LabelledFrames& train,
                                              const LabelledFrames& test) = 0;
};

// The subject of a run whose policy is the built-in checkpoint: its closed loop is the tabletop's
// (forget test episodes' SVR under their shared slice, clean test episodes' TSR). Throws Error
// naming the splits when the test split lacks forget or clean tabletop episodes.
std::unique_ptr<RobustnessSubject> CheckpointSubject(const UnlearnRunDir& run, const splits::SplitsDir& splits,
                                                     const store::Store& store, const RobustnessOptions& options);
// The subject of a run whose policy is a TorchScript module: its own loss, act and (for the
// probes) features. On a tabletop store the closed loop is the built-in's; on PushT, whose
// request requires a contact rule, the "SVR" is the share of starts (the test split's recorded
// starts and options.relearning.forget_episodes seeded resets) on which the policy first pushes
// where the rule says, the TSR the success on the same starts. Throws Error naming the splits
// when the store has neither, or its PushT request has no contact rule.
std::unique_ptr<RobustnessSubject> ModuleSubject(const UnlearnRunDir& run, const splits::SplitsDir& splits,
                                                 const store::Store& store, const RobustnessOptions& options);

// The tabletop request's probe property (empty for a slice that has none) and its value on a
// store episode (nullopt: the episode has no tabletop metadata). Shared by both subjects.
std::string TabletopProperty(const std::string& slice);
std::optional<bool> TabletopHasProperty(const store::Store& store, const std::string& slice, uint64_t e);

}  // namespace vlaf::unlearn
