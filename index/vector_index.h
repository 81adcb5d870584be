// Nearest-neighbour indexes over embedding files: FAISS's (any factory string) and hnswlib's
// HNSW graph ("hnswlib:M", hnswlib_index.h). Approximate indexes are tuned for a recall target:
// the cheapest search-time setting (IVF nprobe, HNSW efSearch) whose recall@k on a sample of the
// indexed rows meets it, against exact search, as FAISS's autotune does. Which index a channel
// gets is chosen by measuring the candidates (CandidateFactories, index.h's BuildIndexes).
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace faiss {
struct Index;
}

namespace vlaf::index {

// The IVF factory for n vectors of dimension d: sqrt(n) lists of Flat codes up to 5M vectors,
// 8-bit scalar quantization beyond.
std::string IvfFactory(size_t n, int d);

// The indexes `vlaf index build` measures for n vectors and a recall target: exact search alone
// up to 50k rows (exact, and fast enough), else IvfFactory's IVF and hnswlib's graph, with 32
// links per node for a target of 0.99 or more and 16 below.
std::vector<std::string> CandidateFactories(size_t n, int d, double target);

// "A|B|C" as its candidates (a FAISS factory string never holds '|'). Throws Error on an empty one.
std::vector<std::string> SplitFactories(const std::string& list);

// Inner product for L2-normalised embeddings (cosine), L2 otherwise.
enum class Metric { kInnerProduct, kL2 };

struct TuneOptions {
  double target = 0.95;  // recall@k to reach, in (0, 1]
  int k = 10;
  size_t sample = 1000;  // query rows drawn from the indexed rows (all of them when fewer)
  uint64_t seed = 0;
};

// The search-time setting TuneForRecall chose.
struct Tuning {
  std::string parameter;  // "nprobe", "efSearch", or empty: no knob (exact, or one vlaf does not know)
  int value = 0;
  double recall = 1;                    // recall@k on the sample at `value`
  size_t sample = 0;                    // queries it was measured on (0: not measured, an exact index)
  bool met = true;                      // recall >= target; false: `value` is the largest setting tried
  double queries_per_second = 0;        // the sample's search at `value` (0: not measured)
  double exact_queries_per_second = 0;  // the same queries by exhaustive search (0: not measured)
};

// Recall@k of `got` against `truth`: both q x (k + 1) ids and scores, best first, for the q
// queries that are the indexed rows `rows`; each query's own row is left out of both. A returned
// row counts when it is as close as the k-th true neighbour (ann-benchmarks' distance-based
// recall), not only when it is the same id: with many equal vectors (a million episodes share
// a few hundred instructions) the exact search picks k of the tied ids arbitrarily, and counting
// ids scored an exhaustive search at recall 0.76. higher_is_closer: inner product (else L2).
double RecallWithoutSelf(const std::vector<int64_t>& truth, const std::vector<float>& truth_score,
                         const std::vector<int64_t>& got, const std::vector<float>& got_score,
                         const std::vector<int64_t>& rows, int k, bool higher_is_closer);

class VectorIndex {
 public:
  // Builds `factory` over n x d vectors `x` (trains first when the index needs it).
  VectorIndex(const std::string& factory, Metric metric, size_t n, int d, const float* x);
  // Loads an index written by Save(). Throws Error naming the file.
  explicit VectorIndex(const std::filesystem::path& path);
  ~VectorIndex();

  // Appends rows; their ids continue from size().
  void Add(size_t n, const float* x);
  // Requires: x is the n x d rows this index holds, in id order (the vectors it was built and
  // extended with). Sets the smallest search-time setting (IVF nprobe, HNSW efSearch) whose
  // recall@k on `sample` random rows, each query's own row left out of its answers, reaches
  // `target` against exact search over x (a returned row counts when it is as close as the k-th
  // exact neighbour, so ties among equal vectors are not misses); Save() keeps it. Exact search streams x (nothing is
  // copied). Returns what it chose; met is false when even the largest setting misses the
  // target. Flat is exact and left alone; an index with neither knob keeps its setting and
  // reports the recall it has. Not thread-safe with concurrent Search().
  Tuning TuneForRecall(size_t n, const float* x, const TuneOptions& options);
  // For each of the n queries (n x d), the k best rows: ids (-1 past the end) and scores
  // (inner product, or squared L2), best first. out_ids and out_scores hold n x k.
  void Search(size_t n, const float* queries, int k, int64_t* out_ids, float* out_scores) const;
  // As Search, over only the rows whose bit is set in `allowed` (row i is bit i % 8 of byte
  // i / 8; at least size() bits), with the tuned search-time setting. FAISS skips the other rows
  // while it scans, so k stays k however many rows are excluded (asking for k + |excluded| and
  // dropping them would need |queries| x |excluded| results: 80 GB for a 10^5-episode forget set).
  void SearchAmong(size_t n, const float* queries, int k, const std::vector<uint8_t>& allowed, int64_t* out_ids,
                   float* out_scores) const;
  void Save(const std::filesystem::path& path) const;  // atomically

  size_t size() const;
  int dim() const;
  Metric metric() const;
  // The current search-time setting (as Tuning::parameter / value; empty for exact indexes).
  std::string parameter() const;
  int parameter_value() const;

 private:
  std::unique_ptr<faiss::Index> index_;
};

}  // namespace vlaf::index
