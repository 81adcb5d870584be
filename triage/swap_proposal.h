// Proposing the counterfactual method's word swaps from the seeds, for a user who has flagged
// episodes but cannot name the shortcut's words (nor every paraphrase of them).
//
// A shortcut gives a word of the seeds' instructions a meaning for the seeds that it lacks
// elsewhere: on the seeds the policy acts on "blue" as it would on "red", on the episodes it
// grounds as on blue. So FROM=TO is proposed when FROM is in the seeds' instructions, TO takes
// FROM's place in other instructions (the two never appear in one, and appear with the same
// words), and swapping FROM for TO moves
// the policy's actions much less on the seeds than on the other episodes that use FROM. Swaps
// that move every episode (another object) or none (a synonym the policy reads alike) fail that
// test. A word the policy reads as FROM (swapping it for FROM leaves its episodes' actions where
// they were, swapping it for TO or another word in FROM's place moves them) is FROM's paraphrase
// and gets the same swap, so paraphrases no seed uses are still candidates
// (docs/results/2026-12-21-triage-swap-proposal.md has the measurements behind the thresholds).
#pragma once

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "store/store.h"
#include "triage/triage_policy.h"
#include "triage/word_swaps.h"

namespace vlaf::triage {

struct ProposalOptions {
  size_t min_seeds = 3;  // FROM must be in at least this many seeds' instructions
  size_t min_tos = 3;    // and have at least this many TO words (each with min_seeds seeds seeing it)
  size_t min_uses = 10;  // TO and paraphrases: words in fewer episodes' instructions are not tried
  // TO words: in FROM's place, in no instruction with it and in the same context (ContextOverlap,
  // the Jaccard index of the words each appears with, at least min_context); at most max_to of
  // them, evenly spaced.
  double min_context = 0.5;
  size_t max_to = 16;
  size_t others = 32;  // non-seed episodes using a word that a test reads, evenly spaced
  // The quantile of log KL read over those: some of them may be the shortcut's own episodes, which
  // the swap leaves where they were too, so their upper part stands for the grounded ones.
  double other_quantile = 0.75;
  size_t paraphrase_episodes = 16;  // episodes using a word that its paraphrase test reads
  size_t frames = 4;                // frames read per episode, evenly spaced (0: all)
  double min_median_gap = 2.0;      // nats: FROM is a shortcut word when its TO words' median gap reaches it
  double paraphrase_share = 0.35;   // of FROM's contrast gap, that a paraphrase's strength must reach
  int batch_size = 64;
};

// A FROM word tested against its TO words. For each TO, the gap is the other_quantile of log KL
// (SwapDivergence, per episode) over the other episodes sampled minus the median over the seeds
// using FROM; a shortcut word's seeds stay put under most TO words, so the median gap over them, not one
// TO's chance best, decides. `to`, the swap proposed, is the shortcut's own TO: of those whose gap
// reaches min_median_gap, the one with the lowest seed_log_kl (empty when none reaches it).
struct WordTest {
  std::string from, to;
  size_t seeds = 0, others = 0, tos = 0;
  double seed_log_kl = 0, other_log_kl = 0;  // under from=to
  double median_gap = 0;
  bool proposed = false;
  // The TO other than `to` with the largest gap, which moves FROM's grounded episodes most:
  // paraphrases are told from other words by it (`to` leaves the shortcut's episodes where they
  // were). Empty when FROM has one TO.
  std::string contrast;
  double contrast_gap = -INFINITY;
  double gap() const { return other_log_kl - seed_log_kl; }
};

// A word tested as FROM's paraphrase: over its sampled episodes, the other_quantile of log KL
// when it is swapped for FROM, for FROM's contrast and for the proposed TO. It fills their place
// (in no instruction with any). Its strength: how much less the swap to FROM moves the actions
// than the lesser of the other two, as a share of the contrast's gap; the upper quantile because
// some of its episodes may be the shortcut's, which no colour moves. The policy reads a paraphrase
// as FROM and not as TO (so red's own paraphrases, which read as TO, fail). Accepted, strongest
// first, when its strength reaches paraphrase_share and it is in no instruction with a word
// accepted before it and in the same context (min_context): paraphrases of one word fill one
// place, while a paraphrase template's verb or noun ("collect the azure cube" barely moves as
// "blue the azure cube") shares an instruction with them or appears among other words. An
// accepted paraphrase gets the proposed swap of the FROM with the most seeds behind it.
struct ParaphraseTest {
  std::string word, from, contrast, to;
  size_t episodes = 0;
  double log_kl_to_from = 0, log_kl_to_contrast = 0, log_kl_to_to = 0;
  double strength = 0;
  bool accepted = false;
};

struct SwapProposal {
  WordSwaps swaps;              // proposed swaps and their paraphrases'; may be empty
  std::vector<WordTest> words;  // every FROM word tested
  std::vector<ParaphraseTest> paraphrases;
  size_t tested = 0;  // swaps tried in all
};

// Tests the swaps of `seeds`' instruction words against the other episodes of `episodes` (the
// policy's datasets' episodes; seeds among them) and returns what passed, with the evidence.
// See WordTest and ParaphraseTest for what passes. Forward passes only (the model
// is in eval mode during the call and restored after). Throws Error on an unreadable image.
// Requires seeds within episodes, options' counts > 0 but frames. Thread safety: one call per
// policy at a time. The divergences are the policy's (TriagePolicy::DivergenceName): a
// checkpoint's action-token KL, a TorchScript policy's action L1; the evidence's log_kl fields hold
// their logs either way.
SwapProposal ProposeSwaps(TriagePolicy& policy, const store::Store& store, const std::vector<uint64_t>& episodes,
                          const std::vector<uint64_t>& seeds, const ProposalOptions& options);

}  // namespace vlaf::triage
