// index: similarity between episodes, for boundary sets, mismatch pairs and leak checks.
//
// EmbedStore() computes three embeddings per episode (visual, instruction, trajectory) and
// writes them as embedding files (embedding_file.h) in the store's index directory, STORE.index
// next to the store. BuildIndexes() puts a FAISS index over each; Neighbours() searches them.
// The index directory is derived data: deleting it loses nothing.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "index/neighbour_search.h"
#include "index/vector_index.h"
#include "store/store.h"

namespace vlaf::index {

// The channels episodes are compared on.
inline constexpr const char* kChannels[] = {"visual", "instruction", "trajectory"};

// STORE.index, beside the store (a store is replaced whole when it grows; its index is not).
std::filesystem::path IndexDirFor(const std::filesystem::path& store_dir);

struct EmbedOptions {
  int visual_dim = 64;
  int instruction_dim = 128;
  // Threads embedding blocks of episodes; 0: every core for a single process, 1 per rank under
  // mpirun (its ranks already share the cores). The files are the same for any count.
  int threads = 0;
};

// Writes visual.emb (episodes), visual_frames.emb (frames), instruction.emb, trajectory.emb
// and embed.json (store content hash, dims) into `dir`. Throws Error naming the store and the
// frame on an undecodable image.
void EmbedStore(const store::Store& store, const std::filesystem::path& dir, const EmbedOptions& options);

// Episodes of another store embedded in `reference`'s space: the visual projection and the
// instruction model fitted on `reference` exactly as EmbedStore fits them (so a reference
// episode would get its own rows back), applied to every episode of `other` (recorded rollouts,
// which triage compares with the demonstrations). Rows are num_episodes() x dim, row-major, one
// matrix per channel in kChannels' order; the trajectory is z-scored with `other`'s statistics.
// Throws Error naming the store and frame on an undecodable image.
struct ForeignEmbeddings {
  std::vector<std::vector<float>> channels;  // visual, instruction, trajectory
  std::vector<int> dims;
};
ForeignEmbeddings EmbedAgainst(const store::Store& reference, const store::Store& other, const EmbedOptions& options);

// Throws Error unless `dir` holds a complete embedding of this very store (embed.json's content
// hash), so a killed or stale embed is never silently used.
void CheckEmbeddings(const store::Store& store, const std::filesystem::path& dir);

// Throws Error unless CheckEmbeddings passes and every channel has a FAISS index built over
// exactly the current embeddings (`vlaf index build` after the last embed).
void CheckIndexes(const store::Store& store, const std::filesystem::path& dir);

struct IndexBuildOptions {
  // A FAISS factory string or "hnswlib:M", or several separated by '|' to choose from; empty:
  // CandidateFactories() for each channel's size. The fastest at the target is kept.
  std::string factory;
  TuneOptions tune;  // the recall target the search-time setting is tuned for
};

// One index measured while choosing: its build time and what tuning found.
struct CandidateIndex {
  std::string factory;
  double build_seconds = 0;
  Tuning tuning;
};

struct BuiltIndex {
  std::string channel, factory;  // factory: the one chosen
  size_t rows = 0, added = 0;    // added < rows: the existing index was extended, not rebuilt
  Tuning tuning;
  std::vector<CandidateIndex> candidates;  // empty when an existing index was extended
};

// Builds <channel>.faiss for each channel's episode embeddings in `dir`. Each candidate factory
// (options.factory, or CandidateFactories) is built and tuned for the recall target
// (VectorIndex::TuneForRecall); the channel keeps the one that answered the tuning sample
// fastest at the target, or, with the default candidates, exact search when that was faster
// still. <channel>.faiss.json
// records the choice, its tuning and every candidate's measurements. An index built earlier
// with one of the candidate factories, over rows that are still the first rows of the embedding
// file (same bytes), is extended with the new rows and tuned again instead, while it reaches
// the target. Throws Error, leaving the old index, when no candidate reaches the target.
std::vector<BuiltIndex> BuildIndexes(const std::filesystem::path& dir, const IndexBuildOptions& options = {});

// The k nearest episodes to each of `episodes` in `channel`, excluding the episode itself; with
// `among`, only episodes listed there are candidates (the retain side of a split). One search;
// a run of several uses one NeighbourSearch.
std::vector<std::vector<Neighbour>> Neighbours(const std::filesystem::path& dir, const std::string& channel,
                                               const std::vector<uint64_t>& episodes, int k,
                                               const std::vector<uint64_t>* among = nullptr);

// Groups of two or more episodes with the same content hash (same actions and images).
std::vector<std::vector<uint64_t>> ExactDuplicates(const store::Store& store);

struct Duplicate {
  uint64_t forget, copy;
  std::string why;  // "same content hash" or "visual and instruction cosine >= threshold"
};

// The visual neighbours the leak check looks through per forget episode.
inline constexpr int kLeakNeighbours = 20;

// Copies of forget episodes among `retain`: the same content hash, or, among a forget
// episode's kLeakNeighbours nearest retain episodes on the visual channel, visual and
// instruction embeddings both within `cosine` of each other (re-encoded or re-recorded copies).
// Unlearning one copy while training keeps the other is a leak. Ascending by (forget, copy).
// `search`: the run's NeighbourSearch over `dir` (null: one of its own).
std::vector<Duplicate> FindLeaks(const store::Store& store, const std::filesystem::path& dir,
                                 const std::vector<uint64_t>& forget, const std::vector<uint64_t>& retain,
                                 float cosine = 0.98f, NeighbourSearch* search = nullptr);

}  // namespace vlaf::index
