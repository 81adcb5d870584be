// bench_module_step: one unlearning step (GradDiff: ascend the forget loss, descend the retain
// loss, AdamW over every parameter) on a TorchScript policy, in LibTorch, against the same step
// in eager PyTorch (bench/module_step_reference.py, Debian's python3-torch) on the same module
// and the same batches, measured in the same run.
//
// Usage: bench_module_step MODEL SPLITS [STEPS] [THREADS] [--json]
//   MODEL: a TorchScript policy directory of examples/pytorch_policy (module.pt, adapter.yaml);
//   the eager reference rebuilds examples/pytorch_policy/policy.py's Policy from it.
#include <torch/serialize.h>

#include <cstdio>
#include <fstream>
#include <iostream>

#include "bench/bench_util.h"
#include "policy/policy.h"
#include "policy/torchscript_policy.h"
#include "splits/splits.h"
#include "util/error.h"

namespace fs = std::filesystem;
using namespace vlaf;

namespace {

c10::impl::GenericDict AsIValueDict(const policy::ModuleBatch& b) {
  c10::impl::GenericDict d(c10::StringType::get(), c10::AnyType::get());
  c10::impl::GenericDict tensors(c10::StringType::get(), c10::TensorType::get());
  for (const auto& kv : b.tensors) tensors.insert(kv.key(), kv.value());
  d.insert("tensors", tensors);
  d.insert("instruction", c10::List<std::string>(b.instruction));
  return d;
}

}  // namespace

int main(int argc, char** argv) try {
  const bench::Args args(argc, argv, "bench_module_step MODEL SPLITS [STEPS] [THREADS] [--json]", 4);
  const fs::path model = args.Text(0, ""), splits_dir = args.Text(1, "");
  if (model.empty() || splits_dir.empty()) args.Usage();
  const int steps = static_cast<int>(args.Number(2, 20)), threads = static_cast<int>(args.Number(3, 2));
  policy::SetTorchThreads(threads);
  auto p = policy::TorchScriptPolicy::Load(policy::TorchScriptModule(model));
  const splits::SplitsDir sdir = splits::SplitsDir::Open(splits_dir);
  auto store = sdir.OpenStore();
  const policy::ModuleInputs in = p->InputsFor(*store);
  auto batch = [&](splits::Role r) {
    const auto frames = policy::EpisodeFrames(*store, sdir.Ids(splits::kTrain, r), {in.dataset});
    std::vector<size_t> pick(32);
    for (size_t i = 0; i < pick.size(); ++i) pick[i] = i * frames.size() / pick.size();
    return p->MakeBatch(*store, in, frames, pick.data(), pick.size());
  };
  const policy::ModuleBatch forget = batch(splits::kForget), retain = batch(splits::kRetain);
  const fs::path batches = fs::temp_directory_path() / ("bench_module_step." + std::to_string(::getpid()) + ".pt");
  {
    c10::impl::GenericDict all(c10::StringType::get(), c10::AnyType::get());
    all.insert("forget", AsIValueDict(forget));
    all.insert("retain", AsIValueDict(retain));
    const std::vector<char> bytes = torch::pickle_save(c10::IValue(all));
    std::ofstream(batches, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  }

  p->Train(false);
  std::vector<torch::Tensor> params;
  for (auto& [name, t] : p->NamedParameters()) {
    t.set_requires_grad(true);
    params.push_back(t);
  }
  torch::optim::AdamW opt(params, torch::optim::AdamWOptions(1e-5));
  auto step = [&] {
    const torch::Tensor loss = -p->Loss(forget).mean() + p->Loss(retain).mean();
    opt.zero_grad();
    loss.backward();
    opt.step();
  };
  for (int i = 0; i < 3; ++i) step();  // the profiling executor optimises over the first calls
  const double cpp = steps / bench::Seconds([&] {
    for (int i = 0; i < steps; ++i) step();
  });

  const std::string cmd = fmt::format("/usr/bin/python3 {}/bench/module_step_reference.py '{}' '{}' {} {}",
                                      VLAF_SOURCE_DIR, policy::TorchScriptModule(model).string(), batches.string(),
                                      steps, threads);
  std::string out;
  {
    FILE* pipe = ::popen(cmd.c_str(), "r");
    if (!pipe) Fail("bench_module_step: cannot run {}", cmd);
    char buf[4096];
    size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, pipe)) > 0) out.append(buf, n);
    if (::pclose(pipe) != 0) Fail("bench_module_step: the Python reference failed (python3-torch installed?): {}", out);
  }
  fs::remove(batches);
  const nlohmann::json py = nlohmann::json::parse(out);
  const double eager = py["eager_steps_per_second"].get<double>();
  const nlohmann::json r = {{"model", model.string()},
                            {"batch", {{"forget", forget.n}, {"retain", retain.n}}},
                            {"threads", threads},
                            {"steps", steps},
                            {"libtorch_steps_per_second", cpp},
                            {"eager_steps_per_second", eager},
                            {"python_script_steps_per_second", py["script_steps_per_second"]},
                            {"python_torch", py["torch"]},
                            {"libtorch_over_eager", cpp / eager}};
  std::fprintf(args.out(),
               "GradDiff step on %s (32 forget + 32 retain frames, %d threads):\n"
               "  LibTorch (TorchScript)  %.2f steps/s\n  eager PyTorch %s  %.2f steps/s\n"
               "  TorchScript in Python   %.2f steps/s\n  LibTorch / eager: %.2fx\n",
               model.string().c_str(), threads, cpp, py["torch"].get<std::string>().c_str(), eager,
               py["script_steps_per_second"].get<double>(), cpp / eager);
  args.Emit(r);
  return 0;
} catch (const std::exception& e) {
  std::cerr << "bench_module_step: " << e.what() << "\n";
  return 1;
}
