// triage: refine a request's forget slice with the base policy's own gradients (Algorithm 1's
// INFLUENCE_TRIAGE). The slice the request's selector and seeds found is the seed set; every
// other episode of the policy's datasets is a candidate, scored by how much its per-example
// gradient (triage/gradient_features.h), or what another scoring method reads
// (triage/scoring_method.h), resembles the seeds'. Candidates scoring like the
// seeds join the slice; seeds scoring like the pool are flagged; the refined request is split
// again, so its boundary set and mismatch pairs are rebuilt for the refined slice.
#pragma once

#include <optional>

#include "triage/triage_options.h"
#include "triage/triage_report.h"

namespace vlaf::triage {

// Runs triage and writes OUT. Returns the report (also OUT/triage.json, triage/triage_report.h):
// the method and its settings, the threshold, per-episode scores and ranks, what was added and
// flagged, the refined splits' counts and the guard's verdict. OUT/splits carries the same story
// as its refinement.json, which the splits report shows. Throws Error naming the input on a bad
// option (CheckTriageOptions), checkpoint, splits, request or a store without its index; OUT is
// left as it was.
//
// Under mpirun every rank calls it with the same options: each computes the gradient features of
// a share of the pool's frames and the ranks combine them (the preconditioner's statistics are
// summed across ranks); rank 0 writes OUT and returns the report, the others an empty one
// (std::nullopt). The scores match one process's up to the order of those sums (docs/scale.md
// has the tolerance).
std::optional<TriageReport> RunTriage(const TriageOptions& options);

}  // namespace vlaf::triage
