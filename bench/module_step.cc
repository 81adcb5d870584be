#include "bench/module_step.h"

#include <torch/serialize.h>
#include <unistd.h>

#include <cstdio>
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
  std::string out;
  {
    FILE* pipe = ::popen(cmd.c_str(), "r");
    if (!pipe) Fail("module step: cannot run {}", cmd);
    char buf[4096];
    size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, pipe)) > 0) out.append(buf, n);
    if (::pclose(pipe) != 0) Fail("module step: the Python reference failed (python3-torch installed?): {}", out);
  }
  fs::remove(batches);
  const nlohmann::json py = nlohmann::json::parse(out);
  const double eager = py["eager_steps_per_second"].get<double>();
  return {{"model", model.string()},
          {"batch", {{"forget", forget.n}, {"retain", retain.n}}},
          {"threads", threads},
          {"steps", steps},
          {"libtorch_steps_per_second", cpp},
          {"eager_steps_per_second", eager},
          {"python_script_steps_per_second", py["script_steps_per_second"]},
          {"python_torch", py["torch"]},
          {"libtorch_over_eager", cpp / eager}};
}

}  // namespace vlaf::bench
