#include "triage/reseed.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>

#include "util/error.h"

namespace vlaf::triage {

namespace {

struct Pass {
  std::vector<double> score;
  double threshold = 0;
  std::vector<size_t> members;
};

// One scoring pass against `against`: the rows the rule admits, plus the seeds.
Pass Score(const float* x, size_t n, int d, const std::vector<size_t>& against, const std::vector<bool>& is_seed,
           Similarity similarity, const ThresholdRule& rule, const RandomSetNull* null) {
  Pass p;
  p.score = ScoreAgainstSeeds(x, n, d, against, similarity);
  std::vector<bool> in(n, false);
  for (size_t i : against) in[i] = true;
  if (null != nullptr) p.score = StandardizedScores(p.score, *null, in, against.size());
  std::vector<double> inside, outside;
  for (size_t i = 0; i < n; ++i) (in[i] ? inside : outside).push_back(p.score[i]);
  // With nothing outside nothing more can join; the members' lowest score stands as the threshold.
  p.threshold = outside.empty() ? *std::min_element(inside.begin(), inside.end()) : rule(inside, outside);
  for (size_t i = 0; i < n; ++i) {
    if (is_seed[i] || p.score[i] >= p.threshold) p.members.push_back(i);
  }
  return p;
}

}  // namespace

ReseedResult Reseed(const float* x, size_t n, int d, const std::vector<size_t>& seeds, Similarity similarity,
                    const ThresholdRule& rule, int rounds, double max_growth, size_t max_members,
                    const RandomSetNull* null) {
  if (max_growth != 0 && max_growth < 1) {
    Fail("triage: max_round_growth must be 0 (no bound) or at least 1 (got {})", max_growth);
  }
  if (rounds < 0) Fail("triage: rounds must be 0 or more (got {})", rounds);
  std::vector<bool> is_seed(n, false);
  for (size_t s : seeds) {
    if (s >= n) Fail("triage: seed row {} of {}", s, n);
    is_seed[s] = true;
  }
  std::vector<size_t> sorted = seeds;
  std::sort(sorted.begin(), sorted.end());
  const Pass first = Score(x, n, d, sorted, is_seed, similarity, rule, null);
  ReseedResult r;
  r.sizes.push_back(first.members.size());
  auto result = [&](const Pass& p, bool accepted) {
    r.score = p.score;
    r.threshold = p.threshold;
    r.members = p.members;
    r.accepted = accepted;
    return r;
  };
  if (first.members == sorted) {  // nothing joined: the first pass is its own fixed point
    r.converged = true;
    return result(first, true);
  }
  // Seeds scoring below the threshold stay in the slice, so the fixed point compares slices,
  // not the rule's verdicts.
  Pass current = first;
  for (int round = 1; round <= rounds; ++round) {
    Pass next = Score(x, n, d, current.members, is_seed, similarity, rule, null);
    r.sizes.push_back(next.members.size());
    if (next.members == current.members) {
      r.converged = true;
      const double growth = static_cast<double>(next.members.size()) / static_cast<double>(first.members.size());
      if (max_members > 0 && next.members.size() > max_members) {
        r.why = fmt::format("the fixed point ({} episodes) is larger than the guard allows ({})", next.members.size(),
                            max_members);
        return result(first, false);
      }
      if (max_growth == 0 || growth <= max_growth) return result(next, true);
      r.why =
          fmt::format("the fixed point ({} episodes) is {:.2f}x the first pass's {} (more than max_round_growth {})",
                      next.members.size(), growth, first.members.size(), max_growth);
      return result(first, false);
    }
    current = std::move(next);
  }
  if (rounds > 0) {
    r.why = fmt::format("no fixed point in {} rounds (slice sizes {})", rounds, fmt::join(r.sizes, ", "));
  }
  return result(first, false);
}

}  // namespace vlaf::triage
