#include "policy/checkpoint.h"
#include "policy/policy.h"

#include <algorithm>
#include <fstream>
#include <set>
#include <sstream>
#include <thread>

#include "util/atomic_dir.h"
#include "util/error.h"
#include "util/hash.h"
#include "util/json_field.h"
#include "util/file_writer.h"

namespace vlaf::policy {

namespace fs = std::filesystem;
using nlohmann::json;

void SetTorchThreads(int threads) {
  const int n = threads > 0 ? threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  torch::set_num_threads(n);
}

SafeTensor ToSafeTensor(const torch::Tensor& t) {
  const torch::Tensor c = t.detach().to(torch::kCPU, torch::kFloat32).contiguous();
  SafeTensor s;
  s.dtype = "F32";
  s.shape.assign(c.sizes().begin(), c.sizes().end());
  const auto* p = reinterpret_cast<const uint8_t*>(c.data_ptr<float>());
  s.data.assign(p, p + c.numel() * sizeof(float));
  return s;
}

torch::Tensor FromSafeTensor(const SafeTensor& s, const std::string& origin, const std::string& name) {
  if (s.dtype != "F32") Fail("{}: tensor {} is {}, expected F32", origin, name, s.dtype);
  return torch::from_blob(const_cast<uint8_t*>(s.data.data()), s.shape, torch::kFloat32).clone();
}

std::map<std::string, SafeTensor> ModuleTensors(const torch::nn::Module& module) {
  std::map<std::string, SafeTensor> out;
  for (const auto& p : module.named_parameters()) out[p.key()] = ToSafeTensor(p.value());
  for (const auto& b : module.named_buffers()) out[b.key()] = ToSafeTensor(b.value());
  return out;
}

void LoadModuleTensors(torch::nn::Module& module, const std::map<std::string, SafeTensor>& tensors,
                       const std::string& origin) {
  torch::NoGradGuard no_grad;
  size_t used = 0;
  auto load = [&](const std::string& name, torch::Tensor& dst) {
    auto it = tensors.find(name);
    if (it == tensors.end()) Fail("{}: no tensor {}", origin, name);
    const SafeTensor& s = it->second;
    if (s.dtype != "F32") Fail("{}: tensor {} is {}, expected F32", origin, name, s.dtype);
    if (std::vector<int64_t>(dst.sizes().begin(), dst.sizes().end()) != s.shape) {
      Fail("{}: tensor {} has another shape than the model's", origin, name);
    }
    dst.copy_(torch::from_blob(const_cast<uint8_t*>(s.data.data()), s.shape, torch::kFloat32));
    ++used;
  };
  for (auto& p : module.named_parameters()) load(p.key(), p.value());
  for (auto& b : module.named_buffers()) load(b.key(), b.value());
  if (used != tensors.size()) Fail("{}: {} tensors do not belong to the model", origin, tensors.size() - used);
}

Checkpoint LoadCheckpoint(const fs::path& dir) {
  if (!fs::is_directory(dir)) Fail("{}: not a checkpoint directory", dir.string());
  Checkpoint c{PolicyConfig{}, InstructionTokenizer::Load(dir / "tokenizer.model"), {}, {}, 0, json::object(), nullptr};
  c.config = LoadPolicyConfig(dir / "config.yaml");
  const json stats = ReadJsonFile(dir / "action_stats.json");
  for (const auto& [name, v] : stats.items()) {
    c.actions.emplace(name, ActionTokenizer::FromJson(v, (dir / "action_stats.json").c_str()));
  }
  if (c.config.proprio_dim > 0) {
    const fs::path path = dir / "state_stats.json";
    const json states = ReadJsonFile(path);
    for (const auto& [name, v] : states.items()) {
      StateNormalizer n = StateNormalizer::FromJson(v, path.c_str());
      if (n.dim() != c.config.proprio_dim)
        Fail("{}: {} has {} dims, the config reads {}", path.string(), name, n.dim(), c.config.proprio_dim);
      c.states.emplace(name, std::move(n));
    }
    for (const auto& [name, t] : c.actions) {
      if (!c.states.count(name)) Fail("{}: no state statistics for dataset {}", path.string(), name);
    }
  }
  const json meta = ReadJsonFile(dir / "policy.json");
  const std::string origin = (dir / "policy.json").string();
  int vocab = 0, pad = 0;
  try {
    vocab = meta.at("vocab_size").get<int>();
    pad = meta.at("pad_id").get<int>();
    c.horizon = meta.at("horizon").get<int>();
    c.info = meta.value("train", json::object());
  } catch (const json::exception& e) {
    Fail("{}: {}", origin, e.what());
  }
  if (vocab != c.instruction.vocab_size() + c.config.action_bins) {
    Fail("{}: vocabulary size {} does not match the tokenizer ({} pieces) plus {} action bins", origin, vocab,
         c.instruction.vocab_size(), c.config.action_bins);
  }
  c.model = VlaModel(c.config, vocab, pad);
  LoadModuleTensors(*c.model, ReadSafetensors(dir / "model.safetensors"), (dir / "model.safetensors").string());
  c.model->eval();
  return c;
}

Checkpoint CloneCheckpoint(const Checkpoint& c) {
  Checkpoint out{
      c.config,  InstructionTokenizer::FromSerialized(c.instruction.serialized(), "a checkpoint's tokenizer"),
      c.actions, c.states,
      c.horizon, c.info,
      nullptr};
  out.model = VlaModel(c.config, c.model->vocab_size, c.model->pad_id);
  LoadModuleTensors(*out.model, ModuleTensors(*c.model), "the checkpoint cloned");
  out.model->eval();
  return out;
}

std::string TrainingDataHash(const store::Store& store, const splits::SplitsDir& splits,
                             const std::vector<std::string>& datasets, bool exclude_forget) {
  std::set<uint32_t> chosen;
  const auto& ds = store.manifest().datasets;
  for (const std::string& name : datasets) {
    const auto it = std::find_if(ds.begin(), ds.end(), [&](const auto& d) { return d.spec.name == name; });
    if (it == ds.end()) Fail("{}: no dataset named {}", store.dir().string(), name);
    chosen.insert(static_cast<uint32_t>(it - ds.begin()));
  }
  std::vector<uint64_t> episodes;
  for (splits::Role r : {splits::kForget, splits::kRetain, splits::kBoundary}) {
    if (r == splits::kForget && exclude_forget) continue;
    for (uint64_t e : splits.Ids(splits::kTrain, r)) episodes.push_back(e);
  }
  std::sort(episodes.begin(), episodes.end());
  Hasher64 h;
  for (uint64_t e : episodes) {
    const store::EpisodeRecord& ep = store.episode(e);
    if (!chosen.count(ep.dataset)) continue;
    const std::string_view text = store.str(ep.instruction);
    const uint64_t len = text.size();
    h.Update(&ep.content_hash, sizeof ep.content_hash);
    h.Update(&len, sizeof len);
    h.Update(text.data(), text.size());
  }
  return HexDigest(h.digest());
}

bool TrainedOn(const fs::path& checkpoint, const store::Store& store, const splits::SplitsDir& splits) {
  const fs::path path = checkpoint / "policy.json";
  const json train = ReadJsonFile(path).value("train", json::object());
  if (!train.is_object() || !train.contains("train_data_hash")) return false;
  try {
    return train.at("train_data_hash").get<std::string>() ==
           TrainingDataHash(store, splits, train.at("datasets").get<std::vector<std::string>>(),
                            train.value("exclude_forget", false));
  } catch (const json::exception& e) {
    Fail("{}: {}", path.string(), e.what());
  }
}

void CopyCheckpoint(const fs::path& from, const fs::path& to) {
  LoadCheckpoint(from);  // a damaged checkpoint fails here, naming its file, not at first use
  AtomicDir out(to);
  fs::copy(from, out.path(), fs::copy_options::recursive | fs::copy_options::overwrite_existing);
  out.Commit();
}

void SaveCheckpoint(const Checkpoint& c, const fs::path& dir) {
  AtomicDir out(dir);
  std::string yaml = "# vlaforget policy config (written with the checkpoint)\n";
  const json config = ToJson(c.config);
  for (const auto& [k, v] : config.items()) yaml += k + ": " + v.dump() + "\n";
  WriteFileAtomic(out.path() / "config.yaml", yaml);
  WriteFileAtomic(out.path() / "tokenizer.model", c.instruction.serialized());
  json stats = json::object();
  for (const auto& [name, t] : c.actions) stats[name] = t.ToJson();
  WriteFileAtomic(out.path() / "action_stats.json", stats.dump(1) + "\n");
  if (!c.states.empty()) {
    json states = json::object();
    for (const auto& [name, n] : c.states) states[name] = n.ToJson();
    WriteFileAtomic(out.path() / "state_stats.json", states.dump(1) + "\n");
  }
  WriteFileAtomic(
      out.path() / "policy.json",
      json{{"vocab_size", c.model->vocab_size}, {"pad_id", c.model->pad_id}, {"horizon", c.horizon}, {"train", c.info}}
              .dump(1) +
          "\n");
  WriteSafetensors(out.path() / "model.safetensors", ModuleTensors(*c.model),
                   {{"format", "pt"}, {"producer", "vlaforget"}, {"config", c.config.name}});
  out.Commit();
}

}  // namespace vlaf::policy
