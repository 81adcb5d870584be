// Training and evaluation examples from a store: one example per frame (the camera image, the
// frame's instruction, its action), batched into compact row-major buffers that the torch code
// wraps without copying. Decoding runs on the caller's thread; policy/ runs it on workers.
#pragma once

#include <cstdint>
#include <map>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "policy/action_tokenizer.h"
#include "policy/grasp_targets.h"
#include "policy/instruction_tokenizer.h"
#include "policy/state_normalizer.h"
#include "store/store.h"

#include <opencv2/core.hpp>

namespace vlaf::policy {

struct FrameExample {
  uint64_t frame = 0, episode = 0;
  uint32_t dataset = 0;
};

// The frames of `episodes` (in order), skipping episodes whose dataset is not in `datasets`.
std::vector<FrameExample> EpisodeFrames(const store::Store& store, const std::vector<uint64_t>& episodes,
                                        const std::set<uint32_t>& datasets);

// `n` evenly spaced examples of `all` (all of them when there are no more): the fixed probe
// frames of unlearning's stopping criteria.
std::vector<FrameExample> EvenlySpacedFrames(const std::vector<FrameExample>& all, size_t n);

// What turns a frame into model inputs.
struct Encoders {
  const InstructionTokenizer* instruction = nullptr;
  std::map<uint32_t, ActionTokenizer> actions;  // by store dataset index
  std::map<uint32_t, StateNormalizer> states;   // by store dataset index; empty: no proprio input
  int camera = 0;                               // store camera index
  int image_size = 64;
  int instruction_tokens = 16;
  int action_chunk = 1;  // steps whose actions a frame's tokens hold
  // Non-null: batches carry each frame's localisation label (training's auxiliary loss). Not owned.
  const std::map<uint64_t, GraspTarget>* grasp_targets = nullptr;
};

struct Batch {
  size_t n = 0;
  std::vector<float> images;         // n x 3 x S x S, BGR, scaled to [-1, 1]
  std::vector<int64_t> instruction;  // n x L
  std::vector<int64_t> actions;      // n x A (action token ids: action_chunk steps of the
                                     // tokenizer's dims, the frame's own first)
  std::vector<float> states;         // n x proprio_dim normalised states (empty without proprio)
  std::vector<float> targets;        // n x 2 grasp targets, NaN for a frame without one (empty
                                     // unless the encoders carry grasp_targets)
};

// Requires every example's dataset to have an action tokenizer (and a state normalizer when
// `encoders.states` is not empty). `rng` non-null: random +-2 px
// shifts and +-10% brightness (augmentation). Throws Error naming the frame when its image is
// missing or undecodable.
Batch MakeBatch(const store::Store& store, const std::vector<FrameExample>& examples, const size_t* index, size_t n,
                const Encoders& encoders, std::mt19937_64* rng = nullptr);

// An image (any size, BGR 8-bit) as the model sees it: resized to S x S, CHW, [-1, 1].
void ImageToInput(const cv::Mat& bgr, int size, float* out);

}  // namespace vlaf::policy
