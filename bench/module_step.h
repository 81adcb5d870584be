// One unlearning step (GradDiff: ascend the forget loss, descend the retain loss, AdamW over
// every parameter) on a TorchScript policy in LibTorch, against the same step in eager PyTorch
// (bench/module_step_reference.py, Debian's python3-torch) on the same module and batches (32
// train forget + 32 train retain frames), measured in the same call. The eager side rebuilds
// examples/pytorch_policy's Policy from the module, so MODEL is that example's kind.
#pragma once

#include <filesystem>

#include <nlohmann/json.hpp>

#include "splits/splits.h"
#include "store/store.h"

namespace vlaf::bench {

// Requires: the caller's main ran TuneMallocForTensors (util/malloc_tuning.h), as vlaf's does.
// Returns {model, batch, threads, steps, libtorch_steps_per_second, eager_steps_per_second,
// eager_same_malloc_steps_per_second, python_script_steps_per_second, python_torch,
// libtorch_over_eager, libtorch_over_eager_same_malloc}: the eager step as a user's python3 runs
// it, and again under this process's malloc thresholds. Throws Error when the Python reference
// fails (no python3-torch, a module that is not the example's).
nlohmann::json MeasureModuleStep(const std::filesystem::path& model, const splits::SplitsDir& splits,
                                 const store::Store& store, int steps, int threads);

}  // namespace vlaf::bench
