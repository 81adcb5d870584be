#include "unlearn/layer_selection.h"

#include <algorithm>
#include <cmath>

#include "util/error.h"

namespace vlaf::unlearn {

std::vector<LayerScore> ScoreUnits(const std::vector<std::string>& units,
                                   const std::map<std::string, torch::Tensor>& weights,
                                   const std::map<std::string, torch::Tensor>& forget_grads,
                                   const std::map<std::string, torch::Tensor>& retain_grads, double alpha,
                                   bool significance) {
  std::vector<LayerScore> out;
  for (const std::string& unit : units) {
    double ff = 0, rr = 0, fr = 0, ww = 0;
    size_t n = 0;
    for (const auto& [name, w] : weights) {
      if (name.rfind(unit + ".", 0) != 0) continue;
      ++n;
      ww += w.pow(2).sum().item<double>();
      auto f = forget_grads.find(name), r = retain_grads.find(name);
      const bool hf = f != forget_grads.end() && f->second.defined();
      const bool hr = r != retain_grads.end() && r->second.defined();
      if (hf) ff += f->second.pow(2).sum().item<double>();
      if (hr) rr += r->second.pow(2).sum().item<double>();
      if (hf && hr) fr += (f->second * r->second).sum().item<double>();
    }
    if (n == 0) Fail("unlearn: the policy has no parameters under \"{}\"", unit);
    LayerScore s;
    s.unit = unit;
    s.forget_grad_norm = std::sqrt(ff);
    s.retain_grad_norm = std::sqrt(rr);
    s.weight_norm = std::sqrt(ww);
    s.cosine = ff > 0 && rr > 0 ? fr / (s.forget_grad_norm * s.retain_grad_norm) : 0;
    s.score = significance
                  ? s.forget_grad_norm / (s.retain_grad_norm + kSelectionEps)
                  : s.forget_grad_norm / (s.weight_norm + kSelectionEps) * std::pow(std::max(0.0, 1 - s.cosine), alpha);
    out.push_back(s);
  }
  return out;
}

std::vector<LayerScore> SelectUnits(std::vector<LayerScore> scores, int k, double tau) {
  std::sort(scores.begin(), scores.end(), [](const LayerScore& a, const LayerScore& b) {
    return a.score != b.score ? a.score > b.score : a.unit < b.unit;
  });
  size_t keep = std::min<size_t>(scores.size(), static_cast<size_t>(std::max(k, 1)));
  if (tau > 0) {
    keep = static_cast<size_t>(
        std::count_if(scores.begin(), scores.end(), [&](const LayerScore& s) { return s.score > tau; }));
    keep = std::max<size_t>(keep, std::min<size_t>(1, scores.size()));
  }
  scores.resize(keep);
  return scores;
}

nlohmann::json ToJson(const std::vector<LayerScore>& scores) {
  nlohmann::json j = nlohmann::json::array();
  for (const LayerScore& s : scores) {
    j.push_back({{"unit", s.unit},
                 {"score", s.score},
                 {"forget_grad_norm", s.forget_grad_norm},
                 {"retain_grad_norm", s.retain_grad_norm},
                 {"weight_norm", s.weight_norm},
                 {"cosine", s.cosine}});
  }
  return j;
}

}  // namespace vlaf::unlearn
