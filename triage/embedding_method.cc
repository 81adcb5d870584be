// The embedding method, the model-free baseline: each episode's row is its index's visual,
// instruction and trajectory embeddings (docs/index.md), each channel L2-normalised so that none
// dominates. Seeded by rollouts, the rollouts are embedded in the store's space
// (index::EmbedAgainst).
#include <spdlog/spdlog.h>

#include <cmath>

#include "index/embedding_file.h"
#include "index/index.h"
#include "triage/scoring_method.h"
#include "util/error.h"

namespace vlaf::triage {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Copies `src` (dim floats) to `dst` L2-normalised.
void CopyNormalized(const float* src, int dim, float* dst) {
  double norm = 0;
  for (int j = 0; j < dim; ++j) norm += static_cast<double>(src[j]) * src[j];
  const double scale = norm > 0 ? 1.0 / std::sqrt(norm) : 0.0;
  for (int j = 0; j < dim; ++j) dst[j] = static_cast<float>(src[j] * scale);
}

// Episode rows of the index's three channels, each L2-normalised.
std::vector<float> EmbeddingRows(const fs::path& index_dir, const std::vector<uint64_t>& pool, int* dim) {
  std::vector<index::EmbeddingMatrix> channels;
  *dim = 0;
  for (const char* c : index::kChannels) {
    channels.emplace_back(index_dir / (std::string(c) + ".emb"));
    *dim += channels.back().dim();
  }
  std::vector<float> out(pool.size() * static_cast<size_t>(*dim));
  for (size_t i = 0; i < pool.size(); ++i) {
    float* row = out.data() + i * static_cast<size_t>(*dim);
    for (const auto& m : channels) {
      if (pool[i] >= m.rows()) Fail("{}: no {} embedding for episode {}", index_dir.string(), m.kind(), pool[i]);
      CopyNormalized(m.row(pool[i]), m.dim(), row);
      row += m.dim();
    }
  }
  return out;
}

// The selected rollouts' rows in the store's embedding space (index::EmbedAgainst), normalised
// as EmbeddingRows normalises the pool's, appended to *rows.
void AppendRolloutEmbeddings(const store::Store& store, const fs::path& index_dir, const RolloutSeeds& r, int dim,
                             std::vector<float>* rows) {
  spdlog::info("triage: embedding {} rollouts in the store's visual, instruction and trajectory space",
               r.selected.size());
  index::EmbedOptions eo;  // the dims the store was embedded with
  eo.visual_dim = index::EmbeddingMatrix(index_dir / "visual.emb").dim();
  eo.instruction_dim = index::EmbeddingMatrix(index_dir / "instruction.emb").dim();
  const index::ForeignEmbeddings f = index::EmbedAgainst(store, *r.store, eo);
  int total = 0;
  for (int d : f.dims) total += d;
  if (total != dim)
    Fail("{}: the rollouts embed in {} dims, the store's index in {}", r.store->dir().string(), total, dim);
  for (uint64_t e : r.selected) {
    std::vector<float> row(static_cast<size_t>(dim));
    float* out = row.data();
    for (size_t c = 0; c < f.channels.size(); ++c) {
      CopyNormalized(f.channels[c].data() + e * static_cast<size_t>(f.dims[c]), f.dims[c], out);
      out += f.dims[c];
    }
    rows->insert(rows->end(), row.begin(), row.end());
  }
}

class EmbeddingMethod : public SimilarityMethod {
 public:
  Method method() const override { return Method::kEmbedding; }
  JoinRule DefaultRule(bool) const override { return JoinRule::kRandomSets; }

  MethodFeatures Features(const ScoringInputs& in, const ScoringRows& rows, json* settings) override {
    MethodFeatures f;
    f.rows.rows = EmbeddingRows(in.index_dir, rows.pool, &f.rows.dim);
    if (in.rollouts) AppendRolloutEmbeddings(in.store, in.index_dir, *in.rollouts, f.rows.dim, &f.rows.rows);
    (*settings)["channels"] = index::kChannels;
    return f;
  }
};

}  // namespace

std::unique_ptr<ScoringMethod> NewEmbeddingMethod() { return std::make_unique<EmbeddingMethod>(); }

}  // namespace vlaf::triage
