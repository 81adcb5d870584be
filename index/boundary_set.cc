#include "index/boundary_set.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <random>
#include <set>
#include <unordered_set>

#include "index/index.h"
#include "index/pair_scores.h"
#include "util/error.h"

namespace vlaf::index {

namespace {

std::unordered_set<uint64_t> Disjoint(const std::vector<uint64_t>& forget, const std::vector<uint64_t>& retain) {
  std::unordered_set<uint64_t> f(forget.begin(), forget.end());
  for (uint64_t r : retain) {
    if (f.count(r)) Fail("episode {} is both in the forget set and a retain candidate", r);
  }
  return f;
}

}  // namespace

BoundarySet BuildBoundarySet(const store::Store& store, const std::filesystem::path& dir,
                             const std::vector<uint64_t>& forget, const std::vector<uint64_t>& retain,
                             const BoundaryOptions& opt, NeighbourSearch* search) {
  std::optional<NeighbourSearch> own;
  if (search == nullptr) search = &own.emplace(dir);
  const std::unordered_set<uint64_t> forget_set = Disjoint(forget, retain);
  const std::unordered_set<uint64_t> retain_set(retain.begin(), retain.end());
  PairScores scores(store, dir);
  BoundarySet out;
  {
    // Reference pairs: a forget episode and a retain episode of one of the forget set's
    // datasets. In a store mixing datasets, pairs across datasets are far apart on every
    // channel and would make any same-dataset episode look near.
    std::set<uint32_t> forget_datasets;
    for (uint64_t f : forget) forget_datasets.insert(store.episode(f).dataset);
    std::vector<uint64_t> pool;
    for (uint64_t r : retain) {
      if (forget_datasets.count(store.episode(r).dataset)) pool.push_back(r);
    }
    std::mt19937_64 rng(opt.seed);
    std::vector<float> v, ins, tr;
    for (int i = 0; i < 2000 && !pool.empty() && !forget.empty(); ++i) {
      const uint64_t a = forget[rng() % forget.size()], b = pool[rng() % pool.size()];
      v.push_back(scores.Visual(a, b));
      ins.push_back(scores.Instruction(a, b));
      tr.push_back(scores.Chamfer(a, b));
    }
    auto quantile = [](std::vector<float> x, double q) {
      if (x.empty()) return 0.0f;
      std::sort(x.begin(), x.end());
      return x[static_cast<size_t>(q * static_cast<double>(x.size() - 1))];
    };
    out.visual_min = opt.visual_min >= 0 ? opt.visual_min : quantile(v, opt.quantile);
    out.instruction_min = opt.instruction_min >= 0 ? opt.instruction_min : quantile(ins, opt.quantile);
    out.trajectory_max = opt.trajectory_max >= 0 ? opt.trajectory_max : quantile(tr, (1 - opt.quantile) / 4);
  }
  // Best margin over its channel's threshold per candidate; ties keep the first forget partner.
  std::map<uint64_t, std::pair<float, BoundaryMember>> best;
  // The search runs among the retain episodes only, so k neighbours are k retain ones.
  const int ask = static_cast<int>(std::min<size_t>(store.num_episodes(), static_cast<size_t>(opt.k)));
  for (const std::string& channel : opt.channels) {
    auto nn = search->Find(channel, forget, ask, &retain);
    for (size_t i = 0; i < forget.size(); ++i) {
      int kept = 0;
      for (const Neighbour& n : nn[i]) {
        if (kept >= opt.k) break;
        if (forget_set.count(n.episode) || !retain_set.count(n.episode)) continue;
        ++kept;
        BoundaryMember m;
        m.episode = n.episode;
        m.partner = forget[i];
        m.channel = channel;
        m.visual = scores.Visual(forget[i], n.episode);
        m.instruction = scores.Instruction(forget[i], n.episode);
        m.trajectory = scores.Chamfer(forget[i], n.episode);
        // The margin as a share of the room past the threshold, so channels compare.
        float margin;
        if (channel == "visual")
          margin = (m.visual - out.visual_min) / std::max(1e-6f, 1 - out.visual_min);
        else if (channel == "instruction")
          margin = (m.instruction - out.instruction_min) / std::max(1e-6f, 1 - out.instruction_min);
        else
          margin = (out.trajectory_max - m.trajectory) / std::max(1e-6f, out.trajectory_max);
        // Strictly closer: where a channel cannot tell episodes apart (one instruction for a
        // whole dataset, no images) the threshold is its maximum and nobody passes it.
        if (margin <= 0) continue;
        auto it = best.find(n.episode);
        if (it == best.end() || margin > it->second.first) best[n.episode] = {margin, m};
      }
    }
  }
  std::vector<std::pair<float, BoundaryMember>> ranked;
  for (auto& [e, v] : best) ranked.push_back(v);
  const size_t budget = static_cast<size_t>(std::floor(opt.max_fraction * static_cast<double>(retain.size())));
  if (ranked.size() > budget) {
    std::stable_sort(ranked.begin(), ranked.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
    ranked.resize(budget);
  }
  for (auto& r : ranked) out.members.push_back(r.second);
  std::sort(out.members.begin(), out.members.end(),
            [](const BoundaryMember& a, const BoundaryMember& b) { return a.episode < b.episode; });
  return out;
}

}  // namespace vlaf::index
