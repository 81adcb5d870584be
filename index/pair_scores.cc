#include "index/pair_scores.h"

#include "index/index.h"
#include "index/trajectory_embedding.h"
#include "util/error.h"

namespace vlaf::index {

PairScores::PairScores(const store::Store& store, const std::filesystem::path& dir)
    : visual_((CheckEmbeddings(store, dir), dir / "visual.emb")) {
  if (visual_.rows() != store.num_episodes()) {
    Fail("{}: embeddings cover {} episodes, the store has {}; run vlaf index embed",
         dir.string(), visual_.rows(), store.num_episodes());
  }
  std::vector<std::string> texts;
  for (uint64_t e = 0; e < store.num_episodes(); ++e) {
    texts.emplace_back(store.str(store.episode(e).instruction));
  }
  InstructionModel model(texts);
  for (const auto& t : texts) tfidf_.push_back(model.Tfidf(t));
  for (uint64_t e = 0; e < store.num_episodes(); ++e) paths_.push_back(EpisodePath(store, e));
}

float PairScores::Visual(uint64_t a, uint64_t b) const {
  double s = 0;
  for (int j = 0; j < visual_.dim(); ++j) s += static_cast<double>(visual_.row(a)[j]) * visual_.row(b)[j];
  return static_cast<float>(s);
}

float PairScores::Instruction(uint64_t a, uint64_t b) const { return Cosine(tfidf_[a], tfidf_[b]); }

float PairScores::Chamfer(uint64_t a, uint64_t b) const {
  if (paths_[a].empty() || paths_[b].empty()) return 1e9f;
  return static_cast<float>(ChamferDistance(paths_[a], paths_[b]));
}

}  // namespace vlaf::index
