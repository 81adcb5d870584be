// OpenVLA's action tokenizer: each action dimension is normalised to [-1, 1] with the dataset's
// q01 / q99 (from the store's statistics), clipped, cut into `bins` uniform bins, and bin b of
// dimension d becomes vocabulary id vocab_size - bins + b: the last `bins` ids of the vocabulary.
#pragma once

#include <cstdint>
#include <vector>

#include <nlohmann/json_fwd.hpp>

namespace vlaf::policy {

class ActionTokenizer {
 public:
  // Requires q01.size() == q99.size() (the action dimension) and bins >= 2.
  ActionTokenizer(std::vector<double> q01, std::vector<double> q99, int bins, int vocab_size);

  int dim() const { return static_cast<int>(q01_.size()); }
  int bins() const { return bins_; }
  int first_id() const { return vocab_size_ - bins_; }

  // n actions (n x dim(), row-major) into n x dim() token ids.
  void Encode(const float* actions, size_t n, int64_t* ids) const;
  // Token ids back to the bin centres in action units. Ids outside the action range are an Error.
  void Decode(const int64_t* ids, size_t n, float* actions) const;

  nlohmann::json ToJson() const;
  static ActionTokenizer FromJson(const nlohmann::json& j, const char* origin);

 private:
  std::vector<double> q01_, q99_;
  int bins_, vocab_size_;
};

}  // namespace vlaf::policy
