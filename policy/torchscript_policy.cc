#include "policy/torchscript_policy.h"

#include <caffe2/serialize/inline_container.h>
#include <caffe2/serialize/versions.h>
#include <spdlog/spdlog.h>

#include <deque>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "policy/safetensors.h"
#include "sim/policy.h"
#include "util/atomic_dir.h"
#include "util/error.h"

namespace vlaf::policy {

namespace fs = std::filesystem;

namespace {

// A TorchScript error's message without its call stacks: the interpreter puts the tracebacks
// first, so the last non-empty line is what went wrong ("RuntimeError: KeyError: proprio").
std::string LastLine(const std::string& msg) {
  std::vector<std::string> lines;
  size_t start = 0;
  while (start < msg.size()) {
    const size_t end = msg.find('\n', start);
    std::string line = msg.substr(start, end == std::string::npos ? std::string::npos : end - start);
    if (line.find_first_not_of(' ') != std::string::npos) lines.push_back(line);
    if (end == std::string::npos) break;
    start = end + 1;
  }
  return lines.empty() ? msg : lines.back();
}

std::string FirstLines(const c10::Error& e) { return LastLine(e.what_without_backtrace()); }

// LibTorch reads the format versions up to its own; a newer torch's file fails inside the
// interpreter with less to go on, so the version is checked first. The stream reader itself
// refuses a version above its maximum (its message holds the file's version).
[[noreturn]] void FailNewer(const fs::path& path, const std::string& version) {
  Fail(
      "{}: saved in file format version {} by a newer torch; the LibTorch vlaforget links ({}) reads up to version "
      "{}: export with a torch no newer than it, or build vlaforget against the newer LibTorch (docs/byo-policy.md)",
      path.string(), version, std::string(TORCH_VERSION), caffe2::serialize::kMaxSupportedFileFormatVersion);
}

void CheckFileVersion(const fs::path& path) {
  uint64_t version = 0;
  try {
    caffe2::serialize::PyTorchStreamReader reader(path.string());
    version = reader.version();
  } catch (const c10::Error& e) {
    const std::string msg = e.what_without_backtrace();
    const std::string marker = "read a PyTorch file with version ";
    const size_t at = msg.find(marker);
    if (at != std::string::npos) {
      const size_t from = at + marker.size();
      FailNewer(path, msg.substr(from, msg.find_first_not_of("0123456789", from) - from));
    }
    Fail("{}: not a TorchScript file (torch.jit.save writes a zip archive): {}", path.string(), FirstLines(e));
  }
  if (version > caffe2::serialize::kMaxSupportedFileFormatVersion) FailNewer(path, std::to_string(version));
}

// What a method's arguments after self must be under the adapter's instruction mode.
void CheckSignature(const fs::path& path, const torch::jit::Method& m, bool strings) {
  const auto& args = m.function().getSchema().arguments();
  std::vector<std::string> got;
  for (size_t i = 1; i < args.size(); ++i) got.push_back(args[i].type()->annotation_str());
  std::vector<std::string> want = {"Dict[str, Tensor]"};
  if (strings) want.push_back("List[str]");
  if (got != want) {
    Fail("{}: {} takes ({}), but the adapter gives ({}){}", path.string(), m.name(), fmt::join(got, ", "),
         fmt::join(want, ", "),
         strings ? "" : " (instruction: strings in the adapter passes the raw instructions as a List[str])");
  }
}

SafeTensor ExactSafeTensor(const torch::Tensor& t) {
  const torch::Tensor c = t.detach().to(torch::kCPU).contiguous();
  SafeTensor s;
  if (c.scalar_type() == torch::kFloat32) {
    s.dtype = "F32";
  } else if (c.scalar_type() == torch::kInt64) {
    s.dtype = "I64";
  } else {
    Fail("tensor of type {} cannot be written as safetensors here (F32 and I64 are)", std::string(c.dtype().name()));
  }
  s.shape.assign(c.sizes().begin(), c.sizes().end());
  const auto* p = static_cast<const uint8_t*>(c.data_ptr());
  s.data.assign(p, p + c.numel() * c.element_size());
  return s;
}

}  // namespace

std::unique_ptr<TorchScriptPolicy> TorchScriptPolicy::Load(const fs::path& module, const fs::path& adapter) {
  if (!fs::is_regular_file(module)) Fail("{}: no such TorchScript file", module.string());
  CheckFileVersion(module);
  // The optimizing graph executor specialises a method on the requires-grad state it profiled in
  // its first calls, and parameters reached through attributes are not among its guards: after
  // unlearning swaps a weight for a plain tensor that then requires gradients, the specialised
  // graph returned losses with no autograd history. The plain interpreter has no such cache.
  torch::jit::setGraphExecutorOptimize(false);
  std::unique_ptr<TorchScriptPolicy> p(new TorchScriptPolicy);
  p->path_ = module;
  p->adapter_ = LoadModuleAdapter(adapter.empty() ? module.parent_path() / "adapter.yaml" : adapter);
  try {
    p->module_ = torch::jit::load(module.string());
  } catch (const c10::Error& e) {
    Fail("{}: LibTorch {} cannot load it: {}", module.string(), std::string(TORCH_VERSION), FirstLines(e));
  }
  const bool strings = p->adapter_.instruction_strings;
  for (const char* name : {"loss", "act"}) {
    const auto m = p->module_.find_method(name);
    if (!m) {
      Fail("{}: the module has no method {} (export it with @torch.jit.export; docs/byo-policy.md)", module.string(),
           name);
    }
    CheckSignature(module, *m, strings);
  }
  if (const auto f = p->module_.find_method("features")) {
    CheckSignature(module, *f, strings);
    p->has_features_ = true;
  }
  if (!strings)
    p->tokenizer_ = std::make_shared<InstructionTokenizer>(InstructionTokenizer::Load(p->adapter_.tokenizer));
  p->module_.eval();
  return p;
}

std::unique_ptr<TorchScriptPolicy> TorchScriptPolicy::Clone() const {
  std::unique_ptr<TorchScriptPolicy> p(new TorchScriptPolicy);
  p->path_ = path_;
  p->adapter_ = adapter_;
  {
    // Under autograd the copies of parameters that require gradients would be non-leaf clones,
    // which no optimiser takes.
    torch::NoGradGuard no_grad;
    p->module_ = module_.deepcopy();
  }
  const auto from = module_.named_parameters(true);
  auto to = p->module_.named_parameters(true);
  for (auto f = from.begin(), t = to.begin(); f != from.end() && t != to.end(); ++f, ++t) {
    (*t).value.set_requires_grad((*f).value.requires_grad());
  }
  p->has_features_ = has_features_;
  p->tokenizer_ = tokenizer_;
  return p;
}

ModuleInputs TorchScriptPolicy::InputsFor(const store::Store& store) const {
  const auto& m = store.manifest();
  ModuleInputs in;
  auto ds = std::find_if(m.datasets.begin(), m.datasets.end(),
                         [&](const auto& d) { return d.spec.name == adapter_.dataset; });
  if (ds == m.datasets.end()) {
    Fail("{}: no dataset \"{}\" (the adapter {}'s)", store.dir().string(), adapter_.dataset, adapter_.origin.string());
  }
  in.dataset = static_cast<uint32_t>(ds - m.datasets.begin());
  in.action_dim = static_cast<int>(ds->spec.action_names.size());
  if (adapter_.image_layout != "none") {
    const auto& cams = m.schema.cameras;
    auto c = std::find_if(cams.begin(), cams.end(), [&](const auto& x) { return x.name == adapter_.camera; });
    if (c == cams.end())
      Fail("{}: no camera \"{}\" (the adapter {}'s)", store.dir().string(), adapter_.camera, adapter_.origin.string());
    in.camera = static_cast<int>(c - cams.begin());
  }
  const std::vector<std::string>& names = ds->spec.state_names;
  if (adapter_.all_state) {
    for (size_t i = 0; i < names.size(); ++i) in.state_dims.push_back(static_cast<int>(i));
  }
  for (const std::string& s : adapter_.state) {
    auto it = std::find(names.begin(), names.end(), s);
    if (it == names.end()) {
      Fail("{}: state \"{}\" is not a state of dataset {} ({})", adapter_.origin.string(), s, adapter_.dataset,
           fmt::join(names, ", "));
    }
    in.state_dims.push_back(static_cast<int>(it - names.begin()));
  }
  return in;
}

namespace {

// One image into the module's layout at `out` (size x size x 3 bytes or 3 x size x size floats).
void ImageInto(const ModuleAdapter& a, const cv::Mat& bgr, void* out) {
  cv::Mat img = bgr;
  if (img.rows != a.image_size || img.cols != a.image_size) {
    cv::resize(bgr, img, cv::Size(a.image_size, a.image_size), 0, 0, cv::INTER_AREA);
  }
  if (a.channels == "rgb") cv::cvtColor(img, img, cv::COLOR_BGR2RGB);
  const int s = a.image_size;
  if (a.image_layout == "nhwc_uint8") {
    auto* dst = static_cast<uint8_t*>(out);
    for (int y = 0; y < s; ++y)
      std::memcpy(dst + static_cast<size_t>(y) * s * 3, img.ptr<uint8_t>(y), static_cast<size_t>(s) * 3);
    return;
  }
  auto* dst = static_cast<float*>(out);
  for (int c = 0; c < 3; ++c) {
    for (int y = 0; y < s; ++y) {
      const uint8_t* row = img.ptr<uint8_t>(y);
      for (int x = 0; x < s; ++x)
        dst[(static_cast<size_t>(c) * s + y) * s + x] = (row[x * 3 + c] / 255.0f - a.mean[c]) / a.std[c];
    }
  }
}

torch::Tensor ImageTensor(const ModuleAdapter& a, int64_t n) {
  const int64_t s = a.image_size;
  return a.image_layout == "nhwc_uint8" ? torch::empty({n, s, s, 3}, torch::kUInt8)
                                        : torch::empty({n, 3, s, s}, torch::kFloat32);
}

}  // namespace

ModuleBatch TorchScriptPolicy::MakeBatch(const store::Store& store, const ModuleInputs& in,
                                         const std::vector<FrameExample>& examples, const size_t* index,
                                         size_t n) const {
  const ModuleAdapter& a = adapter_;
  const int64_t b = static_cast<int64_t>(n), chunk = a.chunk, sd = static_cast<int64_t>(in.state_dims.size());
  ModuleBatch out;
  out.n = n;
  torch::Tensor images = a.image_layout == "none" ? torch::Tensor() : ImageTensor(a, b);
  torch::Tensor states = torch::empty({b, sd}, torch::kFloat32);
  torch::Tensor actions = torch::empty({b, chunk, in.action_dim}, torch::kFloat32);
  torch::Tensor tokens = a.instruction_strings ? torch::Tensor() : torch::empty({b, a.max_tokens}, torch::kInt64);
  const size_t image_bytes = images.defined() ? static_cast<size_t>(images[0].numel() * images.element_size()) : 0;
  for (size_t i = 0; i < n; ++i) {
    const FrameExample& ex = examples.at(index[i]);
    if (ex.dataset != in.dataset) Fail("{}: frame {} is not of dataset {}", store.dir().string(), ex.frame, a.dataset);
    const store::FrameView f = store.frame(ex.frame);
    if (images.defined()) {
      const auto bytes = store.image(ex.frame, in.camera);
      if (bytes.empty()) Fail("{}: frame {} has no {} image", store.dir().string(), ex.frame, a.camera);
      const cv::Mat bgr = cv::imdecode(
          cv::Mat(1, static_cast<int>(bytes.size()), CV_8U, const_cast<uint8_t*>(bytes.data())), cv::IMREAD_COLOR);
      if (bgr.empty()) Fail("{}: frame {}: the {} image does not decode", store.dir().string(), ex.frame, a.camera);
      ImageInto(a, bgr, static_cast<uint8_t*>(images.data_ptr()) + i * image_bytes);
    }
    for (int64_t k = 0; k < sd; ++k) states[static_cast<int64_t>(i)][k] = f.state()[in.state_dims[k]];
    const store::EpisodeRecord& ep = store.episode(ex.episode);
    const uint64_t last = ep.first_frame + ep.length - 1;
    float* dst = actions.data_ptr<float>() + i * chunk * in.action_dim;
    for (int64_t c = 0; c < chunk; ++c) {
      const float* src = store.frame(std::min<uint64_t>(ex.frame + c, last)).action();
      std::copy(src, src + in.action_dim, dst + c * in.action_dim);
    }
    const std::string text(store.str(f.instruction()));
    if (a.instruction_strings) {
      out.instruction.push_back(text);
    } else {
      const std::vector<int64_t> ids = tokenizer_->Encode(text, a.max_tokens);
      std::copy(ids.begin(), ids.end(), tokens.data_ptr<int64_t>() + i * a.max_tokens);
    }
  }
  if (images.defined()) out.tensors.insert(a.image_key, images);
  if (sd > 0) out.tensors.insert(a.state_key, states);
  out.tensors.insert(a.action_key, actions);
  if (tokens.defined()) out.tensors.insert(a.instruction_key, tokens);
  return out;
}

ModuleBatch TorchScriptPolicy::MakeObservation(const ModuleInputs& in, const cv::Mat& bgr,
                                               const std::vector<float>& proprio,
                                               const std::string& instruction) const {
  const ModuleAdapter& a = adapter_;
  ModuleBatch out;
  out.n = 1;
  if (a.image_layout != "none") {
    torch::Tensor images = ImageTensor(a, 1);
    ImageInto(a, bgr, images.data_ptr());
    out.tensors.insert(a.image_key, images);
  }
  // The simulator's proprioception is in the dataset's state layout, so the store's columns apply.
  std::vector<float> state;
  for (int d : in.state_dims) {
    if (static_cast<size_t>(d) >= proprio.size()) {
      Fail("{}: the environment's proprioception has {} values, the adapter reads state {}", adapter_.origin.string(),
           proprio.size(), d);
    }
    state.push_back(proprio[static_cast<size_t>(d)]);
  }
  if (!state.empty()) out.tensors.insert(a.state_key, torch::tensor(state).view({1, -1}));
  if (a.instruction_strings) {
    out.instruction.push_back(instruction);
  } else {
    out.tensors.insert(a.instruction_key, torch::tensor(tokenizer_->Encode(instruction, a.max_tokens)).view({1, -1}));
  }
  return out;
}

ModuleBatch TorchScriptPolicy::WithInstructions(const ModuleBatch& batch, const std::vector<std::string>& texts) const {
  if (texts.size() != batch.n) Fail("{}: {} instructions for a batch of {}", path_.string(), texts.size(), batch.n);
  ModuleBatch out;
  out.n = batch.n;
  out.tensors = batch.tensors.copy();  // c10::Dict shares its storage: the caller's batch keeps its key
  if (adapter_.instruction_strings) {
    out.instruction = texts;
    return out;
  }
  const int64_t l = adapter_.max_tokens;
  torch::Tensor tokens = torch::empty({static_cast<int64_t>(texts.size()), l}, torch::kInt64);
  for (size_t i = 0; i < texts.size(); ++i) {
    const std::vector<int64_t> ids = tokenizer_->Encode(texts[i], adapter_.max_tokens);
    std::copy(ids.begin(), ids.end(), tokens.data_ptr<int64_t>() + static_cast<int64_t>(i) * l);
  }
  out.tensors.insert_or_assign(adapter_.instruction_key, tokens);
  return out;
}

bool TorchScriptPolicy::ReadsAlike(const std::string& a, const std::string& b) const {
  if (a == b) return true;
  if (adapter_.instruction_strings) return false;
  return tokenizer_->Encode(a, adapter_.max_tokens) == tokenizer_->Encode(b, adapter_.max_tokens);
}

torch::IValue TorchScriptPolicy::Call(const char* method, const ModuleBatch& batch) {
  std::vector<torch::IValue> args = {batch.tensors};
  if (adapter_.instruction_strings) args.emplace_back(c10::List<std::string>(batch.instruction));
  try {
    return module_.get_method(method)(std::move(args));
  } catch (const std::exception& e) {  // c10::Error, or the interpreter's JITException
    std::vector<std::string> keys;
    for (const auto& kv : batch.tensors) keys.push_back(kv.key());
    const auto* c10 = dynamic_cast<const c10::Error*>(&e);
    Fail("{}: {} failed on a batch with keys {} (adapter {}): {}", path_.string(), method, fmt::join(keys, ", "),
         adapter_.origin.string(), c10 ? FirstLines(*c10) : LastLine(e.what()));
  }
}

namespace {

torch::Tensor PerExample(const fs::path& path, const char* method, const torch::IValue& v, size_t n, int dims) {
  if (!v.isTensor()) Fail("{}: {} returned a {}, not a Tensor", path.string(), method, v.tagKind());
  torch::Tensor t = v.toTensor();
  if (t.dim() != dims || t.size(0) != static_cast<int64_t>(n)) {
    Fail("{}: {} returned shape {} for a batch of {} (expected {} dimensions, the batch first)", path.string(), method,
         fmt::format("{}", fmt::join(t.sizes(), "x")), n, dims);
  }
  if (!torch::isfinite(t.detach()).all().item<bool>()) Fail("{}: {} returned non-finite values", path.string(), method);
  return t;
}

}  // namespace

torch::Tensor TorchScriptPolicy::Loss(const ModuleBatch& batch) {
  return PerExample(path_, "loss", Call("loss", batch), batch.n, 1);
}

torch::Tensor TorchScriptPolicy::Features(const ModuleBatch& batch) {
  if (!has_features_)
    Fail("{}: the module has no features method (the representation method needs one)", path_.string());
  return PerExample(path_, "features", Call("features", batch), batch.n, 2);
}

torch::Tensor TorchScriptPolicy::Act(const ModuleBatch& obs, int action_dim) {
  const torch::IValue v = Call("act", obs);
  torch::Tensor t = v.isTensor() ? v.toTensor() : torch::Tensor();
  if (t.defined() && t.dim() == 2) t = t.unsqueeze(1);
  t = PerExample(path_, "act", t.defined() ? torch::IValue(t) : v, obs.n, 3);
  if (t.size(2) != action_dim) {
    Fail("{}: act returned {} action dimensions, dataset {} has {}", path_.string(), t.size(2), adapter_.dataset,
         action_dim);
  }
  return t;
}

void TorchScriptPolicy::CheckOn(const store::Store& store, const ModuleInputs& in) {
  std::vector<FrameExample> examples;
  for (uint64_t e = 0; e < store.num_episodes() && examples.size() < 2; ++e) {
    const store::EpisodeRecord& ep = store.episode(e);
    if (ep.dataset == in.dataset && ep.length > 0) examples.push_back({ep.first_frame, e, ep.dataset});
  }
  if (examples.empty()) Fail("{}: no frames of dataset {}", store.dir().string(), adapter_.dataset);
  const size_t index[2] = {0, examples.size() - 1};
  torch::NoGradGuard no_grad;
  const ModuleBatch batch = MakeBatch(store, in, examples, index, 2);
  Loss(batch);
  Act(batch, in.action_dim);
  if (has_features_) Features(batch);
}

std::vector<std::pair<std::string, torch::Tensor>> TorchScriptPolicy::NamedParameters() const {
  std::vector<std::pair<std::string, torch::Tensor>> out;
  for (const auto& p : module_.named_parameters(true)) out.emplace_back(p.name, p.value);
  return out;
}

std::vector<std::string> TorchScriptPolicy::StageParameters(int s) const {
  const auto params = NamedParameters();
  auto matching = [&](const std::string& pattern) {
    std::vector<std::string> names;
    for (const auto& [name, t] : params) {
      if (MatchesStagePattern(name, pattern)) names.push_back(name);
    }
    return names;
  };
  const std::vector<std::string>& stated = adapter_.stages.at(static_cast<size_t>(s));
  if (!stated.empty()) {
    std::vector<std::string> out;
    for (const std::string& pattern : stated) {
      std::vector<std::string> names = matching(pattern);
      if (names.empty()) {
        std::vector<std::string> some;
        for (size_t i = 0; i < params.size() && i < 6; ++i) some.push_back(params[i].first);
        Fail("{}: stages: {} pattern \"{}\" matches no parameter of {} (its parameters start {}, ...)",
             adapter_.origin.string(), kStageNames[s], pattern, path_.string(), fmt::join(some, ", "));
      }
      for (std::string& n : names) {
        if (std::find(out.begin(), out.end(), n) == out.end()) out.push_back(std::move(n));
      }
    }
    return out;
  }
  for (const std::string& pattern : DefaultStagePatterns(s)) {
    std::vector<std::string> names = matching(pattern);
    if (!names.empty()) return names;
  }
  Fail("{}: no parameter matches the default {} stage names ({}); name the stage in the adapter's stages:",
       path_.string(), kStageNames[s], fmt::join(DefaultStagePatterns(s), ", "));
}

void TorchScriptPolicy::Train(bool on) { module_.train(on); }

void TorchScriptPolicy::Save(const fs::path& dir) const {
  AtomicDir out(dir);
  try {
    module_.save((out.path() / "module.pt").string());
  } catch (const c10::Error& e) {
    Fail("{}: cannot save the module: {}", dir.string(), FirstLines(e));
  }
  std::map<std::string, SafeTensor> tensors;
  for (const auto& p : module_.named_parameters(true)) tensors[p.name] = ExactSafeTensor(p.value);
  for (const auto& b : module_.named_buffers(true)) tensors[b.name] = ExactSafeTensor(b.value);
  WriteSafetensors(out.path() / "model.safetensors", tensors, {{"format", "pt"}});
  fs::copy_file(adapter_.origin, out.path() / "adapter.yaml");
  if (!adapter_.instruction_strings) fs::copy_file(adapter_.tokenizer, out.path() / adapter_.tokenizer.filename());
  out.Commit();
}

namespace {

// The module in the simulator: act on the render, the proprioception and the instruction; the
// chunk's first `execute` steps run before it looks again.
class ModuleSimPolicy : public sim::Policy {
 public:
  ModuleSimPolicy(TorchScriptPolicy& p, ModuleInputs in, uint64_t seed) : p_(p), in_(std::move(in)), seed_(seed) {}
  void Reset(const sim::Environment&, const std::string& instruction, const sim::EpisodePlan*) override {
    // A module that samples (a diffusion or flow head) draws from torch's default generator:
    // seeding it per episode makes a closed-loop run repeatable. Episodes run one at a time.
    torch::manual_seed(seed_);
    instruction_ = instruction;
    pending_.clear();
    steps_ = 0;
  }
  std::vector<float> Act(const sim::Environment& env, const cv::Mat& image) override {
    if (pending_.empty()) {
      torch::NoGradGuard no_grad;
      const torch::Tensor a =
          p_.Act(p_.MakeObservation(in_, image, env.Proprio(), instruction_), env.action_dim())[0].contiguous();
      const int64_t run = p_.adapter().execute > 0 ? std::min<int64_t>(p_.adapter().execute, a.size(0)) : a.size(0);
      for (int64_t k = 0; k < run; ++k) {
        const float* row = a[k].data_ptr<float>();
        pending_.emplace_back(row, row + a.size(1));
      }
    }
    std::vector<float> next = std::move(pending_.front());
    pending_.pop_front();
    ++steps_;
    return next;
  }
  bool Done() const override { return steps_ >= p_.adapter().horizon; }

 private:
  TorchScriptPolicy& p_;
  ModuleInputs in_;
  uint64_t seed_;
  std::string instruction_;
  std::deque<std::vector<float>> pending_;
  int steps_ = 0;
};

}  // namespace

SimPolicyFactory TorchScriptSimPolicies(TorchScriptPolicy& policy, const ModuleInputs& inputs) {
  return [&policy, inputs](const std::string& dataset, uint64_t seed) -> std::unique_ptr<sim::Policy> {
    if (dataset != policy.adapter().dataset) {
      Fail("{}: the module acts in dataset {}'s action space, not {}'s", policy.path().string(),
           policy.adapter().dataset, dataset);
    }
    return std::make_unique<ModuleSimPolicy>(policy, inputs, seed);
  };
}

}  // namespace vlaf::policy
