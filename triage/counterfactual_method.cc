// The counterfactual method: no features; each episode scores by how well the swapped
// instruction explains it against its own (TriagePolicy::ShortcutScores: for a checkpoint how
// little its action tokens' distribution moves, triage/swap_divergence.h; for a module its loss
// gain), the candidates being the episodes whose instruction a swap changes. It tests a stated
// shortcut ("blue" -> "red"), or one proposed from the seeds (triage/swap_proposal.h): the seeds
// confirm it (the guard reads their separation) and set the threshold. The scores do not depend
// on the seed set, so there is one pass and no re-seeding.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <set>

#include "triage/scoring_method.h"
#include "triage/swap_proposal.h"
#include "util/error.h"

namespace vlaf::triage {

using nlohmann::json;

namespace {

// The proposal's evidence, the report's settings.proposal.
json ProposalEvidence(const ProposalOptions& po, const SwapProposal& p) {
  json words = json::array(), paraphrases = json::array();
  for (const WordTest& t : p.words) {
    words.push_back({{"from", t.from},
                     {"to", t.to},
                     {"seeds", t.seeds},
                     {"others", t.others},
                     {"tos", t.tos},
                     {"seed_log_kl", t.seed_log_kl},
                     {"other_log_kl", t.other_log_kl},
                     {"gap", t.gap()},
                     {"median_gap", t.median_gap},
                     {"proposed", t.proposed},
                     {"contrast", t.contrast},
                     {"contrast_gap", t.contrast_gap}});
  }
  for (const ParaphraseTest& t : p.paraphrases) {
    paraphrases.push_back({{"word", t.word},
                           {"from", t.from},
                           {"contrast", t.contrast},
                           {"to", t.to},
                           {"episodes", t.episodes},
                           {"log_kl_to_from", t.log_kl_to_from},
                           {"log_kl_to_contrast", t.log_kl_to_contrast},
                           {"log_kl_to_to", t.log_kl_to_to},
                           {"strength", t.strength},
                           {"accepted", t.accepted}});
  }
  return {{"min_seeds", po.min_seeds},
          {"min_tos", po.min_tos},
          {"min_uses", po.min_uses},
          {"min_context", po.min_context},
          {"max_to", po.max_to},
          {"others", po.others},
          {"other_quantile", po.other_quantile},
          {"paraphrase_episodes", po.paraphrase_episodes},
          {"frames", po.frames},
          {"min_median_gap", po.min_median_gap},
          {"paraphrase_share", po.paraphrase_share},
          {"tested", p.tested},
          {"words", words},
          {"paraphrases", paraphrases}};
}

// The swaps proposed from the seeds (`forget`, those of `known`, the episodes of the policy's
// datasets), with the evidence for *evidence. Seeded by rollouts, the proposal reads the scenes
// they ran on instead: each selected rollout's source episode, whose instruction it was given;
// the policy's reading of a word is tested on those episodes' frames as on any seed's. Throws
// Error when none passes, naming the best swap tried: a slice whose seeds share no shortcut word
// is not this method's.
WordSwaps ProposedSwaps(const ScoringInputs& in, const std::vector<uint64_t>& known,
                        const std::vector<uint64_t>& forget, json* evidence) {
  const std::set<uint64_t> in_known(known.begin(), known.end());
  std::set<uint64_t> from = {forget.begin(), forget.end()};
  if (in.rollouts) {
    for (uint64_t r : in.rollouts->selected) from.insert(in.rollouts->rollouts.at(r).source_episode);
  }
  std::vector<uint64_t> seeds;
  for (uint64_t e : from) {
    if (in_known.count(e)) seeds.push_back(e);
  }
  ProposalOptions po;
  po.batch_size = in.options.gradients.batch_size;
  const std::string whose =
      in.rollouts ? fmt::format("{} rollouts' source episodes'", seeds.size()) : fmt::format("{} seeds'", seeds.size());
  spdlog::info("triage: proposing word swaps from the {} instructions", whose);
  const SwapProposal p = ProposeSwaps(in.policy, in.store, known, seeds, po);
  *evidence = ProposalEvidence(po, p);
  if (p.swaps.empty()) {
    const auto top = std::max_element(p.words.begin(), p.words.end(),
                                      [](const WordTest& a, const WordTest& b) { return a.median_gap < b.median_gap; });
    Fail(
        "{}: no word the {} instructions share acts as a shortcut for the policy ({} swaps tested; the best, "
        "\"{}\", moves the seeds' actions a median {:.2f} nats less than its other episodes', below {})",
        in.options.splits.string(), whose, p.tested, top == p.words.end() ? "none" : top->from,
        top == p.words.end() ? 0.0 : top->median_gap, po.min_median_gap);
  }
  spdlog::info("triage: proposed swaps {}", json(p.swaps).dump());
  return p.swaps;
}

class CounterfactualMethod : public ScoringMethod {
 public:
  Method method() const override { return Method::kCounterfactual; }

  // Its scores are not similarities, so they have no random-set null; a TorchScript policy's
  // scores have a long tail of episodes the swap moves a lot, far from the mixture's second
  // Gaussian, and a fit of the seeds alone holds (docs/byo-policy.md).
  JoinRule DefaultRule(bool module) const override { return module ? JoinRule::kSeedNormal : JoinRule::kMixture; }
  bool ScoresSimilarities() const override { return false; }
  bool TakesSwaps() const override { return true; }

  void Check(const TriageOptions& o) const override {
    if (UsesRandomSetNull(*o.join.rule)) {
      Fail(
          "triage: the counterfactual method's scores are not similarities to the seeds, so rule {} has no "
          "null to test against (use mixture, quantile or seed_normal)",
          NameOf(*o.join.rule));
    }
  }

  // The episodes whose instruction, as the policy reads it, the swaps change; a seed whose
  // instruction they do not change is an error.
  std::vector<uint64_t> Pool(const ScoringInputs& in, const std::vector<uint64_t>& known,
                             const std::vector<uint64_t>& forget, json* settings) override {
    json proposal;
    swaps_ = in.options.propose_swaps ? ProposedSwaps(in, known, forget, &proposal) : in.options.swaps;
    if (!proposal.is_null()) (*settings)["proposal"] = proposal;
    auto swapped = [&](uint64_t e) {
      return in.policy.SwapIsVisible(std::string(in.store.str(in.store.episode(e).instruction)), swaps_);
    };
    std::vector<uint64_t> pool;
    for (uint64_t e : known) {
      if (swapped(e)) pool.push_back(e);
    }
    const std::set<uint64_t> in_known(known.begin(), known.end());
    for (uint64_t e : forget) {
      if (in_known.count(e) && !swapped(e)) {
        Fail("{}: forget episode {}'s instruction \"{}\" has none of the {} swapped words {} within {}",
             in.options.splits.string(), e, in.store.str(in.store.episode(e).instruction),
             in.options.propose_swaps ? "proposed" : "stated", json(swaps_).dump(), in.policy.InstructionWindow());
      }
    }
    return pool;
  }

  FirstPass Score(const ScoringInputs& in, const ScoringRows& rows, MethodFeatures&&, json* settings) override {
    spdlog::info(
        "triage: {} episodes' instructions hold a swapped word the policy reads; each scored under both "
        "instructions",
        rows.pool.size());
    const int batch = in.options.gradients.batch_size;
    FirstPass first;
    first.score = in.policy.ShortcutScores(in.store, rows.pool, swaps_, batch);
    if (in.rollouts) {
      for (double v : in.policy.ShortcutScores(*in.rollouts->store, in.rollouts->selected, swaps_, batch)) {
        first.score.push_back(v);
      }
    }
    (*settings)["swaps"] = swaps_;
    (*settings)["score"] = in.policy.ShortcutScoreName();
    return first;
  }

 private:
  WordSwaps swaps_;  // stated or proposed, set by Pool
};

}  // namespace

std::unique_ptr<ScoringMethod> NewCounterfactualMethod() { return std::make_unique<CounterfactualMethod>(); }

}  // namespace vlaf::triage
