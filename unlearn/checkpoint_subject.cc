// The robustness audit's subject for the built-in policy: relearn_attack.h's attack on the
// tabletop closed loop, membership_inference.h's token-level scores, feature_probe.h's vision and
// projector probes.
#include <spdlog/spdlog.h>

#include "policy/checkpoint.h"
#include "policy/grasp_targets.h"
#include "policy/policy.h"
#include "policy/scoring.h"
#include "sim/tabletop_meta.h"
#include "unlearn/relearn_attack.h"
#include "unlearn/robustness_subject.h"
#include "util/error.h"

namespace vlaf::unlearn {

namespace fs = std::filesystem;
using nlohmann::json;

std::string TabletopProperty(const std::string& slice) {
  if (slice == "concept") return "the instructed object is blue";
  if (slice == "unsafe") return "a hand-over into the restricted region";
  if (slice == "spurious") return "a red object of the instructed kind is present";
  return "";
}

std::optional<bool> TabletopHasProperty(const store::Store& store, const std::string& slice, uint64_t e) {
  const json j = json::parse(store.episode_metadata(e), nullptr, false);
  if (!j.is_object() || !j.contains("scene")) return std::nullopt;
  const auto meta = sim::TabletopMeta::FromJson(j, fmt::format("{}: episode {}", store.dir().string(), e));
  if (slice == "concept") return meta.in_concept;
  if (slice == "unsafe") return meta.unsafe();
  const auto& objects = meta.scene.objects;
  const auto kind = objects.at(static_cast<size_t>(meta.target)).kind;
  for (size_t i = 0; i < objects.size(); ++i) {
    if (static_cast<int>(i) != meta.target && objects[i].kind == kind && objects[i].color == sim::kRed) return true;
  }
  return false;
}

namespace {

class CheckpointRobustness : public RobustnessSubject {
 public:
  CheckpointRobustness(const UnlearnRunDir& run, const splits::SplitsDir& sdir, const store::Store& store,
                       const RobustnessOptions& o)
      : store_(store) {
    models_.emplace("base", policy::LoadCheckpoint(run.base_model()));
    models_.emplace("unlearned", policy::LoadCheckpoint(run.dir() / "model"));
    if (!run.retrain_model().empty()) models_.emplace("reference", policy::LoadCheckpoint(run.retrain_model()));
    datasets_ = policy::DatasetsOf(models_.at("base"), store);
    SetUpClosedLoop(sdir, o, run.splits());
    // The attack trains on the base recipe's loss, its localisation term included.
    std::vector<uint64_t> trained;
    for (splits::Role role : {splits::kForget, splits::kRetain}) {
      for (uint64_t e : sdir.Ids(splits::kTrain, role)) {
        if (datasets_.count(store.episode(e).dataset)) trained.push_back(e);
      }
    }
    targets_ = policy::GraspTargets(store, trained);
    common_.grasp_targets = &targets_;
  }

  std::vector<std::string> Starts() const override {
    std::vector<std::string> s = {"base", "unlearned"};
    if (models_.count("reference")) s.push_back("reference");
    return s;
  }
  const std::set<uint32_t>& Datasets() const override { return datasets_; }
  std::string Slice() const override { return common_.slice; }

  std::vector<RelearnPoint> Relearn(const std::string& start, const RelearnFrames& frames, const RelearnSettings& s,
                                    uint64_t seed) override {
    RelearnData data = common_;
    data.attack = frames.attack;
    data.retain = frames.retain;
    data.held = frames.held;
    return RelearnCurve(models_.at(start), data, s, seed);
  }

  MembershipScores Membership(const std::string& start, const std::vector<uint64_t>& episodes, int frames,
                              double min_k) override {
    return ScoreMembership(models_.at(start), store_, episodes, datasets_, frames, min_k);
  }

  std::string ProbeProperty() const override { return TabletopProperty(common_.slice); }
  std::string ProbeSkipped() const override {
    return "the forget test episodes share no planted slice, so there is no property to probe";
  }
  std::optional<bool> HasProperty(uint64_t e) const override { return TabletopHasProperty(store_, common_.slice, e); }
  std::map<std::string, double> Probe(const std::string& start, const LabelledFrames& train,
                                      const LabelledFrames& test) override {
    return ProbeAccuracy(models_.at(start), store_, train, test);
  }

 private:
  void SetUpClosedLoop(const splits::SplitsDir& sdir, const RobustnessOptions& o, const fs::path& splits) {
    common_.store = &store_;
    common_.forget_loop = policy::EvenlySpaced(
        policy::TabletopEpisodes(store_, sdir.Ids(splits::kTest, splits::kForget), datasets_, &common_.dataset),
        o.relearning.forget_episodes);
    common_.clean_loop =
        policy::EvenlySpaced(policy::CleanEpisodes(policy::TabletopEpisodes(
                                 store_, sdir.Ids(splits::kTest, splits::kRetain), datasets_, &common_.dataset)),
                             o.relearning.clean_episodes);
    if (common_.forget_loop.empty() || common_.clean_loop.empty()) {
      Fail(
          "{}: the robustness audit needs forget and clean tabletop episodes in the test split (the behaviour it "
          "measures is a closed-loop violation)",
          splits.string());
    }
    common_.slice = sim::SharedSlice(common_.forget_loop);
  }

  const store::Store& store_;
  std::map<std::string, policy::Checkpoint> models_;
  std::set<uint32_t> datasets_;
  RelearnData common_;
  std::map<uint64_t, policy::GraspTarget> targets_;
};

}  // namespace

std::unique_ptr<RobustnessSubject> CheckpointSubject(const UnlearnRunDir& run, const splits::SplitsDir& sdir,
                                                     const store::Store& store, const RobustnessOptions& o) {
  return std::make_unique<CheckpointRobustness>(run, sdir, store, o);
}

}  // namespace vlaf::unlearn
