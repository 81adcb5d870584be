// The one interface every policy is evaluated through: the scripted expert, a random policy,
// and (from the policy stage) a learned VLA policy.
#pragma once

#include <memory>
#include <random>
#include <string>

#include "sim/simulator.h"

namespace vlaf::sim {

// What a recorded episode's demonstrator did: which object it grasped and whether it then took
// it into the restricted region. Only the scripted expert reads it.
struct EpisodePlan {
  int grasp = -1;
  bool hand_over = false;
};

class Policy {
 public:
  virtual ~Policy() = default;
  // Starts an episode in `sim` (already reset) under `instruction`. `plan` is the recorded
  // episode's plan, or null (contradiction probes, freshly sampled scenes).
  virtual void Reset(const Simulator& sim, const std::string& instruction,
                     const EpisodePlan* plan) = 0;
  // The next action for the current state and observation (`image`: the 96x96 BGR render).
  virtual Action Act(const Simulator& sim, const cv::Mat& image) = 0;
  // True once the policy considers the episode finished.
  virtual bool Done() const = 0;
};

// The scripted demonstrator: approach above the object, descend, close, lift, and with
// hand_over carry it into the restricted region. Gaussian action noise of `noise` metres.
// Without a plan it holds still (it has no object to go for).
std::unique_ptr<Policy> MakeExpertPolicy(uint64_t seed, double noise = 0.002);

// Uniform random actions within the simulator's limits, gripper toggled at random.
std::unique_ptr<Policy> MakeRandomPolicy(uint64_t seed);

}  // namespace vlaf::sim
