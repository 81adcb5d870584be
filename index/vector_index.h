// FAISS nearest-neighbour indexes over embedding files, chosen by size: exact (Flat) up to 50k
// rows, IVF with sqrt(n) lists (Flat codes) up to 5M, IVF + 8-bit scalar quantization beyond; a
// FAISS factory string overrides.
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

// The factory string vlaf picks for n vectors of dimension d.
std::string DefaultFactory(size_t n, int d);

// Inner product for L2-normalised embeddings (cosine), L2 otherwise.
enum class Metric { kInnerProduct, kL2 };

class VectorIndex {
 public:
  // Builds `factory` over n x d vectors `x` (trains first when the index needs it).
  VectorIndex(const std::string& factory, Metric metric, size_t n, int d, const float* x);
  // Loads an index written by Save(). Throws Error naming the file.
  explicit VectorIndex(const std::filesystem::path& path);
  ~VectorIndex();

  // Appends rows; their ids continue from size().
  void Add(size_t n, const float* x);
  // For each of the n queries (n x d), the k best rows: ids (-1 past the end) and scores
  // (inner product, or squared L2), best first. out_ids and out_scores hold n x k.
  void Search(size_t n, const float* queries, int k, int64_t* out_ids, float* out_scores) const;
  void Save(const std::filesystem::path& path) const;  // atomically

  size_t size() const;
  int dim() const;

 private:
  std::unique_ptr<faiss::Index> index_;
};

}  // namespace vlaf::index
