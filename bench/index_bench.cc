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
//               or an embedding file (STORE.index/instruction.emb, ...): its first N rows, or
//               its rows replicated to N along the store's own neighbours (FromEmbeddings)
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
  double noise = 0;  // the replication noise's norm (0: the rows as they are)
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

// A store's embedding rows as the bench's vectors: the first n rows as they are when the file
// has that many (a generated million-episode store's own embeddings), else replicated to n.
// Copy i starts from row a = i % rows and moves a random share in [0, 0.5) of the way towards
// one of a's 10 nearest distinct rows, plus Gaussian noise of a tenth of the median distance
// between a row and its nearest distinct row; unit-norm channels are renormalised, trajectory
// keeps L2. So a store a hundred times larger holds more episodes between the scenes and
// instructions it has (re-recordings, paraphrases), on the same low-dimensional surface. Noise
// alone would not do: isotropic noise as wide as the rows' spacing turns each row into a
// 128-dimensional Gaussian cloud, the isotropic clusters this bench is meant to leave behind
// (measured: recall 0.99 then needs efSearch 913, docs/results/2026-12-24-scale-index.md).
Vectors FromEmbeddings(const std::string& path, size_t n) {
  index::EmbeddingMatrix emb(path);
  Vectors v;
  v.source = path;
  v.d = emb.dim();
  v.metric = emb.kind() == "trajectory" ? index::Metric::kL2 : index::Metric::kInnerProduct;
  const size_t m = emb.rows(), d = static_cast<size_t>(v.d);
  v.x.resize(n * d);
  if (n <= m) {
    std::copy_n(emb.data(), n * d, v.x.data());
    return v;
  }
  auto dist2 = [&](size_t a, size_t b) {
    double s = 0;
    for (size_t j = 0; j < d; ++j) s += std::pow(emb.row(a)[j] - emb.row(b)[j], 2);
    return s;
  };
  // Each row's 10 nearest distinct rows (exhaustively: the source is a small store).
  std::vector<std::vector<size_t>> near(m);
  std::vector<double> nearest;
  for (size_t a = 0; a < m; ++a) {
    std::vector<std::pair<double, size_t>> all;
    for (size_t b = 0; b < m; ++b) {
      const double s = dist2(a, b);
      if (s > 1e-10) all.push_back({s, b});
    }
    const size_t keep = std::min<size_t>(10, all.size());
    std::partial_sort(all.begin(), all.begin() + static_cast<std::ptrdiff_t>(keep), all.end());
    for (size_t j = 0; j < keep; ++j) near[a].push_back(all[j].second);
    if (keep > 0) nearest.push_back(std::sqrt(all[0].first));
  }
  std::sort(nearest.begin(), nearest.end());
  v.noise = 0.1 * (nearest.empty() ? 0.1 : nearest[nearest.size() / 2]);
  std::mt19937 rng(11);
  std::normal_distribution<float> g(0, static_cast<float>(v.noise / std::sqrt(v.d)));
  std::uniform_real_distribution<float> share(0.0f, 0.5f);
  for (size_t i = 0; i < n; ++i) {
    const size_t a = i % m;
    const float* from = emb.row(a);
    const float* to = near[a].empty() ? from : emb.row(near[a][rng() % near[a].size()]);
    const float t = share(rng);
    float* out = &v.x[i * d];
    for (size_t j = 0; j < d; ++j) out[j] = from[j] + t * (to[j] - from[j]) + g(rng);
    if (v.metric == index::Metric::kInnerProduct) Normalize(out, v.d);
  }
  return v;
}

}  // namespace

int Run(int argc, char** argv) {
  const bench::Args args(argc, argv, "bench_index [N] [RECALL] [SOURCE] [CANDIDATES] [--json]", 4);
  const size_t n = static_cast<size_t>(args.Number(0, 1000000));
  if (n < 2000) args.Usage();
  index::TuneOptions tune;
  tune.target = args.Number(1, 0.99);
  const std::string source = args.Text(2, "clusters");
  Vectors v = source == "clusters" ? Clusters(n) : FromEmbeddings(source, n);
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
  const double t_exact_build =
      bench::Seconds([&] { exact = std::make_unique<index::VectorIndex>("Flat", v.metric, n, d, v.x.data()); });
  std::vector<int64_t> truth(nq * kk);
  std::vector<float> ts(nq * kk);
  const double t_exact = bench::BestSeconds(2, [&] { exact->Search(nq, q.data(), kk, truth.data(), ts.data()); });
  exact.reset();

  fmt::print(args.out(),
             "index: {} vectors x {} dims from {}{}, {} queries (own rows, self left out), k = {}, "
             "recall target {}, {} threads\n",
             n, d, v.source, v.noise > 0 ? fmt::format(" (noise norm {:.4f})", v.noise) : "", nq, k, tune.target,
             std::thread::hardware_concurrency());
  fmt::print(args.out(), "  {:<18} build {:7.1f} s   {:9.0f} queries/s   recall@10 1.0000\n", "exact (Flat)",
             t_exact_build, nq / t_exact);
  nlohmann::json results = nlohmann::json::array();
  results.push_back({{"factory", "Flat"},
                     {"build_seconds", t_exact_build},
                     {"queries_per_second", nq / t_exact},
                     {"recall_at_10", 1.0},
                     {"speedup_over_exact", 1.0}});
  for (const std::string& factory : candidates) {
    std::unique_ptr<index::VectorIndex> approx;
    const double t_build =
        bench::Seconds([&] { approx = std::make_unique<index::VectorIndex>(factory, v.metric, n, d, v.x.data()); });
    index::Tuning tuning;
    const double t_tune = bench::Seconds([&] { tuning = approx->TuneForRecall(n, v.x.data(), tune); });
    std::vector<int64_t> got(nq * kk);
    std::vector<float> gs(nq * kk);
    const double t = bench::BestSeconds(3, [&] { approx->Search(nq, q.data(), kk, got.data(), gs.data()); });
    const double recall = index::RecallWithoutSelf(truth, ts, got, gs, rows, k, ip);
    const std::string setting = tuning.parameter.empty() ? "-" : fmt::format("{} {}", tuning.parameter, tuning.value);
    fmt::print(args.out(),
               "  {:<18} build {:7.1f} s   tune {:5.1f} s ({}{}, sample recall {:.4f})   {:9.0f} queries/s   {:6.1f}x "
               "exact   recall@10 {:.4f}\n",
               factory, t_build, t_tune, setting, tuning.met ? "" : ", target missed", tuning.recall, nq / t,
               t_exact / t, recall);
    results.push_back({{"factory", factory},
                       {"build_seconds", t_build},
                       {"tune_seconds", t_tune},
                       {"tuned_parameter", tuning.parameter},
                       {"tuned_value", tuning.value},
                       {"tune_met", tuning.met},
                       {"tune_sample_recall", tuning.recall},
                       {"queries_per_second", nq / t},
                       {"speedup_over_exact", t_exact / t},
                       {"recall_at_10", recall}});
  }
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  const double peak_rss_mib = static_cast<double>(usage.ru_maxrss) / 1024;
  fmt::print(args.out(), "  peak RSS {:.0f} MiB (the {:.0f} MiB of vectors included)\n", peak_rss_mib,
             static_cast<double>(n * d * sizeof(float)) / (1 << 20));
  args.Emit({{"bench", "index"},
             {"vectors", n},
             {"dim", d},
             {"source", v.source},
             {"noise_norm", v.noise},
             {"metric", ip ? "inner_product" : "l2"},
             {"queries", nq},
             {"k", k},
             {"recall_target", tune.target},
             {"threads", std::thread::hardware_concurrency()},
             {"candidates", results},
             {"peak_rss_mib", peak_rss_mib}});
  return 0;
}

int main(int argc, char** argv) {
  try {
    return Run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_index: %s\n", e.what());
    return 1;
  }
}
