#include "index/pair_scores.h"

#include <vector>

#include "index/index.h"
#include "index/trajectory_embedding.h"
#include "util/error.h"

namespace vlaf::index {

PairScores::PairScores(const store::Store& store, const std::filesystem::path& dir)
    : store_(store), visual_((CheckEmbeddings(store, dir), dir / "visual.emb")), words_(FitInstructionModel(store)) {
  if (visual_.rows() != store.num_episodes()) {
    Fail("{}: embeddings cover {} episodes, the store has {}; run vlaf index embed", dir.string(), visual_.rows(),
         store.num_episodes());
  }
}

float PairScores::Visual(uint64_t a, uint64_t b) const {
  double s = 0;
  for (int j = 0; j < visual_.dim(); ++j) s += static_cast<double>(visual_.row(a)[j]) * visual_.row(b)[j];
  return static_cast<float>(s);
}

const SparseVector& PairScores::Tfidf(uint64_t e) const {
  const uint32_t id = store_.episode(e).instruction;
  auto it = tfidf_.find(id);
  if (it == tfidf_.end()) it = tfidf_.emplace(id, words_.Tfidf(store_.str(id))).first;
  return it->second;
}

float PairScores::Instruction(uint64_t a, uint64_t b) const { return Cosine(Tfidf(a), Tfidf(b)); }

float PairScores::Chamfer(uint64_t a, uint64_t b) const {
  const std::vector<float> pa = EpisodePath(store_, a), pb = EpisodePath(store_, b);
  if (pa.empty() || pb.empty()) return 1e9f;
  return static_cast<float>(ChamferDistance(pa, pb));
}

}  // namespace vlaf::index
