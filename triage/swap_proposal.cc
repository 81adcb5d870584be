#include "triage/swap_proposal.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

namespace vlaf::triage {
namespace {

// Which episodes use each word, and which words share an instruction with it.
struct Vocabulary {
  std::map<std::string, std::vector<uint64_t>> uses;  // word -> episodes, ascending
  std::map<std::string, std::set<std::string>> with;  // word -> words in one instruction with it
  std::map<uint64_t, std::string> instruction;
};

Vocabulary VocabularyOf(const store::Store& store, const std::vector<uint64_t>& episodes) {
  Vocabulary v;
  for (uint64_t e : episodes) {
    const std::string text(store.str(store.episode(e).instruction));
    v.instruction[e] = text;
    const std::vector<std::string> list = InstructionWords(text);
    const std::set<std::string> words(list.begin(), list.end());
    for (const std::string& w : words) {
      v.uses[w].push_back(e);
      v.with[w].insert(words.begin(), words.end());
    }
  }
  return v;
}

// At most n of `from`, evenly spaced, so that a sample covers the whole of it (episodes in the
// store's order, words alphabetically) rather than its start.
template <typename T>
std::vector<T> EvenSample(const std::vector<T>& from, size_t n) {
  if (from.size() <= n) return from;
  std::vector<T> out;
  for (size_t i = 0; i < n; ++i) out.push_back(from[(2 * i + 1) * from.size() / (2 * n)]);
  return out;
}

// The q-quantile of v (linear between order statistics); v not empty.
double QuantileOf(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  const double at = q * static_cast<double>(v.size() - 1);
  const size_t lo = static_cast<size_t>(at);
  return lo + 1 < v.size() ? v[lo] + (at - static_cast<double>(lo)) * (v[lo + 1] - v[lo]) : v[lo];
}

// The words that can take `word`'s place: never in an instruction with it (nor with any of
// `also`), in min_uses episodes.
std::vector<std::string> Alternatives(const Vocabulary& v, const std::string& word, size_t min_uses,
                                      const std::vector<std::string>& also = {}) {
  std::vector<std::string> out;
  for (const auto& [w, uses] : v.uses) {
    bool apart = uses.size() >= min_uses && !v.with.at(word).count(w);
    for (const std::string& a : also) apart = apart && a != w && !v.with.at(a).count(w);
    if (apart) out.push_back(w);
  }
  return out;
}

// The quantiles[g] of log KL of each swap over the episodes of groups[g] it is visible in:
// result[s][g]; NaN where it is visible in none of them. One SwapDivergences call for all.
std::vector<std::vector<double>> LogKlQuantiles(TriagePolicy& policy, const store::Store& store, const Vocabulary& v,
                                                const std::vector<std::vector<uint64_t>>& groups,
                                                const std::vector<double>& quantiles,
                                                const std::vector<WordSwaps>& swaps, const ProposalOptions& o,
                                                std::vector<std::vector<size_t>>* seen) {
  std::vector<uint64_t> all;
  for (const auto& g : groups) all.insert(all.end(), g.begin(), g.end());
  const std::vector<std::vector<double>> kl = policy.SwapDivergences(store, all, swaps, o.batch_size, o.frames);
  std::vector<std::vector<double>> out(swaps.size(), std::vector<double>(groups.size(), NAN));
  seen->assign(swaps.size(), std::vector<size_t>(groups.size(), 0));
  for (size_t s = 0; s < swaps.size(); ++s) {
    size_t at = 0;
    for (size_t g = 0; g < groups.size(); ++g) {
      std::vector<double> logs;
      for (uint64_t e : groups[g]) {
        if (policy.SwapIsVisible(v.instruction.at(e), swaps[s])) logs.push_back(std::log(std::max(kl[s][at], 1e-12)));
        ++at;
      }
      (*seen)[s][g] = logs.size();
      if (!logs.empty()) out[s][g] = QuantileOf(logs, quantiles[g]);
    }
  }
  return out;
}

// How alike the contexts of two words are: the Jaccard index of the sets of the other words they
// appear with. Words of one slot of one template (red and blue in "pick up the _ cup") share
// theirs; a word of another template (a paraphrase's verb) shares almost none.
double ContextOverlap(const Vocabulary& v, const std::string& a, const std::string& b) {
  std::set<std::string> x = v.with.at(a), y = v.with.at(b);
  x.erase(a);
  y.erase(b);
  size_t both = 0;
  for (const std::string& w : x) both += y.count(w);
  const size_t either = x.size() + y.size() - both;
  return either ? static_cast<double>(both) / static_cast<double>(either) : 0.0;
}

// The episodes using `word` but not in `seed_set`, at most n, evenly spaced.
std::vector<uint64_t> OthersUsing(const Vocabulary& v, const std::string& word, const std::set<uint64_t>& seed_set,
                                  size_t n) {
  std::vector<uint64_t> others;
  for (uint64_t e : v.uses.at(word)) {
    if (!seed_set.count(e)) others.push_back(e);
  }
  return EvenSample(others, n);
}

// FROM against (up to max_to of) its TO words: its seeds against a sample of its other episodes.
WordTest TestWord(TriagePolicy& policy, const store::Store& store, const Vocabulary& v, const std::string& from,
                  const std::set<uint64_t>& seed_set, const ProposalOptions& o, size_t* tested) {
  std::vector<uint64_t> own;
  for (uint64_t e : v.uses.at(from)) {
    if (seed_set.count(e)) own.push_back(e);
  }
  const std::vector<uint64_t> others = OthersUsing(v, from, seed_set, o.others);
  std::vector<WordSwaps> swaps;
  std::vector<std::string> tos;
  for (const std::string& to : Alternatives(v, from, o.min_uses)) {
    if (ContextOverlap(v, from, to) >= o.min_context) tos.push_back(to);
  }
  for (const std::string& to : EvenSample(tos, o.max_to)) swaps.push_back({{from, to}});
  *tested += swaps.size();
  std::vector<std::vector<size_t>> seen;
  const auto median = LogKlQuantiles(policy, store, v, {own, others}, {0.5, o.other_quantile}, swaps, o, &seen);
  std::vector<WordTest> tried;
  std::vector<double> gaps;
  for (size_t s = 0; s < swaps.size(); ++s) {
    if (seen[s][0] < o.min_seeds || seen[s][1] == 0) continue;
    WordTest t;
    t.from = from;
    t.to = swaps[s].begin()->second;
    t.seeds = seen[s][0];
    t.others = seen[s][1];
    t.seed_log_kl = median[s][0];
    t.other_log_kl = median[s][1];
    spdlog::debug("triage: swap {}={}: seeds {} log KL {:.2f}, others {} log KL {:.2f}", from, t.to, t.seeds,
                  t.seed_log_kl, t.others, t.other_log_kl);
    gaps.push_back(t.gap());
    tried.push_back(t);
  }
  WordTest best;
  best.from = from;
  // The shortcut's own TO is the one the seeds act on already: of the swaps that move the other
  // episodes, the one under which the seeds' actions stay most where they were.
  for (const WordTest& t : tried) {
    if (t.gap() >= o.min_median_gap && (best.to.empty() || t.seed_log_kl < best.seed_log_kl)) best = t;
  }
  for (const WordTest& t : tried) {
    if (t.to != best.to && t.gap() > best.contrast_gap) {
      best.contrast = t.to;
      best.contrast_gap = t.gap();
    }
  }
  best.tos = gaps.size();
  if (!gaps.empty()) best.median_gap = QuantileOf(gaps, 0.5);
  best.proposed = !best.to.empty() && best.tos >= o.min_tos && best.median_gap >= o.min_median_gap;
  return best;
}

// The words filling the proposed swap's place, tested as FROM's paraphrases.
std::vector<ParaphraseTest> Paraphrases(TriagePolicy& policy, const store::Store& store, const Vocabulary& v,
                                        const WordTest& s, const ProposalOptions& o, size_t* tested) {
  std::vector<ParaphraseTest> out;
  if (s.contrast.empty() || !(s.contrast_gap > 0)) return out;
  for (const std::string& word : Alternatives(v, s.from, o.min_uses, {s.contrast, s.to})) {
    std::vector<std::vector<size_t>> seen;
    const auto q =
        LogKlQuantiles(policy, store, v, {EvenSample(v.uses.at(word), o.paraphrase_episodes)}, {o.other_quantile},
                       {{{word, s.from}}, {{word, s.contrast}}, {{word, s.to}}}, o, &seen);
    *tested += 3;
    if (seen[0][0] == 0 || seen[1][0] == 0 || seen[2][0] == 0) continue;
    ParaphraseTest p;
    p.word = word;
    p.from = s.from;
    p.contrast = s.contrast;
    p.to = s.to;
    p.episodes = seen[0][0];
    p.log_kl_to_from = q[0][0];
    p.log_kl_to_contrast = q[1][0];
    p.log_kl_to_to = q[2][0];
    p.strength = (std::min(p.log_kl_to_contrast, p.log_kl_to_to) - p.log_kl_to_from) / s.contrast_gap;
    spdlog::debug("triage: paraphrase {} of {}: log KL to it {:.2f}, to {} {:.2f}, to {} {:.2f}: strength {:.2f}", word,
                  s.from, p.log_kl_to_from, s.contrast, p.log_kl_to_contrast, s.to, p.log_kl_to_to, p.strength);
    out.push_back(p);
  }
  // Strongest first; paraphrases of one word fill one place, so a word in an instruction with one
  // already accepted, or in another context, is another slot's word (a verb or a noun of the
  // paraphrases' template).
  std::stable_sort(out.begin(), out.end(),
                   [](const ParaphraseTest& a, const ParaphraseTest& b) { return a.strength > b.strength; });
  std::vector<std::string> accepted;
  for (ParaphraseTest& p : out) {
    p.accepted = p.strength >= o.paraphrase_share;
    for (const std::string& a : accepted) {
      p.accepted = p.accepted && !v.with.at(a).count(p.word) && ContextOverlap(v, a, p.word) >= o.min_context;
    }
    if (p.accepted) accepted.push_back(p.word);
  }
  return out;
}

}  // namespace

SwapProposal ProposeSwaps(TriagePolicy& policy, const store::Store& store, const std::vector<uint64_t>& episodes,
                          const std::vector<uint64_t>& seeds, const ProposalOptions& o) {
  const Vocabulary v = VocabularyOf(store, episodes);
  const std::set<uint64_t> seed_set(seeds.begin(), seeds.end());
  std::map<std::string, size_t> in_seeds;
  for (uint64_t e : seeds) {
    const std::vector<std::string> list = InstructionWords(v.instruction.at(e));
    for (const std::string& w : std::set<std::string>(list.begin(), list.end())) ++in_seeds[w];
  }
  SwapProposal proposal;
  std::map<std::string, size_t> evidence;  // word -> seeds behind its swap
  for (const auto& [from, count] : in_seeds) {
    if (count < o.min_seeds) continue;
    WordTest t = TestWord(policy, store, v, from, seed_set, o, &proposal.tested);
    if (t.tos == 0) continue;
    if (t.proposed) {
      proposal.swaps[from] = t.to;
      evidence[from] = t.seeds;
    }
    proposal.words.push_back(t);
  }
  // A paraphrase takes the swap of the FROM with the most seeds behind it, its own included.
  std::vector<WordTest> order = proposal.words;
  std::stable_sort(order.begin(), order.end(), [](const WordTest& a, const WordTest& b) { return a.seeds > b.seeds; });
  for (const WordTest& t : order) {
    if (!t.proposed) continue;
    for (ParaphraseTest& p : Paraphrases(policy, store, v, t, o, &proposal.tested)) {
      if (p.accepted && (!evidence.count(p.word) || evidence[p.word] < t.seeds)) {
        proposal.swaps[p.word] = t.to;
        evidence[p.word] = t.seeds;
      }
      proposal.paraphrases.push_back(p);
    }
  }
  return proposal;
}

}  // namespace vlaf::triage
