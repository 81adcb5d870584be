#include "index/vector_index.h"

#include <faiss/IndexHNSW.h>
#include <faiss/IndexIVF.h>
#include <faiss/index_factory.h>
#include <faiss/index_io.h>
#include <fmt/format.h>
#include <unistd.h>

#include <cmath>

#include "util/error.h"

namespace vlaf::index {

std::string DefaultFactory(size_t n, int d) {
  (void)d;
  if (n <= 50000) return "Flat";
  // sqrt(n) lists keep k-means training to seconds; HNSW builds took 47 s per 100k vectors on
  // two cores (bench/index), too slow for a default.
  const int lists = static_cast<int>(std::sqrt(static_cast<double>(n)));
  if (n <= 5000000) return fmt::format("IVF{},Flat", lists);
  return fmt::format("IVF{},SQ8", lists);  // 1 byte per dimension beyond 5M vectors
}

namespace {

// Search-time settings that keep recall@10 >= 0.95 for the default factories (bench/index).
void Tune(faiss::Index* index) {
  if (auto* hnsw = dynamic_cast<faiss::IndexHNSW*>(index)) {
    hnsw->hnsw.efSearch = 128;
    hnsw->hnsw.efConstruction = std::max(hnsw->hnsw.efConstruction, 80);
  }
  if (auto* ivf = dynamic_cast<faiss::IndexIVF*>(index)) {
    ivf->nprobe = std::max<size_t>(8, ivf->nlist / 32);
  }
}

}  // namespace

VectorIndex::VectorIndex(const std::string& factory, Metric metric, size_t n, int d,
                         const float* x) {
  try {
    index_.reset(faiss::index_factory(d, factory.c_str(),
                                      metric == Metric::kInnerProduct ? faiss::METRIC_INNER_PRODUCT
                                                                      : faiss::METRIC_L2));
    Tune(index_.get());
    if (!index_->is_trained) index_->train(static_cast<faiss::Index::idx_t>(n), x);
    index_->add(static_cast<faiss::Index::idx_t>(n), x);
  } catch (const std::exception& e) {
    Fail("FAISS index \"{}\" over {} x {} vectors: {}", factory, n, d, e.what());
  }
}

VectorIndex::VectorIndex(const std::filesystem::path& path) {
  try {
    index_.reset(faiss::read_index(path.c_str()));
  } catch (const std::exception& e) {
    Fail("{}: cannot read FAISS index: {}", path.string(), e.what());
  }
  Tune(index_.get());
}

VectorIndex::~VectorIndex() = default;

void VectorIndex::Add(size_t n, const float* x) {
  index_->add(static_cast<faiss::Index::idx_t>(n), x);
}

void VectorIndex::Search(size_t n, const float* q, int k, int64_t* ids, float* scores) const {
  index_->search(static_cast<faiss::Index::idx_t>(n), q, k, scores, ids);
}

void VectorIndex::Save(const std::filesystem::path& path) const {
  std::filesystem::path tmp = path;
  tmp += ".tmp-" + std::to_string(::getpid());
  try {
    faiss::write_index(index_.get(), tmp.c_str());
  } catch (const std::exception& e) {
    Fail("{}: cannot write FAISS index: {}", path.string(), e.what());
  }
  std::filesystem::rename(tmp, path);
}

size_t VectorIndex::size() const { return static_cast<size_t>(index_->ntotal); }
int VectorIndex::dim() const { return index_->d; }

}  // namespace vlaf::index
