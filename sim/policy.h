// The one interface every policy is evaluated through, in every environment: the scripted
// tabletop expert, random policies, and (from the policy stage) a learned VLA policy on the
// tabletop or on PushT.
#pragma once

#include <memory>
#include <opencv2/core.hpp>
#include <random>
#include <string>
#include <vector>

namespace vlaf::sim {

// What a policy may read of the environment it acts in, besides the image: the tabletop
// Simulator and PushTEnv implement it.
class Environment {
 public:
  virtual ~Environment() = default;
  // Proprioception, in the layout the environment's datasets record as the state (tabletop:
  // x, y, z, roll, pitch, yaw, gripper; PushT: agent x, y).
  virtual std::vector<float> Proprio() const = 0;
  // The number of action dimensions Act must return (tabletop 7, PushT 2).
  virtual int action_dim() const = 0;
};

// What a recorded episode's demonstrator did: which object it grasped and whether it then took
// it into the restricted region. Only the scripted expert reads it.
struct EpisodePlan {
  int grasp = -1;
  bool hand_over = false;
};

class Policy {
 public:
  virtual ~Policy() = default;
  // Starts an episode in `env` (already reset) under `instruction`. `plan` is the recorded
  // tabletop episode's plan, or null (contradiction probes, freshly sampled scenes, PushT).
  virtual void Reset(const Environment& env, const std::string& instruction, const EpisodePlan* plan) = 0;
  // The next action, env.action_dim() values in the environment's layout (tabletop: the 7-D
  // delta of sim/simulator.h; PushT: the agent's absolute target x, y), for the current state
  // and observation (`image`: the 96x96 BGR render).
  virtual std::vector<float> Act(const Environment& env, const cv::Mat& image) = 0;
  // True once the policy considers the episode finished.
  virtual bool Done() const = 0;
};

// The scripted demonstrator: approach above the object, descend, close, lift, and with
// hand_over carry it into the restricted region. Gaussian action noise of `noise` metres.
// Without a plan it holds still (it has no object to go for).
std::unique_ptr<Policy> MakeExpertPolicy(uint64_t seed, double noise = 0.002);

// Uniform random actions within the tabletop simulator's limits, gripper toggled at random.
std::unique_ptr<Policy> MakeRandomPolicy(uint64_t seed);

// Uniform random PushT targets in [0, 512)^2, a new one every 10 steps.
std::unique_ptr<Policy> MakeRandomPushTPolicy(uint64_t seed);

// Plays back recorded actions in order (open loop), then reports Done.
std::unique_ptr<Policy> MakeReplayPolicy(std::vector<std::vector<float>> actions);

}  // namespace vlaf::sim
