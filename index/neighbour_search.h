// Nearest episodes on a channel, over the index `vlaf index build` wrote, for a batch of
// episodes at a time. One NeighbourSearch serves a whole splits run: each channel's index is
// loaded once, and a batch asked again (the leak check and the boundary set both ask for the
// forget set's visual neighbours among the retain side) is answered from the first answer.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace vlaf::index {

class EmbeddingMatrix;
class VectorIndex;

struct Neighbour {
  uint64_t episode;
  float score;  // cosine (visual, instruction) or -squared distance (trajectory): higher is closer
};

class NeighbourSearch {
 public:
  // Requires: `dir` is a store's index directory (IndexDirFor). Loads nothing yet.
  explicit NeighbourSearch(std::filesystem::path dir);
  ~NeighbourSearch();

  // The k nearest episodes to each of `episodes` on `channel`, best first, the episode itself
  // left out; with `among`, only episodes listed there are candidates. Loads the channel's
  // index on first use (Error naming the directory when it is missing or older than the
  // embeddings' rows). When the previous call on this channel had the same episodes and `among`
  // and a k at least as large, returns the first k of its lists without searching again (for
  // an IVF index these are exactly what a search for k returns; for an HNSW graph, a search at
  // least as wide). Not thread-safe.
  std::vector<std::vector<Neighbour>> Find(const std::string& channel, const std::vector<uint64_t>& episodes, int k,
                                           const std::vector<uint64_t>* among = nullptr);

  const std::filesystem::path& dir() const { return dir_; }
  // Searches run, and those answered from an earlier one (for tests and logs).
  int searches() const { return searches_; }
  int reused() const { return reused_; }

 private:
  struct Channel;
  Channel& Load(const std::string& channel);

  std::filesystem::path dir_;
  std::map<std::string, std::unique_ptr<Channel>> channels_;
  int searches_ = 0, reused_ = 0;
};

}  // namespace vlaf::index
