// bench/index: recall@10 and queries per second of the default FAISS index against exact
// search, on synthetic vectors at the instruction embedding's dimension, in one run.
//
// usage: bench_index [N] [FACTORY] [--json]   (default 1,000,000 vectors, the factory vlaf picks for N)
#include <fmt/format.h>

#include <cmath>
#include <random>
#include <set>

#include "bench/bench_util.h"
#include "index/vector_index.h"

using namespace vlaf;

int main(int argc, char** argv) {
  const bench::Args args(argc, argv, "bench_index [N] [FACTORY] [--json]", 2);
  const size_t n = static_cast<size_t>(args.Number(0, 1000000));
  if (n < 1000) args.Usage();
  const int d = 128, k = 10;
  const size_t nq = 1000;
  const std::string factory = args.Text(1, index::DefaultFactory(n, d));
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
  std::vector<int64_t> truth(nq * k), got(nq * k);
  std::vector<float> s1(nq * k), s2(nq * k);
  double t_exact = bench::Seconds([&] { exact->Search(nq, q.data(), k, truth.data(), s1.data()); });
  double t_approx = bench::Seconds([&] { approx->Search(nq, q.data(), k, got.data(), s2.data()); });
  size_t hits = 0;
  for (size_t i = 0; i < nq; ++i) {
    std::set<int64_t> t(truth.begin() + i * k, truth.begin() + (i + 1) * k);
    for (int j = 0; j < k; ++j) hits += t.count(got[i * k + j]);
  }
  const double recall = static_cast<double>(hits) / (nq * k);
  fmt::print(args.out(), "index: {} vectors x {} dims, {} queries, k = {}\n", n, d, nq, k);
  fmt::print(args.out(), "  exact (Flat)      build {:7.1f} s   {:9.0f} queries/s\n", t_exact_build, nq / t_exact);
  fmt::print(args.out(), "  {:<17} build {:7.1f} s   {:9.0f} queries/s   {:.1f}x exact   recall@10 {:.4f}\n",
             factory, t_build, nq / t_approx, t_exact / t_approx, recall);
  args.Emit({{"bench", "index"}, {"vectors", n}, {"dim", d}, {"queries", nq}, {"k", k}, {"factory", factory},
             {"exact_build_seconds", t_exact_build}, {"exact_queries_per_second", nq / t_exact},
             {"build_seconds", t_build}, {"queries_per_second", nq / t_approx},
             {"speedup_over_exact", t_exact / t_approx}, {"recall_at_10", recall}});
  return recall >= 0.95 ? 0 : 1;
}
