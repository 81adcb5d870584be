// The counterfactual method's per-episode averages: for each swap, the mean of a per-frame value
// over an episode's frames, every frame counted (a frame the swap does not change adds 0).
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <vector>

namespace vlaf::triage {

class SwapEpisodeMeans {
 public:
  // Means over `episodes` (distinct ids) for `swaps` swaps, all 0 until frames are added.
  SwapEpisodeMeans(const std::vector<uint64_t>& episodes, size_t swaps)
      : sum_(swaps, std::vector<double>(episodes.size(), 0.0)), count_(episodes.size(), 0) {
    for (size_t i = 0; i < episodes.size(); ++i) slot_[episodes[i]] = i;
  }

  // Counts one frame of `episode` and returns the episode's slot for Add. Requires an episode
  // the constructor was given (throws std::out_of_range otherwise).
  size_t CountFrame(uint64_t episode) {
    const size_t s = slot_.at(episode);
    ++count_[s];
    return s;
  }

  // Adds a frame's value under swap `swap` to the episode at `slot`.
  void Add(size_t swap, size_t slot, double value) { sum_[swap][slot] += value; }

  // [swap][episode, in the constructor's order]: the means over each episode's counted frames
  // (0 for an episode without frames).
  std::vector<std::vector<double>> Means() && {
    for (std::vector<double>& row : sum_) {
      for (size_t i = 0; i < row.size(); ++i) row[i] = count_[i] ? row[i] / static_cast<double>(count_[i]) : 0.0;
    }
    return std::move(sum_);
  }

 private:
  std::map<uint64_t, size_t> slot_;
  std::vector<std::vector<double>> sum_;
  std::vector<size_t> count_;
};

}  // namespace vlaf::triage
