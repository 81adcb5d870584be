// bench_train: training steps per second of the policy network (policy/model.cc) in this C++
// code and in a Python reference with the same network, batch and optimiser
// (bench/train_reference.py on Debian's python3-torch), measured in the same run. The reference
// runs twice: as a user's python3 runs it, and under the malloc thresholds this process sets
// (util/malloc_tuning.h), which speed both sides alike.
//
// Usage: bench_train [CONFIG.yaml] [STEPS] [THREADS] [--json]. The reference rewrites the ViT design
// only, so the default config is configs/models/vit_small.yaml.
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>

#include "bench/bench_util.h"
#include "policy/checkpoint.h"
#include "policy/config.h"
#include "policy/model.h"
#include "policy/policy.h"
#include "util/seconds.h"

int main(int argc, char** argv) try {
  using namespace vlaf::policy;
  vlaf::TuneMallocForTensors();
  const vlaf::bench::Args args(argc, argv, "bench_train [CONFIG.yaml] [STEPS] [THREADS] [--json]", 3);
  const std::string config_path = args.Text(0, std::string(VLAF_SOURCE_DIR) + "/configs/models/vit_small.yaml");
  const int steps = static_cast<int>(args.Number(1, 20));
  const int threads = static_cast<int>(args.Number(2, 2));
  if (steps < 1 || threads < 1) args.Usage();
  const PolicyConfig c = LoadPolicyConfig(config_path);
  const int vocab = c.instruction_vocab + c.action_bins;
  SetTorchThreads(threads);
  torch::manual_seed(static_cast<int64_t>(c.seed));
  VlaModel model(c, vocab, 3);
  torch::optim::AdamW opt(model->parameters(), torch::optim::AdamWOptions(c.lr).weight_decay(c.weight_decay));
  const int64_t b = c.batch_size;
  const auto images = torch::randn({b, 3, c.image_size, c.image_size});
  const auto instruction = torch::randint(4, vocab - c.action_bins, {b, c.max_instruction_tokens}, torch::kInt64);
  const auto actions = torch::randint(vocab - c.action_bins, vocab, {b, c.action_dim}, torch::kInt64);
  const auto state = c.proprio_dim > 0 ? torch::rand({b, c.proprio_dim}) * 2 - 1 : torch::Tensor();
  auto step = [&] {
    opt.zero_grad();
    auto loss = torch::nn::functional::cross_entropy(
        model->forward(images, instruction, actions, state).reshape({-1, vocab}), actions.reshape({-1}));
    loss.backward();
    torch::nn::utils::clip_grad_norm_(model->parameters(), c.clip);
    opt.step();
    return loss.item<double>();
  };
  for (int i = 0; i < 3; ++i) step();
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < steps; ++i) step();
  const double cpp = steps / vlaf::SecondsSince(start);
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  int64_t params = 0;
  for (const auto& p : model->parameters()) params += p.numel();

  const std::string cmd = "/usr/bin/python3 " + std::string(VLAF_SOURCE_DIR) + "/bench/train_reference.py '" +
                          ToJson(c).dump() + "' " + std::to_string(steps) + " " + std::to_string(threads) + " " +
                          std::to_string(vocab);
  // As a user's python3 runs, and under the malloc thresholds this process runs with.
  const nlohmann::json py = vlaf::bench::RunPythonReference(cmd, false);
  const nlohmann::json py_same = vlaf::bench::RunPythonReference(cmd, true);
  const double py_rate = py["steps_per_second"].get<double>(), py_same_rate = py_same["steps_per_second"].get<double>();
  std::fprintf(args.out(), "config %s: batch %lld, sequence %d, %lld parameters (Python: %lld), %d threads, %d steps\n",
               c.name.c_str(), static_cast<long long>(b), c.sequence_length(), static_cast<long long>(params),
               py["params"].get<long long>(), threads, steps);
  std::fprintf(args.out(), "%-40s %10s %14s\n", "", "steps/s", "peak RSS MiB");
  std::fprintf(args.out(), "%-40s %10.2f %14.0f\n", "C++ (LibTorch 1.13.1)", cpp, ru.ru_maxrss / 1024.0);
  const std::string torch_name = "Python (torch " + py["torch"].get<std::string>() + ")";
  std::fprintf(args.out(), "%-40s %10.2f %14.0f\n", torch_name.c_str(), py_rate, py["peak_rss_mb"].get<double>());
  std::fprintf(args.out(), "%-40s %10.2f %14.0f\n", (torch_name + ", same malloc").c_str(), py_same_rate,
               py_same["peak_rss_mb"].get<double>());
  std::fprintf(args.out(), "C++ / Python: %.2fx (same malloc: %.2fx)\n", cpp / py_rate, cpp / py_same_rate);
  args.Emit({{"bench", "train"},
             {"config", c.name},
             {"batch", b},
             {"parameters", params},
             {"threads", threads},
             {"steps", steps},
             {"cpp_steps_per_second", cpp},
             {"cpp_peak_rss_mib", ru.ru_maxrss / 1024.0},
             {"python_steps_per_second", py_rate},
             {"python_same_malloc_steps_per_second", py_same_rate},
             {"python_torch", py["torch"].get<std::string>()},
             {"cpp_over_python", cpp / py_rate},
             {"cpp_over_python_same_malloc", cpp / py_same_rate}});
  return 0;
} catch (const std::exception& e) {
  std::cerr << "bench_train: " << e.what() << "\n";
  return 1;
}
