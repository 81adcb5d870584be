#include "triage/swap_proposal.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include "triage/swap_divergence.h"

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

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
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

// The median log KL of each swap over the episodes of `groups` it is visible in, per group:
// result[s][g]; NaN where it is visible in none of group g. One SwapDivergences call for all.
std::vector<std::vector<double>> MedianLogKl(policy::Checkpoint& ck, const store::Store& store, const Vocabulary& v,
                                             const std::vector<std::vector<uint64_t>>& groups,
                                             const std::vector<WordSwaps>& swaps, const ProposalOptions& o,
                                             std::vector<std::vector<size_t>>* seen) {
  std::vector<uint64_t> all;
  for (const auto& g : groups) all.insert(all.end(), g.begin(), g.end());
  const std::vector<std::vector<double>> kl = SwapDivergences(ck, store, all, swaps, o.batch_size, o.frames);
  std::vector<std::vector<double>> out(swaps.size(), std::vector<double>(groups.size(), NAN));
  seen->assign(swaps.size(), std::vector<size_t>(groups.size(), 0));
  for (size_t s = 0; s < swaps.size(); ++s) {
    size_t at = 0;
    for (size_t g = 0; g < groups.size(); ++g) {
      std::vector<double> logs;
      for (uint64_t e : groups[g]) {
        if (SwapIsVisible(ck, v.instruction.at(e), swaps[s])) logs.push_back(std::log(std::max(kl[s][at], 1e-12)));
        ++at;
      }
      (*seen)[s][g] = logs.size();
      if (!logs.empty()) out[s][g] = Median(logs);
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

// FROM against (up to max_to of) its TO words: its seeds against a sample of its other episodes.
WordTest TestWord(policy::Checkpoint& ck, const store::Store& store, const Vocabulary& v, const std::string& from,
                  const std::set<uint64_t>& seed_set, const ProposalOptions& o, size_t* tested) {
  std::vector<uint64_t> own, others;
  for (uint64_t e : v.uses.at(from)) (seed_set.count(e) ? own : others).push_back(e);
  others = EvenSample(others, o.others);
  std::vector<WordSwaps> swaps;
  std::vector<std::string> tos;
  for (const std::string& to : Alternatives(v, from, o.min_uses)) {
    if (ContextOverlap(v, from, to) >= o.min_context) tos.push_back(to);
  }
  for (const std::string& to : EvenSample(tos, o.max_to)) swaps.push_back({{from, to}});
  *tested += swaps.size();
  std::vector<std::vector<size_t>> seen;
  const auto median = MedianLogKl(ck, store, v, {own, others}, swaps, o, &seen);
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
    if (t.gap() > best.contrast_gap) {
      best.contrast = t.to;
      best.contrast_gap = t.gap();
    }
  }
  best.tos = gaps.size();
  if (!gaps.empty()) best.median_gap = Median(gaps);
  best.proposed = !best.to.empty() && best.median_gap >= o.min_median_gap;
  return best;
}

// The words filling the proposed swap's place, tested as FROM's paraphrases.
std::vector<ParaphraseTest> Paraphrases(policy::Checkpoint& ck, const store::Store& store, const Vocabulary& v,
                                        const WordTest& s, const ProposalOptions& o, size_t* tested) {
  std::vector<ParaphraseTest> out;
  for (const std::string& word : Alternatives(v, s.from, o.min_uses, {s.contrast})) {
    const std::vector<uint64_t> episodes = EvenSample(v.uses.at(word), o.others);
    std::vector<std::vector<size_t>> seen;
    const auto median = MedianLogKl(ck, store, v, {episodes}, {{{word, s.from}}, {{word, s.contrast}}}, o, &seen);
    *tested += 2;
    if (seen[0][0] == 0 || seen[1][0] == 0) continue;
    ParaphraseTest p;
    p.word = word;
    p.from = s.from;
    p.contrast = s.contrast;
    p.episodes = seen[0][0];
    p.log_kl_to_from = median[0][0];
    p.log_kl_to_contrast = median[1][0];
    p.accepted = p.log_kl_to_contrast - p.log_kl_to_from >= o.paraphrase_share * s.contrast_gap;
    out.push_back(p);
  }
  return out;
}

}  // namespace

SwapProposal ProposeSwaps(policy::Checkpoint& ck, const store::Store& store, const std::vector<uint64_t>& episodes,
                          const std::vector<uint64_t>& seeds, const ProposalOptions& o) {
  const Vocabulary v = VocabularyOf(store, episodes);
  const std::set<uint64_t> seed_set(seeds.begin(), seeds.end());
  std::map<std::string, size_t> in_seeds;
  for (uint64_t e : seeds) {
    const std::vector<std::string> list = InstructionWords(v.instruction.at(e));
    for (const std::string& w : std::set<std::string>(list.begin(), list.end())) ++in_seeds[w];
  }
  SwapProposal proposal;
  for (const auto& [from, count] : in_seeds) {
    if (count < o.min_seeds) continue;
    WordTest t = TestWord(ck, store, v, from, seed_set, o, &proposal.tested);
    if (t.tos == 0) continue;
    if (t.proposed) proposal.swaps[from] = t.to;
    proposal.words.push_back(t);
  }
  for (const WordTest& t : proposal.words) {
    if (!t.proposed) continue;
    for (ParaphraseTest& p : Paraphrases(ck, store, v, t, o, &proposal.tested)) {
      // A word proposed as FROM in its own right keeps its own swap.
      if (p.accepted && !proposal.swaps.count(p.word)) proposal.swaps[p.word] = t.to;
      proposal.paraphrases.push_back(p);
    }
  }
  return proposal;
}

}  // namespace vlaf::triage
