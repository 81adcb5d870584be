#include "index/mismatch_pairs.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <optional>
#include <set>
#include <unordered_set>

#include "index/index.h"
#include "index/instruction_embedding.h"
#include "index/pair_scores.h"
#include "util/error.h"

namespace vlaf::index {

std::vector<MismatchPair> BuildMismatchPairs(const store::Store& store, const std::filesystem::path& dir,
                                             const std::vector<uint64_t>& forget, const std::vector<uint64_t>& retain,
                                             const MismatchOptions& opt, NeighbourSearch* search) {
  std::optional<NeighbourSearch> own;
  if (search == nullptr) search = &own.emplace(dir);
  const std::unordered_set<uint64_t> forget_set(forget.begin(), forget.end());
  const std::unordered_set<uint64_t> retain_set(retain.begin(), retain.end());
  for (uint64_t r : retain) {
    if (forget_set.count(r)) Fail("episode {} is both in the forget set and a retain candidate", r);
  }
  PairScores scores(store, dir);
  std::map<std::string, std::vector<uint64_t>> retain_by_text;
  for (uint64_t r : retain) {
    retain_by_text[NormalizeInstruction(store.str(store.episode(r).instruction))].push_back(r);
  }
  auto score = [&](uint64_t f, uint64_t r, bool same) {
    MismatchPair p;
    p.forget = f;
    p.retain = r;
    p.instruction = scores.Instruction(f, r);
    p.visual = scores.Visual(f, r);
    p.trajectory = std::exp(-scores.Chamfer(f, r));
    p.combined = opt.w_instruction * p.instruction + opt.w_visual * p.visual + opt.w_trajectory * p.trajectory;
    p.reason = same ? "same instruction" : "closest instruction-scene pair";
    return p;
  };
  // Ranked candidates per forget episode: same-instruction ones (by combined score) first,
  // else the union of the instruction and visual neighbours.
  std::vector<std::vector<MismatchPair>> ranked(forget.size());
  // The nearest `candidates` retain episodes on each channel, searched among the retain side only.
  const int ask = static_cast<int>(std::min<uint64_t>(retain.size(), static_cast<uint64_t>(opt.candidates)));
  auto by_instruction = search->Find("instruction", forget, ask, &retain);
  auto by_visual = search->Find("visual", forget, ask, &retain);
  for (size_t i = 0; i < forget.size(); ++i) {
    const uint64_t f = forget[i];
    auto same = retain_by_text.find(NormalizeInstruction(store.str(store.episode(f).instruction)));
    std::vector<MismatchPair>& c = ranked[i];
    std::set<uint64_t> seen;
    if (same != retain_by_text.end()) {
      for (uint64_t r : same->second) c.push_back(score(f, r, true));
      for (uint64_t r : same->second) seen.insert(r);
    }
    std::vector<MismatchPair> other;
    for (const auto* nn : {&by_instruction[i], &by_visual[i]}) {
      for (const Neighbour& n : *nn) {
        if (!retain_set.count(n.episode) || !seen.insert(n.episode).second) continue;
        other.push_back(score(f, n.episode, false));
      }
    }
    auto better = [](const MismatchPair& a, const MismatchPair& b) {
      return a.combined != b.combined ? a.combined > b.combined : a.retain < b.retain;
    };
    std::sort(c.begin(), c.end(), better);
    std::sort(other.begin(), other.end(), better);
    c.insert(c.end(), other.begin(), other.end());
  }
  std::vector<MismatchPair> out;
  if (!opt.one_to_one) {
    for (auto& c : ranked) {
      if (!c.empty()) out.push_back(c.front());
    }
    return out;
  }
  // Greedy one-to-one: the forget episodes with the strongest first choice pick first.
  std::vector<size_t> order(forget.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    const float sa = ranked[a].empty() ? -1e9f : ranked[a].front().combined;
    const float sb = ranked[b].empty() ? -1e9f : ranked[b].front().combined;
    return sa > sb;
  });
  std::unordered_set<uint64_t> taken;
  std::vector<std::optional<MismatchPair>> chosen(forget.size());
  for (size_t i : order) {
    for (size_t j = 0; j < ranked[i].size(); ++j) {
      if (taken.count(ranked[i][j].retain)) continue;
      MismatchPair p = ranked[i][j];
      if (j > 0) p.reason += " (one-to-one: first choice taken)";
      taken.insert(p.retain);
      chosen[i] = p;
      break;
    }
  }
  for (auto& c : chosen) {
    if (c) out.push_back(*c);
  }
  return out;
}

}  // namespace vlaf::index
