// Scores between two episodes on each channel, computed exactly (private to index/).
#pragma once

#include <filesystem>
#include <memory>
#include <vector>

#include "index/embedding_file.h"
#include "index/instruction_embedding.h"
#include "store/store.h"

namespace vlaf::index {

class PairScores {
 public:
  PairScores(const store::Store& store, const std::filesystem::path& index_dir);
  float Visual(uint64_t a, uint64_t b) const;       // cosine of the visual embeddings
  float Instruction(uint64_t a, uint64_t b) const;  // cosine of the TF-IDF vectors
  float Chamfer(uint64_t a, uint64_t b) const;      // of the z-scored paths; 1e9 without paths

 private:
  EmbeddingMatrix visual_;
  std::vector<SparseVector> tfidf_;
  std::vector<std::vector<float>> paths_;
};

}  // namespace vlaf::index
