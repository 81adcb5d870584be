// bench_module_step: bench/module_step.h's LibTorch-against-eager step, on its own.
//
// Usage: bench_module_step MODEL SPLITS [STEPS] [THREADS] [--json]
//   MODEL: a TorchScript policy directory of examples/pytorch_policy (module.pt, adapter.yaml);
//   the eager reference rebuilds examples/pytorch_policy/policy.py's Policy from it.
#include <cstdio>
#include <iostream>

#include "bench/bench_util.h"
#include "bench/module_step.h"
#include "policy/policy.h"
#include "splits/splits.h"
#include "util/malloc_tuning.h"

namespace fs = std::filesystem;
using namespace vlaf;

int main(int argc, char** argv) try {
  TuneMallocForTensors();
  const bench::Args args(argc, argv, "bench_module_step MODEL SPLITS [STEPS] [THREADS] [--json]", 4);
  const fs::path model = args.Text(0, ""), splits_dir = args.Text(1, "");
  if (model.empty() || splits_dir.empty()) args.Usage();
  const int steps = static_cast<int>(args.Number(2, 20)), threads = static_cast<int>(args.Number(3, 2));
  policy::SetTorchThreads(threads);
  const splits::SplitsDir sdir = splits::SplitsDir::Open(splits_dir);
  auto store = sdir.OpenStore();
  const nlohmann::json r = bench::MeasureModuleStep(model, sdir, *store, steps, threads);
  std::fprintf(args.out(),
               "GradDiff step on %s (32 forget + 32 retain frames, %d threads):\n"
               "  LibTorch (TorchScript)  %.2f steps/s\n  eager PyTorch %s  %.2f steps/s (same malloc: %.2f)\n"
               "  TorchScript in Python   %.2f steps/s\n  LibTorch / eager: %.2fx (same malloc: %.2fx)\n",
               model.string().c_str(), threads, r["libtorch_steps_per_second"].get<double>(),
               r["python_torch"].get<std::string>().c_str(), r["eager_steps_per_second"].get<double>(),
               r["eager_same_malloc_steps_per_second"].get<double>(), r["python_script_steps_per_second"].get<double>(),
               r["libtorch_over_eager"].get<double>(), r["libtorch_over_eager_same_malloc"].get<double>());
  args.Emit(r);
  return 0;
} catch (const std::exception& e) {
  std::cerr << "bench_module_step: " << e.what() << "\n";
  return 1;
}
