#include "index/neighbour_search.h"

#include "index/embedding_file.h"
#include "index/vector_index.h"
#include "util/error.h"

namespace vlaf::index {

struct NeighbourSearch::Channel {
  std::unique_ptr<EmbeddingMatrix> emb;
  std::unique_ptr<VectorIndex> index;
  // The last batch searched, kept for the next call that asks the same.
  std::vector<uint64_t> episodes, among;
  bool had_among = false;
  int k = 0;
  std::vector<std::vector<Neighbour>> lists;
};

NeighbourSearch::NeighbourSearch(std::filesystem::path dir) : dir_(std::move(dir)) {}
NeighbourSearch::~NeighbourSearch() = default;

NeighbourSearch::Channel& NeighbourSearch::Load(const std::string& channel) {
  auto& slot = channels_[channel];
  if (slot) return *slot;
  auto c = std::make_unique<Channel>();
  c->emb = std::make_unique<EmbeddingMatrix>(dir_ / (channel + ".emb"));
  c->index = std::make_unique<VectorIndex>(dir_ / (channel + ".faiss"));
  if (c->index->size() != c->emb->rows()) {
    Fail("{}: the {} index holds {} rows, its embeddings {}; run vlaf index build", dir_.string(), channel,
         c->index->size(), c->emb->rows());
  }
  slot = std::move(c);
  return *slot;
}

std::vector<std::vector<Neighbour>> NeighbourSearch::Find(const std::string& channel,
                                                          const std::vector<uint64_t>& episodes, int k,
                                                          const std::vector<uint64_t>* among) {
  Channel& c = Load(channel);
  const bool same = c.k >= k && c.had_among == (among != nullptr) && c.episodes == episodes &&
                    (among == nullptr || c.among == *among);
  if (same) {
    ++reused_;
    std::vector<std::vector<Neighbour>> out = c.lists;
    for (auto& list : out) {
      if (static_cast<int>(list.size()) > k) list.resize(static_cast<size_t>(k));
    }
    return out;
  }
  ++searches_;
  const EmbeddingMatrix& emb = *c.emb;
  std::vector<float> q;
  q.reserve(episodes.size() * static_cast<size_t>(emb.dim()));
  for (uint64_t e : episodes) {
    if (e >= emb.rows()) Fail("{}: episode {} is not embedded", dir_.string(), e);
    q.insert(q.end(), emb.row(e), emb.row(e) + emb.dim());
  }
  const int kk = k + 1;
  std::vector<int64_t> ids(episodes.size() * static_cast<size_t>(kk));
  std::vector<float> scores(ids.size());
  if (among == nullptr) {
    c.index->Search(episodes.size(), q.data(), kk, ids.data(), scores.data());
  } else {
    std::vector<uint8_t> allowed((emb.rows() + 7) / 8, 0);
    for (uint64_t e : *among) {
      if (e >= emb.rows()) Fail("{}: episode {} is not embedded", dir_.string(), e);
      allowed[e / 8] |= static_cast<uint8_t>(1u << (e % 8));
    }
    c.index->SearchAmong(episodes.size(), q.data(), kk, allowed, ids.data(), scores.data());
  }
  const bool l2 = c.index->metric() == Metric::kL2;
  std::vector<std::vector<Neighbour>> out(episodes.size());
  for (size_t i = 0; i < episodes.size(); ++i) {
    for (int j = 0; j < kk && static_cast<int>(out[i].size()) < k; ++j) {
      const int64_t id = ids[i * static_cast<size_t>(kk) + static_cast<size_t>(j)];
      if (id < 0 || static_cast<uint64_t>(id) == episodes[i]) continue;
      const float s = scores[i * static_cast<size_t>(kk) + static_cast<size_t>(j)];
      out[i].push_back({static_cast<uint64_t>(id), l2 ? -s : s});
    }
  }
  c.episodes = episodes;
  c.had_among = among != nullptr;
  c.among = among ? *among : std::vector<uint64_t>{};
  c.k = k;
  c.lists = out;
  return out;
}

}  // namespace vlaf::index
