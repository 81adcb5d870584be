// The typed reader of a triage output directory's report (OUT/triage.json, written by
// RunTriage): what the pipeline's report and the CLI show of a triage, without parsing its JSON
// by key themselves. Torch-free. The refined splits are OUT/splits (splits::SplitsDir).
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace vlaf::triage {

// The over-expansion guard's verdict (TriageOptions::max_share, max_growth, min_auc,
// accept_expansion).
struct GuardVerdict {
  double growth = 0, max_growth = 0;  // refined forget slice over the seeds (max 0: no bound)
  double share = 0, max_share = 0;    // refined forget slice over the pool
  double auc = 0, min_auc = 0;        // seeds' leave-one-out scores against the candidates'
  std::vector<std::string> reasons;   // empty: it passed
  bool accepted = false;              // it tripped and the user accepted the expansion
  bool held = false;                  // the refined splits are held back from unlearning
};

// Re-seeding's course (TriageOptions::rounds): the slice after each pass, and which stands.
struct Reseeding {
  std::vector<size_t> sizes;  // sizes[0]: the first pass's refined slice
  bool converged = false;     // a pass reproduced the slice it was scored against
  bool accepted = false;      // that fixed point is the refined slice; false: the first pass is
  std::string why;            // why the first pass stands, when re-seeding ran and it does
};

struct TriageReport {
  std::string request, method;
  size_t seeds = 0, candidates = 0, refined_forget = 0;
  double threshold = 0, pool_median = 0, seconds = 0;
  std::vector<uint64_t> added, flagged;
  GuardVerdict guard;
  Reseeding reseed;

  // Reads OUT/triage.json. Throws Error naming the file and field when it is missing or malformed.
  static TriageReport Read(const std::filesystem::path& out);
};

}  // namespace vlaf::triage
