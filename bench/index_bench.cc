// bench/index: recall@10 and queries per second of the default FAISS index against exact
// search, on synthetic vectors at the instruction embedding's dimension, in one run. The index
// is tuned as `vlaf index build` tunes it (TuneForRecall on 1,000 of its own rows) and then
// measured on 1,000 other queries, so the setting is not chosen on the queries it is scored on.
//
// usage: bench_index [N] [FACTORY] [RECALL] [--json]
//   (default 1,000,000 vectors, the factory vlaf picks for N, the target 0.95)
#include <fmt/format.h>
#include <sys/resource.h>

#include <cmath>
#include <random>
#include <set>

#include "bench/bench_util.h"
#include "index/vector_index.h"

using namespace vlaf;

int main(int argc, char** argv) {
  const bench::Args args(argc, argv, "bench_index [N] [FACTORY] [RECALL] [--json]", 3);
  const size_t n = static_cast<size_t>(args.Number(0, 1000000));
  if (n < 1000) args.Usage();
  const int d = 128, k = 10;
  const size_t nq = 1000;
  const std::string factory = args.Text(1, index::DefaultFactory(n, d));
  index::TuneOptions tune;
  tune.target = args.Number(2, 0.95);
  // Clustered unit vectors, like embeddings of many near-identical episodes.
  std::mt19937 rng(7);
  std::normal_distribution<float> g(0, 1);
  const size_t clusters = 2000;
  std::vector<float> centres(clusters * d), x(n * d), q(nq * d);
  for (float& v : centres) v = g(rng);
  auto make = [&](float* out) {
    const float* c = &centres[(rng() % clusters) * d];
    double norm = 0;
    for (int j = 0; j < d; ++j) {
      out[j] = c[j] + 1.0f * g(rng);
      norm += out[j] * out[j];
    }
    for (int j = 0; j < d; ++j) out[j] /= static_cast<float>(std::sqrt(norm));
  };
  for (size_t i = 0; i < n; ++i) make(&x[i * d]);
  for (size_t i = 0; i < nq; ++i) make(&q[i * d]);

  std::unique_ptr<index::VectorIndex> exact, approx;
  double t_exact_build = bench::Seconds([&] {
    exact = std::make_unique<index::VectorIndex>("Flat", index::Metric::kInnerProduct, n, d, x.data());
  });
  double t_build = bench::Seconds([&] {
    approx = std::make_unique<index::VectorIndex>(factory, index::Metric::kInnerProduct, n, d, x.data());
  });
  index::Tuning tuning;
  const double t_tune = bench::Seconds([&] { tuning = approx->TuneForRecall(n, x.data(), tune); });
  const std::filesystem::path saved = std::filesystem::temp_directory_path() / fmt::format("bench_index.{}.faiss", getpid());
  approx->Save(saved);
  const double index_mib = static_cast<double>(std::filesystem::file_size(saved)) / (1 << 20);
  std::filesystem::remove(saved);

  std::vector<int64_t> truth(nq * k), got(nq * k);
  std::vector<float> s1(nq * k), s2(nq * k);
  const double t_exact = bench::BestSeconds(2, [&] { exact->Search(nq, q.data(), k, truth.data(), s1.data()); });
  const double t_approx = bench::BestSeconds(3, [&] { approx->Search(nq, q.data(), k, got.data(), s2.data()); });
  size_t hits = 0;
  for (size_t i = 0; i < nq; ++i) {
    std::set<int64_t> t(truth.begin() + i * k, truth.begin() + (i + 1) * k);
    for (int j = 0; j < k; ++j) hits += t.count(got[i * k + j]);
  }
  const double recall = static_cast<double>(hits) / (nq * k);
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  const double peak_rss_mib = static_cast<double>(usage.ru_maxrss) / 1024;
  const std::string setting = tuning.parameter.empty() ? "-" : fmt::format("{} {}", tuning.parameter, tuning.value);
  fmt::print(args.out(), "index: {} vectors x {} dims, {} queries per batch, k = {}, recall target {}\n", n, d, nq, k,
             tune.target);
  fmt::print(args.out(), "  exact (Flat)      build {:7.1f} s   {:9.0f} queries/s\n", t_exact_build, nq / t_exact);
  fmt::print(args.out(),
             "  {:<17} build {:7.1f} s   tune {:5.1f} s ({}, sample recall {:.4f})   {:9.0f} queries/s   {:.1f}x exact   "
             "recall@10 {:.4f}   index {:.0f} MiB\n",
             factory, t_build, t_tune, setting, tuning.recall, nq / t_approx, t_exact / t_approx, recall, index_mib);
  fmt::print(args.out(), "  peak RSS {:.0f} MiB (the {:.0f} MiB of vectors and the exact index included)\n", peak_rss_mib,
             static_cast<double>(n * d * sizeof(float)) / (1 << 20));
  args.Emit({{"bench", "index"}, {"vectors", n}, {"dim", d}, {"queries", nq}, {"k", k}, {"factory", factory},
             {"recall_target", tune.target}, {"exact_build_seconds", t_exact_build},
             {"exact_queries_per_second", nq / t_exact}, {"build_seconds", t_build}, {"tune_seconds", t_tune},
             {"tuned_parameter", tuning.parameter}, {"tuned_value", tuning.value}, {"tune_sample_recall", tuning.recall},
             {"queries_per_second", nq / t_approx}, {"speedup_over_exact", t_exact / t_approx}, {"recall_at_10", recall},
             {"index_mib", index_mib}, {"peak_rss_mib", peak_rss_mib}});
  return recall >= tune.target ? 0 : 1;
}
