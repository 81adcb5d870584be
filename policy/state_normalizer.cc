#include "policy/state_normalizer.h"

#include <algorithm>
#include <nlohmann/json.hpp>

#include "util/error.h"

namespace vlaf::policy {

StateNormalizer::StateNormalizer(std::vector<double> q01, std::vector<double> q99)
    : q01_(std::move(q01)), q99_(std::move(q99)) {
  if (q01_.size() != q99_.size() || q01_.empty()) Fail("state normalizer: q01 and q99 differ in size or are empty");
}

void StateNormalizer::Normalize(const float* s, size_t n, size_t stride, float* out) const {
  const size_t d = q01_.size();
  if (stride < d) Fail("state normalizer: states have {} floats, the policy reads {}", stride, d);
  for (size_t i = 0; i < n; ++i) {
    for (size_t k = 0; k < d; ++k) {
      const double span = q99_[k] - q01_[k];
      const double x = span > 1e-12 ? 2 * (s[i * stride + k] - q01_[k]) / span - 1 : 0.0;
      out[i * d + k] = static_cast<float>(std::clamp(x, -1.0, 1.0));
    }
  }
}

nlohmann::json StateNormalizer::ToJson() const { return {{"q01", q01_}, {"q99", q99_}}; }

StateNormalizer StateNormalizer::FromJson(const nlohmann::json& j, const char* origin) {
  try {
    return StateNormalizer(j.at("q01").get<std::vector<double>>(), j.at("q99").get<std::vector<double>>());
  } catch (const nlohmann::json::exception& e) {
    Fail("{}: not a state normalizer: {}", origin, e.what());
  }
}

}  // namespace vlaf::policy
