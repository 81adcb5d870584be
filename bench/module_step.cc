#include "bench/module_step.h"

#include <torch/serialize.h>
#include <unistd.h>

#include <fstream>

#include "bench/bench_util.h"
#include "policy/torchscript_policy.h"
#include "util/error.h"

namespace vlaf::bench {

namespace fs = std::filesystem;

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

nlohmann::json MeasureModuleStep(const fs::path& model, const splits::SplitsDir& sdir, const store::Store& store,
                                 int steps, int threads) {
  // 0 means "torch's default" here as elsewhere; the Python reference needs the number itself.
  if (threads <= 0) threads = torch::get_num_threads();
  auto p = policy::TorchScriptPolicy::Load(policy::TorchScriptModule(model));
  const policy::ModuleInputs in = p->InputsFor(store);
  auto batch = [&](splits::Role r) {
    const auto frames = policy::EpisodeFrames(store, sdir.Ids(splits::kTrain, r), {in.dataset});
    std::vector<size_t> pick(32);
    for (size_t i = 0; i < pick.size(); ++i) pick[i] = i * frames.size() / pick.size();
    return p->MakeBatch(store, in, frames, pick.data(), pick.size());
  };
  const policy::ModuleBatch forget = batch(splits::kForget), retain = batch(splits::kRetain);
  const fs::path batches = fs::temp_directory_path() / ("vlaf_module_step." + std::to_string(::getpid()) + ".pt");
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

  const std::string cmd =
      fmt::format("/usr/bin/python3 {}/bench/module_step_reference.py '{}' '{}' {} {}", VLAF_SOURCE_DIR,
                  policy::TorchScriptModule(model).string(), batches.string(), steps, threads);
  // As a user's python3 runs, and under the malloc thresholds this process runs with.
  nlohmann::json py, py_same;
  try {
    py = RunPythonReference(cmd, false);
    py_same = RunPythonReference(cmd, true);
  } catch (const Error&) {
    fs::remove(batches);
    throw;
  }
  fs::remove(batches);
  const double eager = py["eager_steps_per_second"].get<double>();
  const double eager_same = py_same["eager_steps_per_second"].get<double>();
  return {{"model", model.string()},
          {"batch", {{"forget", forget.n}, {"retain", retain.n}}},
          {"threads", threads},
          {"steps", steps},
          {"libtorch_steps_per_second", cpp},
          {"eager_steps_per_second", eager},
          {"eager_same_malloc_steps_per_second", eager_same},
          {"python_script_steps_per_second", py["script_steps_per_second"]},
          {"python_torch", py["torch"]},
          {"libtorch_over_eager", cpp / eager},
          {"libtorch_over_eager_same_malloc", cpp / eager_same}};
}

}  // namespace vlaf::bench
