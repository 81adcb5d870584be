#include "index/hnswlib_index.h"

#include <faiss/IndexHNSW.h>
#include <faiss/impl/IDSelector.h>
#include <hnswlib/hnswlib.h>
#include <omp.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>

#include "util/error.h"

namespace vlaf::index {

namespace fs = std::filesystem;

namespace {

constexpr const char* kMagic = "VLAF-HNSWLIB 1";

std::unique_ptr<hnswlib::SpaceInterface<float>> MakeSpace(int d, faiss::MetricType metric) {
  if (metric == faiss::METRIC_INNER_PRODUCT) return std::make_unique<hnswlib::InnerProductSpace>(d);
  if (metric == faiss::METRIC_L2) return std::make_unique<hnswlib::L2Space>(d);
  Fail("hnswlib: metric {} is neither inner product nor L2", static_cast<int>(metric));
}

}  // namespace

struct HnswlibIndex::Graph {
  std::unique_ptr<hnswlib::SpaceInterface<float>> space;
  std::unique_ptr<hnswlib::HierarchicalNSW<float>> hnsw;
  int ef_construction = 100;
};

int HnswlibLinks(const std::string& factory) {
  const std::string prefix = "hnswlib:";
  if (factory.rfind(prefix, 0) != 0) return 0;
  const std::string m = factory.substr(prefix.size());
  size_t used = 0;
  int links = 0;
  try {
    links = std::stoi(m, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != m.size() || links < 4 || links > 128) {
    Fail("factory \"{}\": hnswlib needs its links per node as an integer in [4, 128] (hnswlib:16)", factory);
  }
  return links;
}

HnswlibIndex::HnswlibIndex(int d, faiss::MetricType metric, int links, int ef_construction)
    : faiss::Index(d, metric), links_(links), graph_(std::make_unique<Graph>()) {
  graph_->space = MakeSpace(d, metric);
  graph_->ef_construction = ef_construction;
  graph_->hnsw = std::make_unique<hnswlib::HierarchicalNSW<float>>(graph_->space.get(), 1, links, ef_construction);
  is_trained = true;
}

HnswlibIndex::~HnswlibIndex() = default;

fs::path HnswlibIndex::GraphPath(const fs::path& path) {
  fs::path g = path;
  g += ".graph";
  return g;
}

bool HnswlibIndex::IsHnswlibFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::string line;
  return in && std::getline(in, line) && line == kMagic;
}

void HnswlibIndex::Write(const fs::path& path) const {
  const fs::path graph = GraphPath(path);
  try {
    graph_->hnsw->saveIndex(graph.string());
  } catch (const std::exception& e) {
    Fail("{}: cannot write the hnswlib graph: {}", graph.string(), e.what());
  }
  const nlohmann::json header = {{"dim", d},
                                 {"metric", metric_type == faiss::METRIC_INNER_PRODUCT ? "inner_product" : "l2"},
                                 {"links", links_},
                                 {"ef_construction", graph_->ef_construction},
                                 {"efSearch", efSearch},
                                 {"rows", ntotal},
                                 {"graph_bytes", fs::file_size(graph)}};
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << kMagic << "\n" << header.dump() << "\n";
  if (!out.flush()) Fail("{}: cannot write the hnswlib header", path.string());
}

std::unique_ptr<HnswlibIndex> HnswlibIndex::Read(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::string magic, line;
  if (!in || !std::getline(in, magic) || magic != kMagic || !std::getline(in, line)) {
    Fail("{}: not an hnswlib index header (expected \"{}\")", path.string(), kMagic);
  }
  const fs::path graph = GraphPath(path);
  // The header's fields, each checked for presence and type (a field of the wrong type names
  // the file, not only nlohmann's message).
  int dim = 0, links = 0, ef_construction = 0, ef_search = 0;
  idx_t rows = 0;
  uint64_t graph_bytes = 0;
  faiss::MetricType metric = faiss::METRIC_INNER_PRODUCT;
  try {
    const nlohmann::json h = nlohmann::json::parse(line);
    dim = h.at("dim").get<int>();
    rows = h.at("rows").get<idx_t>();
    graph_bytes = h.at("graph_bytes").get<uint64_t>();
    links = h.at("links").get<int>();
    ef_construction = h.at("ef_construction").get<int>();
    ef_search = h.at("efSearch").get<int>();
    const std::string m = h.at("metric").get<std::string>();
    if (m != "inner_product" && m != "l2") Fail("metric \"{}\" is neither inner_product nor l2", m);
    metric = m == "l2" ? faiss::METRIC_L2 : faiss::METRIC_INNER_PRODUCT;
  } catch (const std::exception& e) {
    Fail("{}: the hnswlib header (line 2) is not valid: {}", path.string(), e.what());
  }
  if (dim < 1 || rows < 0 || links < 4 || links > 128 || ef_search < 1) {
    Fail("{}: the hnswlib header (line 2) holds an impossible value (dim {}, rows {}, links {}, efSearch {})",
         path.string(), dim, rows, links, ef_search);
  }
  std::error_code ec;
  const auto size = fs::file_size(graph, ec);
  if (ec || size != graph_bytes) {
    Fail("{}: the graph is missing or not the one its header {} describes ({} bytes expected)", graph.string(),
         path.string(), graph_bytes);
  }
  auto index = std::make_unique<HnswlibIndex>(dim, metric, links, ef_construction);
  try {
    index->graph_->hnsw = std::make_unique<hnswlib::HierarchicalNSW<float>>(index->graph_->space.get(), graph.string());
  } catch (const std::exception& e) {
    Fail("{}: cannot read the hnswlib graph: {}", graph.string(), e.what());
  }
  index->ntotal = static_cast<idx_t>(index->graph_->hnsw->cur_element_count);
  if (index->ntotal != rows) {
    Fail("{}: holds {} rows, its header {} says {}", graph.string(), index->ntotal, path.string(), rows);
  }
  index->efSearch = ef_search;
  return index;
}

void HnswlibIndex::add(idx_t n, const float* x) {
  if (n == 0) return;
  auto& hnsw = *graph_->hnsw;
  hnsw.resizeIndex(static_cast<size_t>(ntotal + n));
  std::optional<std::string> error;
  const idx_t first = ntotal;
#pragma omp parallel for schedule(dynamic, 64)
  for (idx_t i = 0; i < n; ++i) {
    try {
      hnsw.addPoint(x + i * d, static_cast<hnswlib::labeltype>(first + i));
    } catch (const std::exception& e) {
#pragma omp critical
      error = e.what();
    }
  }
  if (error) Fail("hnswlib: adding {} rows: {}", n, *error);
  ntotal += n;
}

void HnswlibIndex::search(idx_t n, const float* x, idx_t k, float* distances, idx_t* labels,
                          const faiss::SearchParameters* params) const {
  auto& hnsw = *graph_->hnsw;
  int ef = efSearch;
  if (const auto* p = dynamic_cast<const faiss::SearchParametersHNSW*>(params)) ef = p->efSearch;
  hnsw.setEf(static_cast<size_t>(std::max<idx_t>(ef, k)));
  // A selector: the rows outside it are marked deleted for this search (walked, not returned),
  // and unmarked however the search ends.
  std::vector<hnswlib::labeltype> excluded;
  if (params != nullptr && params->sel != nullptr) {
    for (idx_t id = 0; id < ntotal; ++id) {
      if (!params->sel->is_member(id)) excluded.push_back(static_cast<hnswlib::labeltype>(id));
    }
  }
  for (auto id : excluded) hnsw.markDelete(id);
  struct Unmark {
    hnswlib::HierarchicalNSW<float>& hnsw;
    const std::vector<hnswlib::labeltype>& ids;
    ~Unmark() {
      for (auto id : ids) hnsw.unmarkDelete(id);
    }
  } unmark{hnsw, excluded};
  const bool inner = metric_type == faiss::METRIC_INNER_PRODUCT;
  std::optional<std::string> error;
#pragma omp parallel for schedule(dynamic, 16)
  for (idx_t i = 0; i < n; ++i) {
    try {
      auto best = hnsw.searchKnn(x + i * d, static_cast<size_t>(k));
      for (idx_t j = k - 1; j >= 0; --j) {
        if (static_cast<idx_t>(best.size()) > j) {
          // hnswlib's inner-product distance is 1 - <q, x>; FAISS returns the product itself.
          distances[i * k + j] = inner ? 1 - best.top().first : best.top().first;
          labels[i * k + j] = static_cast<idx_t>(best.top().second);
          best.pop();
        } else {
          distances[i * k + j] =
              inner ? -std::numeric_limits<float>::infinity() : std::numeric_limits<float>::infinity();
          labels[i * k + j] = -1;
        }
      }
    } catch (const std::exception& e) {
#pragma omp critical
      error = e.what();
    }
  }
  if (error) Fail("hnswlib: searching {} queries: {}", n, *error);
}

void HnswlibIndex::reset() { Fail("hnswlib: an HNSW graph cannot be emptied; build a new index"); }

}  // namespace vlaf::index
