#include "unlearn/lora_adapters.h"

#include <map>

#include "policy/checkpoint.h"
#include "util/error.h"

namespace vlaf::unlearn {

namespace {

std::vector<std::pair<std::string, policy::Linear>> AllLinears(policy::VlaModel& model) {
  std::vector<std::pair<std::string, policy::Linear>> out;
  for (const auto& m : model->named_modules("", false)) {
    if (auto linear = std::dynamic_pointer_cast<policy::LinearImpl>(m.value())) {
      out.emplace_back(m.key(), policy::Linear(linear));
    }
  }
  return out;
}

}  // namespace

std::vector<std::pair<std::string, policy::Linear>> LinearsOf(policy::VlaModel& model, const std::string& unit) {
  std::vector<std::pair<std::string, policy::Linear>> out;
  for (auto& [name, linear] : AllLinears(model)) {
    if (name == unit || name.rfind(unit + ".", 0) == 0) out.emplace_back(name, linear);
  }
  if (out.empty()) Fail("unlearn: no Linear layer under \"{}\" in the policy", unit);
  return out;
}

std::vector<torch::Tensor> AttachLora(policy::VlaModel& model, const std::string& unit,
                                      const policy::LoraOptions& options) {
  std::vector<torch::Tensor> params;
  for (auto& [name, linear] : LinearsOf(model, unit)) {
    if (linear->has_lora()) continue;
    linear->AddLora(options);
    params.push_back(linear->lora_a);
    params.push_back(linear->lora_b);
  }
  return params;
}

void SaveAdapters(policy::VlaModel& model, const std::filesystem::path& path) {
  std::map<std::string, policy::SafeTensor> tensors;
  int rank = 0;
  double scale = 0, dropout = 0;
  for (auto& [name, linear] : AllLinears(model)) {
    if (!linear->has_lora()) continue;
    const int r = static_cast<int>(linear->lora_a.size(0));
    if (rank != 0 && (r != rank || linear->lora_scale != scale)) {
      Fail("{}: the adapters differ in rank or alpha ({} is rank {})", path.string(), name, r);
    }
    rank = r;
    scale = linear->lora_scale;
    dropout = linear->lora_dropout;
    tensors[name + ".lora_A.weight"] = policy::ToSafeTensor(linear->lora_a);
    tensors[name + ".lora_B.weight"] = policy::ToSafeTensor(linear->lora_b);
  }
  if (tensors.empty()) Fail("{}: the policy has no adapters to save", path.string());
  policy::WriteSafetensors(path, tensors,
                           {{"lora_rank", std::to_string(rank)},
                            {"lora_alpha", fmt::format("{}", scale * rank)},
                            {"lora_dropout", fmt::format("{}", dropout)}});
}

void LoadAdapters(policy::VlaModel& model, const std::filesystem::path& path) {
  std::map<std::string, std::string> meta;
  const auto tensors = policy::ReadSafetensors(path, &meta);
  const std::string origin = path.string();
  policy::LoraOptions o;
  try {
    o.rank = std::stoi(meta.at("lora_rank"));
    o.alpha = std::stod(meta.at("lora_alpha"));
    o.dropout = std::stod(meta.at("lora_dropout"));
  } catch (const std::exception&) {
    Fail("{}: metadata lora_rank, lora_alpha and lora_dropout must be numbers", origin);
  }
  std::map<std::string, policy::Linear> layers;
  for (auto& [name, linear] : AllLinears(model)) layers.emplace(name, linear);
  size_t used = 0;
  for (auto& [name, linear] : layers) {
    auto a = tensors.find(name + ".lora_A.weight"), b = tensors.find(name + ".lora_B.weight");
    if (a == tensors.end() && b == tensors.end()) continue;
    if (a == tensors.end() || b == tensors.end()) Fail("{}: layer {} has only one of lora_A and lora_B", origin, name);
    if (linear->has_lora()) Fail("{}: layer {} already has an adapter", origin, name);
    linear->AddLora(o);
    torch::NoGradGuard no_grad;
    const torch::Tensor ta = policy::FromSafeTensor(a->second, origin, a->first);
    const torch::Tensor tb = policy::FromSafeTensor(b->second, origin, b->first);
    if (!ta.sizes().equals(linear->lora_a.sizes()) || !tb.sizes().equals(linear->lora_b.sizes())) {
      Fail("{}: the adapter of {} has another shape than rank {} on that layer", origin, name, o.rank);
    }
    linear->lora_a.copy_(ta);
    linear->lora_b.copy_(tb);
    used += 2;
  }
  if (used != tensors.size()) Fail("{}: {} tensors name no Linear layer of the policy", origin, tensors.size() - used);
}

int MergeAdapters(policy::VlaModel& model) {
  int n = 0;
  for (auto& [name, linear] : AllLinears(model)) {
    if (!linear->has_lora()) continue;
    linear->MergeLora();
    ++n;
  }
  return n;
}

void LoraHistory::Attached(const std::vector<torch::Tensor>& tensors) {
  for (const torch::Tensor& t : tensors) {
    tensors_.push_back(t);
    initial_.push_back(t.detach().clone());
  }
}

std::vector<torch::Tensor> LoraHistory::Snapshot() const {
  std::vector<torch::Tensor> out;
  for (const torch::Tensor& t : tensors_) out.push_back(t.detach().clone());
  return out;
}

void LoraHistory::Restore(const std::vector<torch::Tensor>& snapshot) {
  if (snapshot.size() > tensors_.size()) Fail("LoraHistory: the snapshot is not of this history");
  torch::NoGradGuard no_grad;
  for (size_t i = 0; i < tensors_.size(); ++i) tensors_[i].copy_(i < snapshot.size() ? snapshot[i] : initial_[i]);
}

policy::Checkpoint MergedClone(const policy::Checkpoint& c) {
  policy::Checkpoint out = policy::CloneCheckpoint(c);
  std::map<std::string, policy::Linear> copies;
  for (auto& [name, linear] : AllLinears(out.model)) copies.emplace(name, linear);
  torch::NoGradGuard no_grad;
  for (auto& [name, linear] : AllLinears(const_cast<policy::VlaModel&>(c.model))) {
    if (!linear->has_lora()) continue;
    copies.at(name)->weight.add_(linear->lora_scale * torch::matmul(linear->lora_b, linear->lora_a));
  }
  return out;
}

}  // namespace vlaf::unlearn
