// bench/index: recall@10 and queries per second of candidate nearest-neighbour indexes against
// exact search, in one run, on vectors shaped like a store's embeddings. Each candidate is
// tuned as `vlaf index build` tunes it (TuneForRecall on 1,000 of its own rows, for the recall
// target) and then measured on 1,000 other rows used as queries, each query's own row left out,
// as the splits stage asks: so the setting is not chosen on the queries it is scored on.
//
// usage: bench_index [N] [RECALL] [SOURCE] [CANDIDATES] [--json]
//   N           vectors (default 1,000,000)
//   RECALL      the recall@10 target (default 0.99)
//   SOURCE      "clusters": 2,000 Gaussian clusters of unit vectors x 128 (the old bench's);
//               or an embedding file (STORE.index/instruction.emb, ...): its rows replicated
//               with noise to N (default clusters)
//   CANDIDATES  factories separated by '|' (default "IVF<sqrt N>,Flat|HNSW32,Flat|hnswlib:16|hnswlib:32");
//               "hnswlib:M" is hnswlib's HierarchicalNSW with M links, FAISS's otherwise
#include <fmt/format.h>
#include <sys/resource.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <set>
#include <thread>

#include "bench/bench_util.h"
#include "index/embedding_file.h"
#include "index/vector_index.h"

using namespace vlaf;

namespace {

struct Vectors {
  std::string source;
  int d = 128;
  index::Metric metric = index::Metric::kInnerProduct;
  std::vector<float> x;
  double noise = 0;  // the replication noise's norm (embedding sources)
};

void Normalize(float* v, int d) {
  double norm = 0;
  for (int j = 0; j < d; ++j) norm += static_cast<double>(v[j]) * v[j];
  const float s = norm > 0 ? static_cast<float>(1 / std::sqrt(norm)) : 0.0f;
  for (int j = 0; j < d; ++j) v[j] *= s;
}

// Clustered unit vectors: the bench's first data, kept to compare with its earlier figures.
Vectors Clusters(size_t n) {
  Vectors v;
  v.source = "clusters";
  std::mt19937 rng(7);
  std::normal_distribution<float> g(0, 1);
  const size_t clusters = 2000;
  std::vector<float> centres(clusters * v.d);
  for (float& c : centres) c = g(rng);
  v.x.resize(n * v.d);
  for (size_t i = 0; i < n; ++i) {
    const float* c = &centres[(rng() % clusters) * v.d];
    for (int j = 0; j < v.d; ++j) v.x[i * v.d + j] = c[j] + g(rng);
    Normalize(&v.x[i * v.d], v.d);
  }
  return v;
}

// A store's embedding rows replicated to n: copy i is row i % rows plus Gaussian noise whose
// norm is the median distance from a row to its nearest other distinct row, so each row's
// copies spread as far as its neighbours lie and the copies of near rows overlap (a store ten
// or a hundred times larger holds more episodes of the same scenes and instructions, not new
// isotropic directions). Unit-norm channels are renormalised; trajectory keeps L2.
Vectors Replicated(const std::string& path, size_t n) {
  index::EmbeddingMatrix emb(path);
  Vectors v;
  v.source = path;
  v.d = emb.dim();
  v.metric = emb.kind() == "trajectory" ? index::Metric::kL2 : index::Metric::kInnerProduct;
  const size_t m = emb.rows();
  std::vector<double> nearest;
  for (size_t i = 0; i < std::min<size_t>(m, 1000); ++i) {
    double best = 1e300;
    for (size_t r = 0; r < m; ++r) {
      double s = 0;
      for (int j = 0; j < v.d; ++j) s += std::pow(emb.row(i)[j] - emb.row(r)[j], 2);
      if (s > 1e-10 && s < best) best = s;
    }
    if (best < 1e300) nearest.push_back(std::sqrt(best));
  }
  std::sort(nearest.begin(), nearest.end());
  v.noise = nearest.empty() ? 0.01 : nearest[nearest.size() / 2];
  std::mt19937 rng(11);
  std::normal_distribution<float> g(0, static_cast<float>(v.noise / std::sqrt(v.d)));
  v.x.resize(n * v.d);
  for (size_t i = 0; i < n; ++i) {
    const float* src = emb.row(i % m);
    float* out = &v.x[i * v.d];
    for (int j = 0; j < v.d; ++j) out[j] = src[j] + g(rng);
    if (v.metric == index::Metric::kInnerProduct) Normalize(out, v.d);
  }
  return v;
}

// Recall@k of `got` against `truth` (both nq x (k + 1) with scores), each query's own row
// left out, a returned row counting when it is as close as the k-th true one (ties are hits).
double Recall(const std::vector<int64_t>& rows, const std::vector<int64_t>& truth, const std::vector<float>& ts,
              const std::vector<int64_t>& got, const std::vector<float>& gs, int k, bool ip) {
  const int kk = k + 1;
  size_t hits = 0, total = 0;
  for (size_t i = 0; i < rows.size(); ++i) {
    float kth = 0;
    int found = 0;
    for (int j = 0; j < kk && found < k; ++j) {
      if (truth[i * kk + j] == rows[i] || truth[i * kk + j] < 0) continue;
      kth = ts[i * kk + j];
      ++found;
    }
    const float slack = 1e-5f * std::max(1.0f, std::abs(kth));
    int answered = 0;
    for (int j = 0; j < kk && answered < found; ++j) {
      if (got[i * kk + j] == rows[i] || got[i * kk + j] < 0) continue;
      ++answered;
      if (ip ? gs[i * kk + j] >= kth - slack : gs[i * kk + j] <= kth + slack) ++hits;
    }
    total += static_cast<size_t>(found);
  }
  return total == 0 ? 1.0 : static_cast<double>(hits) / static_cast<double>(total);
}

}  // namespace

int main(int argc, char** argv) {
  const bench::Args args(argc, argv, "bench_index [N] [RECALL] [SOURCE] [CANDIDATES] [--json]", 4);
  const size_t n = static_cast<size_t>(args.Number(0, 1000000));
  if (n < 2000) args.Usage();
  index::TuneOptions tune;
  tune.target = args.Number(1, 0.99);
  const std::string source = args.Text(2, "clusters");
  Vectors v = source == "clusters" ? Clusters(n) : Replicated(source, n);
  const int d = v.d, k = 10, kk = k + 1;
  const bool ip = v.metric == index::Metric::kInnerProduct;
  const std::vector<std::string> candidates =
      index::SplitFactories(args.Text(3, index::IvfFactory(n, d) + "|HNSW32,Flat|hnswlib:16|hnswlib:32"));

  // The measured queries: 1,000 rows the tuning sample (seed 0) is unlikely to share.
  const size_t nq = 1000;
  std::vector<int64_t> rows;
  {
    std::set<int64_t> picked;
    std::mt19937_64 rng(12345);
    while (picked.size() < nq) picked.insert(static_cast<int64_t>(rng() % n));
    rows.assign(picked.begin(), picked.end());
  }
  std::vector<float> q(nq * d);
  for (size_t i = 0; i < nq; ++i) std::copy_n(&v.x[rows[i] * d], d, &q[i * d]);

  std::unique_ptr<index::VectorIndex> exact;
  const double t_exact_build = bench::Seconds(
      [&] { exact = std::make_unique<index::VectorIndex>("Flat", v.metric, n, d, v.x.data()); });
  std::vector<int64_t> truth(nq * kk);
  std::vector<float> ts(nq * kk);
  const double t_exact = bench::BestSeconds(2, [&] { exact->Search(nq, q.data(), kk, truth.data(), ts.data()); });
  exact.reset();

  fmt::print(args.out(), "index: {} vectors x {} dims from {}{}, {} queries (own rows, self left out), k = {}, "
             "recall target {}, {} threads\n", n, d, v.source, v.noise > 0 ? fmt::format(" (noise norm {:.4f})", v.noise) : "",
             nq, k, tune.target, std::thread::hardware_concurrency());
  fmt::print(args.out(), "  {:<18} build {:7.1f} s   {:9.0f} queries/s   recall@10 1.0000\n", "exact (Flat)",
             t_exact_build, nq / t_exact);
  nlohmann::json results = nlohmann::json::array();
  results.push_back({{"factory", "Flat"}, {"build_seconds", t_exact_build}, {"queries_per_second", nq / t_exact},
                     {"recall_at_10", 1.0}, {"speedup_over_exact", 1.0}});
  for (const std::string& factory : candidates) {
    std::unique_ptr<index::VectorIndex> approx;
    const double t_build = bench::Seconds(
        [&] { approx = std::make_unique<index::VectorIndex>(factory, v.metric, n, d, v.x.data()); });
    index::Tuning tuning;
    const double t_tune = bench::Seconds([&] { tuning = approx->TuneForRecall(n, v.x.data(), tune); });
    std::vector<int64_t> got(nq * kk);
    std::vector<float> gs(nq * kk);
    const double t = bench::BestSeconds(3, [&] { approx->Search(nq, q.data(), kk, got.data(), gs.data()); });
    const double recall = Recall(rows, truth, ts, got, gs, k, ip);
    const std::string setting = tuning.parameter.empty() ? "-" : fmt::format("{} {}", tuning.parameter, tuning.value);
    fmt::print(args.out(),
               "  {:<18} build {:7.1f} s   tune {:5.1f} s ({}{}, sample recall {:.4f})   {:9.0f} queries/s   {:6.1f}x "
               "exact   recall@10 {:.4f}\n",
               factory, t_build, t_tune, setting, tuning.met ? "" : ", target missed", tuning.recall, nq / t,
               t_exact / t, recall);
    results.push_back({{"factory", factory}, {"build_seconds", t_build}, {"tune_seconds", t_tune},
                       {"tuned_parameter", tuning.parameter}, {"tuned_value", tuning.value},
                       {"tune_met", tuning.met}, {"tune_sample_recall", tuning.recall},
                       {"queries_per_second", nq / t}, {"speedup_over_exact", t_exact / t}, {"recall_at_10", recall}});
  }
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  const double peak_rss_mib = static_cast<double>(usage.ru_maxrss) / 1024;
  fmt::print(args.out(), "  peak RSS {:.0f} MiB (the {:.0f} MiB of vectors included)\n", peak_rss_mib,
             static_cast<double>(n * d * sizeof(float)) / (1 << 20));
  args.Emit({{"bench", "index"}, {"vectors", n}, {"dim", d}, {"source", v.source}, {"noise_norm", v.noise},
             {"metric", ip ? "inner_product" : "l2"}, {"queries", nq}, {"k", k}, {"recall_target", tune.target},
             {"threads", std::thread::hardware_concurrency()}, {"candidates", results},
             {"peak_rss_mib", peak_rss_mib}});
  return 0;
}
