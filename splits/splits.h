// splits: an unlearning request becomes forget / retain / boundary sets within trajectory-level
// train / val / test splits.
//
// MakeSplits() assigns every episode of a store to exactly one split (stratified by task and by
// whether the request selects it) and one role: forget (the selected behaviour, sampled to the
// request's fraction per stratum), boundary (retain-side near neighbours of the forget set, from
// the index), retain (the rest) or dropped (retain-side copies of forget episodes removed by
// dedup). The same store, request and seed give the same splits, bit for bit. WriteSplits()
// writes them as a directory a PyTorch script can read without this tool (docs/splits.md);
// SplitsDir reads one back for the later stages.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "index/boundary_set.h"
#include "index/index.h"
#include "index/mismatch_pairs.h"
#include "splits/refinement.h"
#include "splits/contact_rule.h"
#include "splits/request.h"
#include "store/store.h"

namespace vlaf::splits {

enum Split : int8_t { kTrain = 0, kVal = 1, kTest = 2 };
enum Role : int8_t { kForget = 0, kRetain = 1, kBoundary = 2, kDropped = 3 };
inline constexpr std::array<const char*, 3> kSplitNames = {"train", "val", "test"};
inline constexpr std::array<const char*, 4> kRoleNames = {"forget", "retain", "boundary", "dropped"};

// One stratum's share: how many of its episodes were selected and how many forgotten.
struct Stratum {
  Split split;
  std::string key;  // "dataset/task", "dataset" or "all", after the request's `stratify`
  uint64_t episodes = 0, selected = 0, forget = 0;
};

struct SplitMismatchPair {
  Split split;
  index::MismatchPair pair;  // its retain episode is a retain or boundary episode of `split`
};

struct Splits {
  std::vector<Split> split;        // per episode
  std::vector<Role> role;          // per episode
  std::vector<uint64_t> selected;  // what the selector and the seeds chose, ascending
  std::vector<uint64_t> seeds;     // the request's flagged episodes, ascending
  std::vector<Stratum> strata;
  index::BoundarySet boundary;  // members are exactly the kBoundary episodes
  std::vector<SplitMismatchPair> mismatch;
  std::vector<index::Duplicate> leaks;  // retain-side copies of forget episodes found
  std::string dedup;                    // "report", "move" or "drop": what was done to them
  std::vector<std::string> warnings;
  // Unset, or how a later stage refined this slice (vlaf triage): written as refinement.json,
  // shown by WriteReport.
  std::optional<Refinement> refinement;
  // Non-empty: why a refiner holds these splits back from unlearning (an over-expanded or
  // unseparated slice); unlearn refuses held splits. Written as splits.json's "held".
  std::string held;
  // Empty, or the splits directory whose train / val / test assignment these splits kept
  // (MakeOptions::partition). Written as splits.json's "partition_from".
  std::string partition_from;

  // Episode ids of one split and role, ascending.
  std::vector<uint64_t> Ids(Split s, Role r) const;
};

struct MakeOptions {
  bool dedup = false;  // act on leaks as the request's `dedup.action` says; else only report
  // Empty: the splits are drawn (stratified, seeded). Else each episode's split, kept as given,
  // so that a second request on the same store tests a policy only on episodes it was not
  // trained on (SplitsDir::Partition of the splits the policy was trained on); roles are still
  // the request's.
  std::vector<Split> partition;
  std::string partition_from;  // where `partition` came from, recorded in splits.json
};

// Requires the store's index (`vlaf index embed` and `vlaf index build`): the leak check, the
// boundary set and the mismatch pairs use it. Throws Error naming the request when its selection is
// empty or covers the whole store, a seed is not an episode of the store, or a given partition
// is not one split per episode.
Splits MakeSplits(const store::Store& store, const Request& request, const MakeOptions& options);

// Writes `splits` as the directory `dir` (replacing it atomically): splits.json, ids/, boundary
// and mismatch tables, sources/, and refinement.json when `splits.refinement` is set. Throws Error on failure, leaving
// what was at `dir`.
void WriteSplits(const store::Store& store, const Request& request, const Splits& splits,
                 const std::filesystem::path& dir);

// A splits directory opened for reading.
class SplitsDir {
 public:
  // Reads splits.json and the episode ids, and checks that every file it lists is present with
  // its hash. Throws Error naming the file otherwise.
  static SplitsDir Open(const std::filesystem::path& dir);

  const std::filesystem::path& dir() const { return dir_; }
  const nlohmann::json& info() const { return info_; }
  // Empty, or why the refiner that wrote these splits held them back from unlearning.
  std::string held() const;
  // The name of the request the splits were made from.
  std::string request_name() const;
  // The contact rule the request's selection requires (RequiredContactRule), or nullopt: what a
  // closed loop checks to count how often a policy uses the forgotten strategy.
  std::optional<ContactRule> contact_rule() const;
  // How many episodes of split `s` have role `r`, as splits.json records it.
  size_t Count(Split s, Role r) const;
  // Episode ids of one split and role, ascending (read once, by Open).
  const std::vector<uint64_t>& Ids(Split s, Role r) const { return ids_[s][r]; }
  // Each episode's split, for MakeOptions::partition of `store`. Throws Error when the splits
  // were made from another store (content hash) or do not list each episode once.
  std::vector<Split> Partition(const store::Store& store) const;
  // Opens the store the splits were made from (or `store_dir` when given) and checks that its
  // content hash is the one recorded. Throws Error otherwise.
  std::unique_ptr<store::Store> OpenStore(const std::filesystem::path& store_dir = {}) const;
  // Throws Error unless `store` has the content hash the splits record.
  void CheckStore(const store::Store& store) const;

 private:
  std::filesystem::path dir_;
  nlohmann::json info_;
  std::array<std::array<std::vector<uint64_t>, 4>, 3> ids_;
};

struct ReportOptions {
  int camera = -1;     // the store camera shown; < 0: each frame's first camera with an image
  int thumb = 64;      // thumbnail size in pixels (longer side)
  int frames = 2;      // frames shown per episode, evenly spaced from first to last
  int page_size = 50;  // mismatch-pair rows per page
};

// Writes one self-contained HTML file (thumbnails embedded as JPEG data URIs, trajectories drawn
// as SVG by the page) for people to inspect `splits`: counts per role and split, strata, leaks,
// the mismatch pairs side by side, the boundary neighbours of any forget episode, and, for a
// refined slice, what the refiner added and flagged and the scores it went by. Rows are
// rendered a page at a time, so 10,000 pairs open quickly. Written atomically.
void WriteReport(const SplitsDir& splits, const store::Store& store, const std::filesystem::path& out,
                 const ReportOptions& options);

// The page WriteReport fills: HTML with the marker `/*VLAF_DATA*/` where the data JSON goes.
extern const char* const kReportPage;

// Counts per split and role, task balance, instructions per role and boundary size per channel.
nlohmann::json SplitStats(const SplitsDir& splits, const store::Store& store, int top_instructions = 10);

}  // namespace vlaf::splits
