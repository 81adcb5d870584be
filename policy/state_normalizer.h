// The proprioceptive state as the policy sees it: each state dimension normalised to [-1, 1]
// with the dataset's q01 / q99 (the store's statistics) and clipped, as OpenVLA-OFT normalises
// its proprio input. A dimension the dataset lacks or that never varies reads 0.
#pragma once

#include <cstddef>
#include <vector>

#include <nlohmann/json_fwd.hpp>

namespace vlaf::policy {

class StateNormalizer {
 public:
  // Requires q01.size() == q99.size() > 0 (the state dimension the policy reads).
  StateNormalizer(std::vector<double> q01, std::vector<double> q99);

  int dim() const { return static_cast<int>(q01_.size()); }
  // `n` states of `stride` floats each (stride >= dim(); the first dim() are read) into n x dim()
  // normalised floats.
  void Normalize(const float* states, size_t n, size_t stride, float* out) const;

  nlohmann::json ToJson() const;
  static StateNormalizer FromJson(const nlohmann::json& j, const char* origin);

 private:
  std::vector<double> q01_, q99_;
};

}  // namespace vlaf::policy
