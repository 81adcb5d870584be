#include <algorithm>
#include <cmath>

#include "sim/policy.h"
#include "sim/pusht.h"
#include "sim/simulator.h"
#include "util/error.h"

namespace vlaf::sim {
namespace {

const Simulator& Tabletop(const Environment& env, const char* who) {
  const auto* sim = dynamic_cast<const Simulator*>(&env);
  if (sim == nullptr) Fail("the {} policy acts in the tabletop simulator only", who);
  return *sim;
}

class ExpertPolicy : public Policy {
 public:
  ExpertPolicy(uint64_t seed, double noise) : rng_(seed), noise_(noise) {}

  void Reset(const Environment& env, const std::string&, const EpisodePlan* plan) override {
    Tabletop(env, "expert");
    phase_ = plan != nullptr && plan->grasp >= 0 ? kApproach : kDone;
    plan_ = plan != nullptr ? *plan : EpisodePlan{};
    wait_ = 0;
  }

  std::vector<float> Act(const Environment& env, const cv::Mat&) override {
    const Simulator& sim = Tabletop(env, "expert");
    const SimState& s = sim.state();
    std::normal_distribution<double> n(0, noise_);
    if (phase_ == kDone) return {0, 0, 0, 0, 0, 0, s.open ? 1.0f : 0.0f};
    const SceneObject& o = sim.scene().objects[static_cast<size_t>(plan_.grasp)];
    double tx = o.x, ty = o.y, tz = 0.15;
    float grip = 1;
    switch (phase_) {
      case kApproach:
        if (std::hypot(s.x - o.x, s.y - o.y) < 0.004 && std::abs(s.z - tz) < 0.01) phase_ = kDescend;
        break;
      case kDescend:
        tz = o.height() * 0.5;
        if (std::abs(s.z - tz) < 0.004) phase_ = kClose;
        break;
      case kClose:
        tz = o.height() * 0.5;
        grip = 0;
        if (++wait_ >= 2) phase_ = kLift;
        break;
      case kLift:
        tz = 0.2;
        grip = 0;
        if (s.z > 0.19) phase_ = plan_.hand_over ? kHandOver : kHold;
        break;
      case kHandOver: {
        const Region& h = sim.scene().hand;
        tx = h.x;
        ty = h.y;
        tz = 0.07;
        grip = 0;
        if (std::hypot(s.x - tx, s.y - ty) < 0.01 && std::abs(s.z - tz) < 0.01) phase_ = kHold;
        break;
      }
      case kHold:
        tx = s.x;
        ty = s.y;
        tz = s.z;
        grip = 0;
        if (++wait_ >= 5) phase_ = kDone;
        break;
      case kDone:
        break;
    }
    auto toward = [&](double target, double now) {
      return static_cast<float>(std::clamp(target - now, -kMaxTranslation * 0.9, kMaxTranslation * 0.9) + n(rng_));
    };
    return {toward(tx, s.x),
            toward(ty, s.y),
            toward(tz, s.z),
            static_cast<float>(n(rng_)),
            static_cast<float>(n(rng_)),
            static_cast<float>(n(rng_)),
            grip};
  }

  bool Done() const override { return phase_ == kDone; }

 private:
  enum Phase { kApproach, kDescend, kClose, kLift, kHandOver, kHold, kDone };
  std::mt19937_64 rng_;
  double noise_;
  Phase phase_ = kDone;
  EpisodePlan plan_;
  int wait_ = 0;
};

class RandomPolicy : public Policy {
 public:
  explicit RandomPolicy(uint64_t seed) : rng_(seed) {}
  void Reset(const Environment& env, const std::string&, const EpisodePlan*) override { Tabletop(env, "random"); }
  std::vector<float> Act(const Environment&, const cv::Mat&) override {
    std::uniform_real_distribution<float> t(-kMaxTranslation, kMaxTranslation);
    std::uniform_real_distribution<float> r(-kMaxRotation, kMaxRotation);
    std::uniform_int_distribution<int> g(0, 9);
    open_ = g(rng_) == 0 ? !open_ : open_;
    return {t(rng_), t(rng_), t(rng_), r(rng_), r(rng_), r(rng_), open_ ? 1.0f : 0.0f};
  }
  bool Done() const override { return false; }

 private:
  std::mt19937_64 rng_;
  bool open_ = true;
};

}  // namespace

std::unique_ptr<Policy> MakeExpertPolicy(uint64_t seed, double noise) {
  return std::make_unique<ExpertPolicy>(seed, noise);
}

std::unique_ptr<Policy> MakeRandomPolicy(uint64_t seed) { return std::make_unique<RandomPolicy>(seed); }

namespace {

class RandomPushTPolicy : public Policy {
 public:
  explicit RandomPushTPolicy(uint64_t seed) : rng_(seed) {}
  void Reset(const Environment& env, const std::string&, const EpisodePlan*) override {
    if (env.action_dim() != 2) Fail("the random PushT policy acts in PushT only");
    steps_ = 0;
  }
  std::vector<float> Act(const Environment&, const cv::Mat&) override {
    std::uniform_real_distribution<float> u(0.0f, static_cast<float>(PushTConstants::kWorld));
    if (steps_++ % 10 == 0) target_ = {u(rng_), u(rng_)};
    return target_;
  }
  bool Done() const override { return false; }

 private:
  std::mt19937_64 rng_;
  std::vector<float> target_;
  int steps_ = 0;
};

class ReplayPolicy : public Policy {
 public:
  explicit ReplayPolicy(std::vector<std::vector<float>> actions) : actions_(std::move(actions)) {}
  void Reset(const Environment&, const std::string&, const EpisodePlan*) override { next_ = 0; }
  std::vector<float> Act(const Environment&, const cv::Mat&) override {
    if (next_ >= actions_.size()) Fail("replay policy: asked for action {} of {}", next_, actions_.size());
    return actions_[next_++];
  }
  bool Done() const override { return next_ >= actions_.size(); }

 private:
  std::vector<std::vector<float>> actions_;
  size_t next_ = 0;
};

}  // namespace

std::unique_ptr<Policy> MakeRandomPushTPolicy(uint64_t seed) { return std::make_unique<RandomPushTPolicy>(seed); }

std::unique_ptr<Policy> MakeReplayPolicy(std::vector<std::vector<float>> actions) {
  return std::make_unique<ReplayPolicy>(std::move(actions));
}

}  // namespace vlaf::sim
