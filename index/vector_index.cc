#include "index/vector_index.h"

#include <faiss/IVFlib.h>
#include <faiss/IndexFlat.h>
#include <faiss/IndexHNSW.h>
#include <faiss/IndexIVF.h>
#include <faiss/impl/IDSelector.h>
#include <faiss/index_factory.h>
#include <faiss/index_io.h>
#include <faiss/utils/distances.h>
#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>
#include <set>

#include "index/hnswlib_index.h"
#include "util/error.h"
#include "util/seconds.h"

namespace vlaf::index {

std::string IvfFactory(size_t n, int d) {
  (void)d;
  // sqrt(n) lists keep k-means training to seconds.
  const int lists = std::max(1, static_cast<int>(std::sqrt(static_cast<double>(n))));
  if (n <= 5000000) return fmt::format("IVF{},Flat", lists);
  return fmt::format("IVF{},SQ8", lists);  // 1 byte per dimension beyond 5M vectors
}

std::vector<std::string> CandidateFactories(size_t n, int d, double target) {
  if (n <= 50000) return {"Flat"};
  // FAISS's own HNSW32 is left out: hnswlib built 3.5x faster and answered more queries at
  // the same recall. At recall 0.99 32 links beat 16 on every set measured (2x on the
  // generated store's visual channel), at 1.6x the build time (docs/results/2026-12-24-scale-index.md).
  return {IvfFactory(n, d), target >= 0.99 ? "hnswlib:32" : "hnswlib:16"};
}

std::vector<std::string> SplitFactories(const std::string& list) {
  std::vector<std::string> out;
  size_t start = 0;
  for (size_t bar; (bar = list.find('|', start)) != std::string::npos; start = bar + 1) {
    out.push_back(list.substr(start, bar - start));
  }
  out.push_back(list.substr(start));
  for (const auto& f : out) {
    if (f.empty()) Fail("factory list \"{}\": an empty candidate", list);
  }
  return out;
}

namespace {

// Starting points before tuning (and the settings of indexes built before tuning existed):
// efConstruction 80 builds a usable graph; TuneForRecall replaces the search-time values.
void SetBuildDefaults(faiss::Index* index) {
  if (auto* hl = dynamic_cast<HnswlibIndex*>(index)) hl->efSearch = 128;
  if (auto* hnsw = dynamic_cast<faiss::IndexHNSW*>(index)) {
    hnsw->hnsw.efSearch = 128;
    hnsw->hnsw.efConstruction = std::max(hnsw->hnsw.efConstruction, 80);
  }
  if (auto* ivf = faiss::ivflib::try_extract_index_ivf(index)) {
    ivf->nprobe = std::max<size_t>(8, ivf->nlist / 32);
  }
}

// The search-time setting vlaf tunes: IVF's nprobe, or an HNSW graph's efSearch (FAISS's or
// hnswlib's); empty for an index without one.
std::string KnobName(const faiss::Index* index) {
  if (faiss::ivflib::try_extract_index_ivf(const_cast<faiss::Index*>(index))) return "nprobe";
  if (dynamic_cast<const faiss::IndexHNSW*>(index) || dynamic_cast<const HnswlibIndex*>(index)) return "efSearch";
  return "";
}

int KnobValue(const faiss::Index* index) {
  if (const auto* ivf = faiss::ivflib::try_extract_index_ivf(const_cast<faiss::Index*>(index))) {
    return static_cast<int>(ivf->nprobe);
  }
  if (const auto* hnsw = dynamic_cast<const faiss::IndexHNSW*>(index)) return hnsw->hnsw.efSearch;
  if (const auto* hl = dynamic_cast<const HnswlibIndex*>(index)) return hl->efSearch;
  return 0;
}

void SetKnob(faiss::Index* index, int v) {
  if (auto* ivf = faiss::ivflib::try_extract_index_ivf(index)) {
    ivf->nprobe = static_cast<size_t>(v);
    // An HNSW coarse quantizer must look wider than the lists it returns.
    if (auto* q = dynamic_cast<faiss::IndexHNSW*>(ivf->quantizer)) q->hnsw.efSearch = std::max(2 * v, 32);
  } else if (auto* hnsw = dynamic_cast<faiss::IndexHNSW*>(index)) {
    hnsw->hnsw.efSearch = v;
  } else if (auto* hl = dynamic_cast<HnswlibIndex*>(index)) {
    hl->efSearch = v;
  }
}

// The values tried, smallest first, in steps of about 1.5x (1, 2, 3, 4, 6, 9, 13, ...), then
// `last` itself.
std::vector<int> Ladder(int first, int last) {
  std::vector<int> v;
  for (int a = first; a < last; a = std::max(a + 1, a * 3 / 2)) v.push_back(a);
  v.push_back(last);
  return v;
}

}  // namespace

double RecallWithoutSelf(const std::vector<int64_t>& truth, const std::vector<float>& truth_score,
                         const std::vector<int64_t>& got, const std::vector<float>& got_score,
                         const std::vector<int64_t>& rows, int k, bool higher_is_closer) {
  const int kk = k + 1;
  size_t hits = 0, total = 0;
  for (size_t i = 0; i < rows.size(); ++i) {
    // The k-th true neighbour's score, itself left out.
    float kth = 0;
    int found = 0;
    for (int j = 0; j < kk && found < k; ++j) {
      const int64_t id = truth[i * kk + j];
      if (id == rows[i] || id < 0) continue;
      kth = truth_score[i * kk + j];
      ++found;
    }
    const float slack = 1e-5f * std::max(1.0f, std::abs(kth));
    int answered = 0;
    for (int j = 0; j < kk && answered < found; ++j) {
      const int64_t id = got[i * kk + j];
      if (id == rows[i] || id < 0) continue;
      ++answered;
      const float s = got_score[i * kk + j];
      if (higher_is_closer ? s >= kth - slack : s <= kth + slack) ++hits;
    }
    total += static_cast<size_t>(found);
  }
  return total == 0 ? 1.0 : static_cast<double>(hits) / static_cast<double>(total);
}

VectorIndex::VectorIndex(const std::string& factory, Metric metric, size_t n, int d, const float* x) {
  const faiss::MetricType faiss_metric =
      metric == Metric::kInnerProduct ? faiss::METRIC_INNER_PRODUCT : faiss::METRIC_L2;
  try {
    if (const int links = HnswlibLinks(factory)) {
      index_ = std::make_unique<HnswlibIndex>(d, faiss_metric, links);
    } else {
      index_.reset(faiss::index_factory(d, factory.c_str(), faiss_metric));
    }
    SetBuildDefaults(index_.get());
    if (!index_->is_trained) index_->train(static_cast<faiss::Index::idx_t>(n), x);
    index_->add(static_cast<faiss::Index::idx_t>(n), x);
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    Fail("FAISS index \"{}\" over {} x {} vectors: {}", factory, n, d, e.what());
  }
}

VectorIndex::VectorIndex(const std::filesystem::path& path) {
  if (HnswlibIndex::IsHnswlibFile(path)) {
    index_ = HnswlibIndex::Read(path);
    return;
  }
  try {
    index_.reset(faiss::read_index(path.c_str()));
  } catch (const std::exception& e) {
    Fail("{}: cannot read FAISS index: {}", path.string(), e.what());
  }
}

VectorIndex::~VectorIndex() = default;

void VectorIndex::Add(size_t n, const float* x) { index_->add(static_cast<faiss::Index::idx_t>(n), x); }

Tuning VectorIndex::TuneForRecall(size_t n, const float* x, const TuneOptions& o) {
  if (n != size()) Fail("tuning an index of {} rows with {} rows", size(), n);
  if (!(o.target > 0 && o.target <= 1)) Fail("recall target {} is not in (0, 1]", o.target);
  if (o.k < 1 || o.sample < 1) Fail("tuning needs k >= 1 and a sample of at least 1 (k {}, sample {})", o.k, o.sample);
  Tuning t;
  if (dynamic_cast<const faiss::IndexFlat*>(index_.get())) return t;  // exact: recall 1 by construction
  faiss::IndexIVF* ivf = faiss::ivflib::try_extract_index_ivf(index_.get());

  // The sample of rows, and their exact neighbours by streaming x.
  const size_t q = std::min(o.sample, n);
  std::set<int64_t> picked;
  std::mt19937_64 rng(o.seed);
  while (picked.size() < q) picked.insert(static_cast<int64_t>(rng() % n));  // q <= n, and q << n at scale
  const std::vector<int64_t> rows(picked.begin(), picked.end());
  const int d = dim(), kk = o.k + 1;
  std::vector<float> queries(q * static_cast<size_t>(d)), truth_dist(q * kk), dist(q * kk);
  for (size_t i = 0; i < q; ++i) std::copy_n(x + rows[i] * d, d, &queries[i * d]);
  std::vector<int64_t> truth(q * kk), got(q * kk);
  const bool inner = index_->metric_type == faiss::METRIC_INNER_PRODUCT;
  const auto t0 = std::chrono::steady_clock::now();
  if (inner) {
    faiss::knn_inner_product(queries.data(), x, d, q, n, kk, truth_dist.data(), truth.data());
  } else {
    faiss::knn_L2sqr(queries.data(), x, d, q, n, kk, truth_dist.data(), truth.data());
  }
  t.exact_queries_per_second = q / SecondsSince(t0);

  t.sample = q;
  auto measure = [&] {
    const auto start = std::chrono::steady_clock::now();
    index_->search(static_cast<faiss::Index::idx_t>(q), queries.data(), kk, dist.data(), got.data());
    t.queries_per_second = q / SecondsSince(start);
    t.recall = RecallWithoutSelf(truth, truth_dist, got, dist, rows, o.k, inner);
    t.met = t.recall >= o.target;
    return t.met;
  };
  // No knob vlaf knows (SQ or PQ codes without IVF, a wrapped HNSW): the recall it has.
  t.parameter = KnobName(index_.get());
  if (t.parameter.empty()) {
    measure();
    return t;
  }
  const std::vector<int> ladder = ivf ? Ladder(1, static_cast<int>(ivf->nlist)) : Ladder(std::max(16, kk), 4096);
  for (int v : ladder) {
    SetKnob(index_.get(), v);
    t.value = v;
    if (measure()) return t;
  }
  return t;
}

void VectorIndex::Search(size_t n, const float* q, int k, int64_t* ids, float* scores) const {
  index_->search(static_cast<faiss::Index::idx_t>(n), q, k, scores, ids);
}

void VectorIndex::SearchAmong(size_t n, const float* q, int k, const std::vector<uint8_t>& allowed, int64_t* ids,
                              float* scores) const {
  if (allowed.size() * 8 < size()) Fail("SearchAmong: a bitmap of {} bits for {} rows", allowed.size() * 8, size());
  faiss::IDSelectorBitmap selector(size(), allowed.data());
  // The parameters replace the index's own search-time setting, so they carry the tuned one.
  faiss::SearchParametersIVF ivf_params;
  faiss::SearchParametersHNSW hnsw_params;
  faiss::SearchParameters flat_params;
  faiss::SearchParameters* params = &flat_params;
  const std::string knob = KnobName(index_.get());
  if (knob == "nprobe") {
    ivf_params.nprobe = static_cast<size_t>(KnobValue(index_.get()));
    params = &ivf_params;
  } else if (knob == "efSearch") {
    hnsw_params.efSearch = KnobValue(index_.get());
    params = &hnsw_params;
  }
  params->sel = &selector;
  try {
    index_->search(static_cast<faiss::Index::idx_t>(n), q, k, scores, ids, params);
  } catch (const std::exception& e) {
    Fail("FAISS search among {} rows: {}", size(), e.what());
  }
}

void VectorIndex::Save(const std::filesystem::path& path) const {
  std::filesystem::path tmp = path;
  tmp += ".tmp-" + std::to_string(::getpid());
  if (const auto* hl = dynamic_cast<const HnswlibIndex*>(index_.get())) {
    try {
      hl->Write(tmp);
    } catch (...) {
      std::filesystem::remove(tmp);
      std::filesystem::remove(HnswlibIndex::GraphPath(tmp));
      throw;
    }
    // The graph first: a header left from before names the old graph's size, so a reader that
    // finds the new graph under the old header refuses it.
    std::filesystem::rename(HnswlibIndex::GraphPath(tmp), HnswlibIndex::GraphPath(path));
    std::filesystem::rename(tmp, path);
    return;
  }
  try {
    faiss::write_index(index_.get(), tmp.c_str());
  } catch (const std::exception& e) {
    Fail("{}: cannot write FAISS index: {}", path.string(), e.what());
  }
  std::filesystem::rename(tmp, path);
}

std::string VectorIndex::parameter() const { return KnobName(index_.get()); }

int VectorIndex::parameter_value() const { return KnobValue(index_.get()); }

size_t VectorIndex::size() const { return static_cast<size_t>(index_->ntotal); }
int VectorIndex::dim() const { return index_->d; }
Metric VectorIndex::metric() const {
  return index_->metric_type == faiss::METRIC_INNER_PRODUCT ? Metric::kInnerProduct : Metric::kL2;
}

}  // namespace vlaf::index
