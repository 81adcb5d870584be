// Instruction embeddings: TF-IDF over hashed word 1-2-grams and character 3-5-grams (hashing,
// so unseen words still match by their spelling), and a dense random projection of it for the
// vector index.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace vlaf::index {

// Lower-cased, punctuation to spaces, whitespace collapsed: the form instructions are compared
// in (also "the same instruction" for mismatch pairs).
std::string NormalizeInstruction(std::string_view text);

// A sparse L2-normalised TF-IDF vector: hashed feature -> weight.
using SparseVector = std::unordered_map<uint32_t, float>;

class InstructionModel {
 public:
  // Fits the IDF on `texts` (one per episode; repeats count once per episode).
  explicit InstructionModel(const std::vector<std::string>& texts);
  SparseVector Tfidf(std::string_view text) const;
  // `dim` floats: the TF-IDF vector through a fixed sparse random projection, L2-normalised.
  std::vector<float> Dense(std::string_view text, int dim) const;

 private:
  std::unordered_map<uint32_t, float> idf_;
  float unseen_idf_ = 1;
};

// Cosine of two sparse vectors.
float Cosine(const SparseVector& a, const SparseVector& b);

}  // namespace vlaf::index
