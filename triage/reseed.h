// Re-seeding: the refined slice of one scoring pass becomes the seed set of the next, until the
// slice stops changing. Ten flagged seeds give a noisy mean direction to score against; the few
// hundred episodes the first pass finds give a sharper one (docs/results/2026-12-20-triage-reseeding.md). A
// slice that keeps growing is drift, not a sharper direction, and the first pass then stands.
#pragma once

#include <cstddef>
#include <functional>
#include <string>
#include <vector>

#include "triage/influence_scores.h"

namespace vlaf::triage {

// The join threshold from the current members' leave-one-out scores and the other rows' scores
// (MixtureThreshold, a quantile of the members', or FdrThreshold of the others' z's). Both lists are non-empty when it
// is called.
using ThresholdRule = std::function<double(const std::vector<double>& members, const std::vector<double>& others)>;

// Re-seeding's course (triage.json's "reseed"): the slice after each pass, and which stands.
struct Reseeding {
  std::vector<size_t> sizes;  // the slice after each pass; sizes[0] is the first pass's
  bool converged = false;     // a pass reproduced the slice it was scored against
  bool accepted = false;      // the fixed point is the result; false: the first pass is
  std::string why;            // why the first pass stands, when it does after re-seeding
};
template <typename Visit>
void Fields(Reseeding& r, Visit&& v) {
  v("sizes", r.sizes);
  v("converged", r.converged);
  v("accepted", r.accepted);
  v("why", r.why);
}

struct ReseedResult : Reseeding {
  std::vector<double> score;    // every row's score against `members` (a member's: leave-one-out)
  double threshold = 0;         // the rule's threshold on `score`
  std::vector<size_t> members;  // the refined slice's rows, seeds included, ascending
};

// Scores the n rows of the row-major n x d matrix x against the seed rows, joins the rows the
// rule admits, then re-scores against that slice, at most `rounds` more times, until a pass
// admits exactly the slice it was scored against (the seeds always stay in). Returns the fixed
// point when one is reached with at most `max_members` members (0: any number) and, with
// max_growth > 0, at most max_growth times the first pass's members; else the first pass with
// `why` set; rounds 0 returns the first pass. Every row outside `members` scores
// below `threshold` and every member that is not a seed at or above it.
// With `null` (RandomSetNullOf x), each pass's scores are first standardised against it for the
// set they were scored against (StandardizedScores), so `score` and `threshold` are z's.
// Requires at least two seeds, each < n and listed once, and max_growth 0 or >= 1. x is not modified.
// Thread safety: a pure function.
ReseedResult Reseed(const float* x, size_t n, int d, const std::vector<size_t>& seeds, Similarity similarity,
                    const ThresholdRule& rule, int rounds, double max_growth, size_t max_members,
                    const RandomSetNull* null = nullptr);

}  // namespace vlaf::triage
