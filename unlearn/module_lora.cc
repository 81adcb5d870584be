#include "unlearn/module_lora.h"

#include <cmath>

#include "policy/checkpoint.h"
#include "policy/safetensors.h"
#include "util/error.h"

namespace vlaf::unlearn {

using torch::Tensor;

ModuleLora::ModuleLora(torch::jit::Module& module, int rank, double alpha)
    : module_(module), rank_(rank), alpha_(alpha) {}

std::vector<Tensor> ModuleLora::Attach(const std::string& name) {
  for (const Entry& e : entries_) {
    if (e.name == name) return {e.a, e.b};  // a weight two stages share keeps one adapter
  }
  Entry e;
  e.name = name;
  const size_t dot = name.rfind('.');
  e.attr = dot == std::string::npos ? name : name.substr(dot + 1);
  e.owner = module_;
  size_t start = 0;
  while (dot != std::string::npos && start < dot) {
    const size_t next = name.find('.', start);
    const std::string part = name.substr(start, next - start);
    if (!e.owner.hasattr(part)) Fail("lora: the module has no submodule {} (in {})", part, name);
    e.owner = e.owner.attr(part).toModule();
    start = next + 1;
  }
  if (!e.owner.hasattr(e.attr) || !e.owner.attr(e.attr).isTensor())
    Fail("lora: {} is not a parameter of the module", name);
  e.w0 = e.owner.attr(e.attr).toTensor().detach().clone();
  if (e.w0.dim() < 2) Fail("lora: {} has {} dimension(s); adapters go on weights of two or more", name, e.w0.dim());
  const int64_t out = e.w0.size(0), in = e.w0.numel() / out;
  const double bound = 1.0 / std::sqrt(static_cast<double>(in));
  e.a = ((torch::rand({rank_, in}) * 2 - 1) * bound).requires_grad_(true);
  e.b = torch::zeros({out, rank_}).requires_grad_(true);
  e.attached_at = 2 * entries_.size();
  entries_.push_back(e);
  return {e.a, e.b};
}

Tensor ModuleLora::Merged(const Entry& e) const { return e.w0 + (alpha_ / rank_) * e.b.mm(e.a).view(e.w0.sizes()); }

void ModuleLora::Apply() {
  for (Entry& e : entries_) e.owner.setattr(e.attr, Merged(e));
}

void ModuleLora::Merge() {
  torch::NoGradGuard no_grad;
  for (Entry& e : entries_) e.owner.setattr(e.attr, Merged(e).detach().clone());
}

std::vector<Tensor> ModuleLora::Snapshot() const {
  std::vector<Tensor> out;
  for (const Entry& e : entries_) {
    out.push_back(e.a.detach().clone());
    out.push_back(e.b.detach().clone());
  }
  return out;
}

void ModuleLora::Restore(const std::vector<Tensor>& snapshot) {
  torch::NoGradGuard no_grad;
  for (size_t i = 0; i < entries_.size(); ++i) {
    Entry& e = entries_[i];
    if (2 * i + 1 < snapshot.size()) {
      e.a.copy_(snapshot[2 * i]);
      e.b.copy_(snapshot[2 * i + 1]);
    } else {
      e.b.zero_();  // attached after the snapshot: B = 0 is its start (A's draw does not matter then)
    }
  }
}

void ModuleLora::Save(const std::filesystem::path& path) const {
  std::map<std::string, policy::SafeTensor> tensors;
  for (const Entry& e : entries_) {
    const std::string unit = e.name.substr(0, e.name.size() - e.attr.size() - 1);
    Tensor a = e.a.detach(), b = e.b.detach();
    if (e.w0.dim() > 2) {
      std::vector<int64_t> a_shape = {rank_};
      for (int64_t d = 1; d < e.w0.dim(); ++d) a_shape.push_back(e.w0.size(d));
      a = a.reshape(a_shape);
      std::vector<int64_t> b_shape = {e.w0.size(0), rank_};
      for (int64_t d = 2; d < e.w0.dim(); ++d) b_shape.push_back(1);
      b = b.reshape(b_shape);
    }
    tensors[unit + ".lora_A.weight"] = policy::ToSafeTensor(a);
    tensors[unit + ".lora_B.weight"] = policy::ToSafeTensor(b);
  }
  policy::WriteSafetensors(path, tensors,
                           {{"lora_rank", std::to_string(rank_)}, {"lora_alpha", fmt::format("{}", alpha_)}});
}

}  // namespace vlaf::unlearn
