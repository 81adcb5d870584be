#include "policy/action_tokenizer.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "util/error.h"

namespace vlaf::policy {

ActionTokenizer::ActionTokenizer(std::vector<double> q01, std::vector<double> q99, int bins, int vocab_size)
    : q01_(std::move(q01)), q99_(std::move(q99)), bins_(bins), vocab_size_(vocab_size) {
  if (q01_.size() != q99_.size() || q01_.empty()) Fail("action tokenizer: q01 and q99 differ in size");
  if (bins_ < 2 || vocab_size_ < bins_) Fail("action tokenizer: need 2 <= bins <= vocabulary size");
}

void ActionTokenizer::Encode(const float* a, size_t n, int64_t* ids) const {
  const size_t d = q01_.size();
  for (size_t i = 0; i < n * d; ++i) {
    const size_t k = i % d;
    const double span = q99_[k] - q01_[k];
    // A dimension that never varies normalises to the middle.
    const double x = span > 1e-12 ? 2 * (a[i] - q01_[k]) / span - 1 : 0.0;
    const double clipped = std::clamp(x, -1.0, 1.0);
    const int b = std::min(bins_ - 1, static_cast<int>(std::floor((clipped + 1) / 2 * bins_)));
    ids[i] = first_id() + b;
  }
}

void ActionTokenizer::Decode(const int64_t* ids, size_t n, float* a) const {
  const size_t d = q01_.size();
  for (size_t i = 0; i < n * d; ++i) {
    const int64_t b = ids[i] - first_id();
    if (b < 0 || b >= bins_) Fail("action tokenizer: id {} is not an action token", ids[i]);
    const size_t k = i % d;
    const double x = -1 + (static_cast<double>(b) + 0.5) * 2 / bins_;
    a[i] = static_cast<float>(q01_[k] + (x + 1) / 2 * (q99_[k] - q01_[k]));
  }
}

nlohmann::json ActionTokenizer::ToJson() const {
  return {{"q01", q01_}, {"q99", q99_}, {"bins", bins_}, {"vocab_size", vocab_size_}};
}

ActionTokenizer ActionTokenizer::FromJson(const nlohmann::json& j, const char* origin) {
  try {
    return ActionTokenizer(j.at("q01").get<std::vector<double>>(), j.at("q99").get<std::vector<double>>(),
                           j.at("bins").get<int>(), j.at("vocab_size").get<int>());
  } catch (const nlohmann::json::exception& e) {
    Fail("{}: not an action tokenizer: {}", origin, e.what());
  }
}

}  // namespace vlaf::policy
