// hnswlib's HNSW graph (Malkov & Yashunin 2018) as a faiss::Index, so that VectorIndex builds,
// tunes, searches, filters and saves it as it does FAISS's own indexes. Why beside FAISS's
// IndexHNSW: Debian's FAISS computes distances in its portable loop, while hnswlib's kernels are
// compiled here for the CPU's vector units; on 10^6 vectors at recall 0.99, hnswlib:32 built in
// 114 s against HNSW32's 398 s and answered 3,860 queries/s against 1,179 (bench_index,
// docs/results/2026-12-24-scale-index.md). Factory string "hnswlib:M" (M links per node, 4-128).
#pragma once

#include <faiss/Index.h>

#include <filesystem>
#include <memory>
#include <string>

namespace vlaf::index {

// Requires: a factory string. Returns M for "hnswlib:M", 0 for any other string (a FAISS
// factory). Throws Error on "hnswlib:" with an M that is not an integer in [4, 128].
int HnswlibLinks(const std::string& factory);

class HnswlibIndex : public faiss::Index {
 public:
  // An empty graph over d-dimensional vectors with M links per node; inner product or L2.
  HnswlibIndex(int d, faiss::MetricType metric, int links, int ef_construction = 100);
  ~HnswlibIndex() override;

  // True when `path` starts with the header Write() puts there.
  static bool IsHnswlibFile(const std::filesystem::path& path);
  // Loads what Write() wrote. Throws Error naming the file.
  static std::unique_ptr<HnswlibIndex> Read(const std::filesystem::path& path);
  // Writes the header to `path` and the graph (hnswlib's own format, which its Python package's
  // load_index reads) to `path` + ".graph". Not atomic: the caller writes to a temporary path
  // and renames both (see GraphPath).
  void Write(const std::filesystem::path& path) const;
  static std::filesystem::path GraphPath(const std::filesystem::path& path);

  // Adds n rows, ids continuing from ntotal, on every core (hnswlib inserts concurrently).
  void add(idx_t n, const float* x) override;
  // The k nearest rows per query, best first (inner product, or squared L2, as FAISS returns
  // them); -1 past the end. params: SearchParametersHNSW for efSearch (else efSearch below) and
  // an ID selector (params->sel): rows outside it are still walked through but never returned.
  // Thread safety: a search with a selector marks the excluded rows for its duration, so it must
  // not run beside another search on the same index.
  void search(idx_t n, const float* x, idx_t k, float* distances, idx_t* labels,
              const faiss::SearchParameters* params = nullptr) const override;
  // Not supported: an HNSW graph cannot drop its rows (throws).
  void reset() override;

  int efSearch = 16;  // the search-time setting TuneForRecall sets
  int links() const { return links_; }

 private:
  struct Graph;
  int links_;
  std::unique_ptr<Graph> graph_;
};

}  // namespace vlaf::index
