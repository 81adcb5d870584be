#include "triage/triage.h"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <memory>
#include <numeric>
#include <optional>
#include <set>

#include "index/embedding_file.h"
#include "index/index.h"
#include "policy/policy.h"
#include "policy/scoring.h"
#include "splits/request.h"
#include "splits/splits.h"
#include "triage/gradient_features.h"
#include "triage/influence_scores.h"
#include "triage/reseed.h"
#include "triage/rollout_seeds.h"
#include "triage/swap_proposal.h"
#include "triage/triage_policy.h"
#include "util/atomic_dir.h"
#include "util/error.h"
#include "util/file_writer.h"
#include "util/mpi_world.h"
#include "util/rank_statistics.h"

namespace vlaf::triage {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Copies `src` (dim floats) to `dst` L2-normalised.
void CopyNormalized(const float* src, int dim, float* dst) {
  double norm = 0;
  for (int j = 0; j < dim; ++j) norm += static_cast<double>(src[j]) * src[j];
  const double scale = norm > 0 ? 1.0 / std::sqrt(norm) : 0.0;
  for (int j = 0; j < dim; ++j) dst[j] = static_cast<float>(src[j] * scale);
}

// Episode rows of the index's three channels, each L2-normalised so that no channel dominates.
std::vector<float> EmbeddingRows(const fs::path& index_dir, const std::vector<uint64_t>& pool, int* dim) {
  std::vector<index::EmbeddingMatrix> channels;
  *dim = 0;
  for (const char* c : index::kChannels) {
    channels.emplace_back(index_dir / (std::string(c) + ".emb"));
    *dim += channels.back().dim();
  }
  std::vector<float> out(pool.size() * static_cast<size_t>(*dim));
  for (size_t i = 0; i < pool.size(); ++i) {
    float* row = out.data() + i * static_cast<size_t>(*dim);
    for (const auto& m : channels) {
      if (pool[i] >= m.rows()) Fail("{}: no {} embedding for episode {}", index_dir.string(), m.kind(), pool[i]);
      CopyNormalized(m.row(pool[i]), m.dim(), row);
      row += m.dim();
    }
  }
  return out;
}

// The selected rollouts' rows in the store's embedding space (index::EmbedAgainst), normalised
// as EmbeddingRows normalises the pool's, appended to *rows.
void AppendRolloutEmbeddings(const store::Store& store, const fs::path& index_dir, const RolloutSeeds& r, int dim,
                             std::vector<float>* rows) {
  spdlog::info("triage: embedding {} rollouts in the store's visual, instruction and trajectory space",
               r.selected.size());
  index::EmbedOptions eo;  // the dims the store was embedded with
  eo.visual_dim = index::EmbeddingMatrix(index_dir / "visual.emb").dim();
  eo.instruction_dim = index::EmbeddingMatrix(index_dir / "instruction.emb").dim();
  const index::ForeignEmbeddings f = index::EmbedAgainst(store, *r.store, eo);
  int total = 0;
  for (int d : f.dims) total += d;
  if (total != dim)
    Fail("{}: the rollouts embed in {} dims, the store's index in {}", r.store->dir().string(), total, dim);
  for (uint64_t e : r.selected) {
    std::vector<float> row(static_cast<size_t>(dim));
    float* out = row.data();
    for (size_t c = 0; c < f.channels.size(); ++c) {
      CopyNormalized(f.channels[c].data() + e * static_cast<size_t>(f.dims[c]), f.dims[c], out);
      out += f.dims[c];
    }
    rows->insert(rows->end(), row.begin(), row.end());
  }
}

// The ROC-AUC of the seeds' leave-one-out scores against the candidates' (1 without
// candidates): how far the features set the seeds apart, read before any label is known.
double SeedSeparation(const std::vector<double>& score, const std::vector<bool>& is_seed) {
  if (std::find(is_seed.begin(), is_seed.end(), false) == is_seed.end()) return 1.0;
  return RocAuc(score, is_seed);
}

// The rows scores are read from and the first pass's scores against the seeds. With
// layer_groups "best" and more than one group, every group is scored on its own and the one whose
// seeds stand out most from the candidates (SeedSeparation) gives the rows: no labels decide it.
// `settings` receives each group's separation and the choice. The rows are centred (TriageOptions::center).
struct ScoredRows {
  std::vector<float> rows;  // n x d
  size_t d = 0;
  std::vector<double> score;
};
ScoredRows Scores(const TriageOptions& o, std::vector<float>& rows, size_t n, int dim,
                  const std::vector<LayerGroup>& groups, const std::vector<size_t>& seed_rows,
                  const std::vector<bool>& is_seed, json* settings) {
  const Similarity similarity = SimilarityFromName(o.similarity);
  auto score = [&](std::vector<float>&& x, size_t d) {
    if (o.center) CenterRows(x.data(), n, static_cast<int>(d));
    std::vector<double> s = ScoreAgainstSeeds(x.data(), n, static_cast<int>(d), seed_rows, similarity);
    return ScoredRows{std::move(x), d, std::move(s)};
  };
  if (o.layer_groups == "joint" || groups.size() < 2) return score(std::move(rows), static_cast<size_t>(dim));
  ScoredRows best;
  double best_separation = -1;
  json report = json::array();
  for (const LayerGroup& g : groups) {
    ScoredRows s = score(Columns(rows.data(), n, static_cast<size_t>(dim), g.begin, g.end), g.end - g.begin);
    const double separation = SeedSeparation(s.score, is_seed);
    report.push_back({{"layers", g.pattern}, {"features", g.end - g.begin}, {"auc", separation}});
    spdlog::info("triage: layers {}: the seeds' ROC-AUC against the candidates {:.3f}", g.pattern, separation);
    if (separation > best_separation) {
      best_separation = separation;
      best = std::move(s);
      (*settings)["group"] = g.pattern;
    }
  }
  (*settings)["groups"] = report;
  return best;
}

// The join rule's threshold on the scores of the current members and of the other rows (z's
// under the random-set rules).
double Threshold(const TriageOptions& o, const std::vector<double>& members, const std::vector<double>& others) {
  if (o.rule == "random_sets") return FdrThreshold(others, o.fdr);
  if (o.rule == "quantile") return Quantile(members, o.quantile);
  if (o.rule == "seed_normal") return SeedNormalThreshold(members, o.spread);
  return MixtureThreshold(members, others, o.posterior);
}

// The join rule in words, for the refinement a splits report shows.
std::string JoinRuleDescription(const TriageOptions& o) {
  if (o.rule == "quantile") {
    return fmt::format("a candidate joins when its score reaches the {} quantile of the seeds' leave-one-out scores",
                       o.quantile);
  }
  if (o.rule == "random_sets") {
    return fmt::format(
        "a candidate joins when it is more similar to the seeds than to random sets of as many "
        "episodes, at false-discovery rate {} (Benjamini-Hochberg; scores are z's)",
        o.fdr);
  }
  if (o.rule == "seed_normal") {
    return fmt::format(
        "a candidate joins when its score is at least the seeds' mean less {} of their standard "
        "deviations",
        o.spread);
  }
  if (o.rule == "random_sets_mixture") {
    return "each episode's similarity to the seeds as a z against random sets of as many episodes; a candidate "
           "joins when the mixture fit of those z's (two Gaussians, the seeds in one) makes it more likely a seed "
           "than not";
  }
  return "a candidate joins when a two-Gaussian fit of all the scores (the seeds in one component) makes it more "
         "likely a seed than not";
}

// The join rule with re-seeding and the budget, in words.
std::string RuleDescription(const TriageOptions& o) {
  std::string rule = JoinRuleDescription(o);
  if (o.rounds > 0 && o.method != "counterfactual") {
    rule += fmt::format(
        "; the slice then re-scored as the seed set until it stops changing (at most {} rounds{})", o.rounds,
        o.max_round_growth > 0 ? fmt::format(", {}x the first pass", o.max_round_growth) : std::string());
  }
  if (o.budget > 0) rule += fmt::format(", at most {}, best first", o.budget);
  return rule;
}

// The settings every report records: the method and its join rule's parameters.
json RuleSettings(const TriageOptions& o) {
  json settings = {{"method", o.method},
                   {"similarity", o.similarity},
                   {"rule", o.rule},
                   {"budget", o.budget},
                   {"center", o.center},
                   {"rounds", o.rounds},
                   {"max_round_growth", o.max_round_growth}};
  if (o.rule == "quantile") settings["quantile"] = o.quantile;
  if (o.rule == "seed_normal") settings["spread"] = o.spread;
  if (o.rule == "mixture" || o.rule == "random_sets_mixture") settings["posterior"] = o.posterior;
  if (o.rule == "random_sets") settings["fdr"] = o.fdr;
  return settings;
}

// The pool rows (row_of) of the request's forget episodes, ascending. Throws Error naming the
// episode when one is not in the policy's datasets or, with swaps, its instruction has none.
std::vector<size_t> ForgetSeedRows(const TriageOptions& o, const TriagePolicy& policy, const store::Store& store,
                                   const std::set<uint32_t>& datasets, const WordSwaps& swaps,
                                   const std::vector<uint64_t>& forget, const std::map<uint64_t, size_t>& row_of) {
  std::vector<size_t> rows;
  for (uint64_t e : forget) {
    auto it = row_of.find(e);
    if (it == row_of.end() && !swaps.empty() && datasets.count(store.episode(e).dataset)) {
      Fail("{}: forget episode {}'s instruction \"{}\" has none of the {} swapped words {} within {}",
           o.splits.string(), e, store.str(store.episode(e).instruction), o.propose_swaps ? "proposed" : "stated",
           json(swaps).dump(), policy.InstructionWindow());
    }
    if (it == row_of.end()) Fail("{}: forget episode {} is not in a dataset the policy knows", o.splits.string(), e);
    rows.push_back(it->second);
  }
  std::sort(rows.begin(), rows.end());
  return rows;
}

// triage.json's per-episode rows of the pool.
json EpisodeRows(const std::vector<uint64_t>& pool, const std::vector<double>& score, const std::vector<size_t>& rank,
                 const std::vector<bool>& is_seed, const std::vector<uint64_t>& added,
                 const std::vector<uint64_t>& flagged, const std::vector<double>& performance) {
  json episodes = json::array();
  const std::set<uint64_t> added_set(added.begin(), added.end()), flagged_set(flagged.begin(), flagged.end());
  for (size_t i = 0; i < pool.size(); ++i) {
    episodes.push_back({{"episode", pool[i]},
                        {"score", score[i]},
                        {"rank", rank[i]},
                        {"seed", is_seed[i]},
                        {"added", added_set.count(pool[i]) > 0},
                        {"flagged", flagged_set.count(pool[i]) > 0}});
    if (!performance.empty()) episodes.back()["performance"] = performance[i];
  }
  return episodes;
}

// The first pass re-seeded to a fixed point (triage/reseed.h); the report's "reseed" entry. A
// fixed point the guard would hold back for its share of the policy's `known` episodes is drift,
// and the first pass stands; growth over the first pass is bounded only when asked
// (max_round_growth > 0): on a fresh store a correct fixed point of 413 was 1.38x its first pass.
ReseedResult Refine(const TriageOptions& o, const ScoredRows& first, size_t n, const std::vector<size_t>& seed_rows,
                    size_t known, size_t rollout_rows, json* reseed) {
  const ThresholdRule rule = [&](const std::vector<double>& members, const std::vector<double>& others) {
    return Threshold(o, members, others);
  };
  const Similarity similarity = SimilarityFromName(o.similarity);
  std::unique_ptr<RandomSetNull> null;
  if (o.rule == "random_sets" || o.rule == "random_sets_mixture") {
    null =
        std::make_unique<RandomSetNull>(RandomSetNullOf(first.rows.data(), n, static_cast<int>(first.d), similarity));
  }
  const size_t max_members = static_cast<size_t>(o.max_share * static_cast<double>(known)) + rollout_rows;
  ReseedResult r = Reseed(first.rows.data(), n, static_cast<int>(first.d), seed_rows, similarity, rule, o.rounds,
                          o.max_round_growth, max_members, null.get());
  if (r.accepted && r.sizes.size() > 1) {
    spdlog::info("triage: re-seeded to a fixed point of {} episodes (slice sizes {})", r.members.size(),
                 fmt::join(r.sizes, ", "));
  } else if (!r.why.empty()) {
    spdlog::info("triage: the first pass stands: {}", r.why);
  }
  *reseed = {{"sizes", r.sizes}, {"converged", r.converged}, {"accepted", r.accepted}, {"why", r.why}};
  return r;
}

// The counterfactual method's scores, the policy's (TriagePolicy::ShortcutScores): highest where
// the swaps leave the episode as well explained as its own instruction does.
std::vector<double> CounterfactualScores(const TriageOptions& o, const WordSwaps& swaps, TriagePolicy& policy,
                                         const store::Store& store, const std::vector<uint64_t>& pool, json* settings) {
  spdlog::info(
      "triage: {} episodes' instructions hold a swapped word the policy reads; each scored under both "
      "instructions",
      pool.size());
  std::vector<double> score = policy.ShortcutScores(store, pool, swaps, o.gradients.batch_size);
  (*settings)["swaps"] = swaps;
  (*settings)["score"] = policy.ShortcutScoreName();
  return score;
}

// The counterfactual method's swaps proposed from the seeds (`forget`, those of `known`, the
// episodes of the policy's datasets), with the evidence for *evidence (the report's
// settings.proposal). Throws Error when none passes, naming the best swap tried: a slice whose
// seeds share no shortcut word is not this method's.
WordSwaps ProposedSwaps(const TriageOptions& o, TriagePolicy& policy, const store::Store& store,
                        const std::vector<uint64_t>& known, const std::vector<uint64_t>& forget, json* evidence) {
  const std::set<uint64_t> in_known(known.begin(), known.end());
  std::vector<uint64_t> seeds;
  for (uint64_t e : forget) {
    if (in_known.count(e)) seeds.push_back(e);
  }
  std::sort(seeds.begin(), seeds.end());
  ProposalOptions po;
  po.batch_size = o.gradients.batch_size;
  spdlog::info("triage: proposing word swaps from the {} seeds' instructions", seeds.size());
  const SwapProposal p = ProposeSwaps(policy, store, known, seeds, po);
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
  *evidence = {{"min_seeds", po.min_seeds},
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
  if (p.swaps.empty()) {
    const auto top = std::max_element(p.words.begin(), p.words.end(),
                                      [](const WordTest& a, const WordTest& b) { return a.median_gap < b.median_gap; });
    Fail(
        "{}: no word the seeds' instructions share acts as a shortcut for the policy ({} swaps tested; the best, "
        "\"{}\", moves the seeds' actions a median {:.2f} nats less than its other episodes', below {})",
        o.splits.string(), p.tested, top == p.words.end() ? "none" : top->from,
        top == p.words.end() ? 0.0 : top->median_gap, po.min_median_gap);
  }
  spdlog::info("triage: proposed swaps {}", json(p.swaps).dump());
  return p.swaps;
}

// Splits the rows GradientRows made for the pool and every recorded rollout: returns each pool
// episode's performance influence (empty when some rollout has no outcome) and leaves in
// `features` the pool's rows followed by the selected rollouts' only, the seeds.
std::vector<double> RolloutRows(const RolloutSeeds& r, size_t pool, FeatureRows* features, json* settings) {
  const size_t d = static_cast<size_t>(features->dim);
  std::vector<double> performance;
  if (!r.returns.empty()) {
    std::vector<size_t> rows(r.rollouts.size());
    for (size_t j = 0; j < rows.size(); ++j) rows[j] = pool + j;
    performance = PerformanceInfluence(features->rows.data(), pool, features->dim, rows, r.returns);
    const auto count = [&](double v) { return std::count(r.returns.begin(), r.returns.end(), v); };
    (*settings)["performance"] = {{"rollouts", r.rollouts.size()},
                                  {"return_minus_one", count(-1.0)},
                                  {"return_zero", count(0.0)},
                                  {"return_one", count(1.0)}};
    if (performance.size() == pool &&
        std::all_of(r.returns.begin(), r.returns.end(), [&](double v) { return v == r.returns[0]; })) {
      spdlog::warn("triage: every rollout has the same return; the performance influence is 0 throughout");
    }
  }
  std::vector<float> kept(features->rows.begin(), features->rows.begin() + static_cast<std::ptrdiff_t>(pool * d));
  for (uint64_t e : r.selected) {
    const float* row = features->rows.data() + (pool + e) * d;
    kept.insert(kept.end(), row, row + d);
  }
  features->rows = std::move(kept);
  return performance;
}

// One pass of the join rule over scores that do not depend on the seeds (re-seeding would
// change nothing but the rule's fit): the report's "reseed" entry says so.
ReseedResult OnePass(const TriageOptions& o, const std::vector<double>& score, const std::vector<bool>& is_seed,
                     json* reseed) {
  std::vector<double> members, others;
  for (size_t i = 0; i < score.size(); ++i) (is_seed[i] ? members : others).push_back(score[i]);
  ReseedResult r;
  r.score = score;
  r.threshold = others.empty() ? -INFINITY : Threshold(o, members, others);
  for (size_t i = 0; i < score.size(); ++i) {
    if (is_seed[i] || score[i] >= r.threshold) r.members.push_back(i);
  }
  r.sizes = {r.members.size()};
  r.why = "the scores do not depend on the seeds: one pass";
  *reseed = {{"sizes", r.sizes}, {"converged", r.converged}, {"accepted", r.accepted}, {"why", r.why}};
  return r;
}

// The over-expansion guard's verdict on a refinement: {"growth", "max_growth", "share", "max_share", "auc", "min_auc",
// "reasons": [...], "held": bool}. Held unless it passes or the user accepted the expansion.
json Guard(const TriageOptions& o, size_t seeds, size_t refined_forget, size_t pool, bool rollout_seeds,
           const std::vector<double>& seed_scores, const std::vector<double>& pool_scores) {
  const double growth = static_cast<double>(refined_forget) / static_cast<double>(seeds);
  const double share = static_cast<double>(refined_forget) / static_cast<double>(pool);
  std::vector<double> all = seed_scores;
  all.insert(all.end(), pool_scores.begin(), pool_scores.end());
  std::vector<bool> is_seed(all.size(), false);
  std::fill(is_seed.begin(), is_seed.begin() + static_cast<std::ptrdiff_t>(seed_scores.size()), true);
  const double auc = SeedSeparation(all, is_seed);
  std::vector<std::string> reasons;
  if (share > o.max_share) {
    reasons.push_back(fmt::format("the forget slice takes {:.3f} of the policy's {} episodes (more than max_share {})",
                                  share, pool, o.max_share));
  }
  // Over a handful of rollouts, growth says nothing.
  if (!rollout_seeds && o.max_growth > 0 && growth > o.max_growth) {
    reasons.push_back(fmt::format("the forget slice grows {:.2f}x over its {} seeds (more than max_growth {})", growth,
                                  seeds, o.max_growth));
  }
  if (auc < o.min_auc) {
    reasons.push_back(
        fmt::format("the scores do not separate the seeds from the candidates (ROC-AUC {:.3f} < "
                    "min_auc {})",
                    auc, o.min_auc));
  }
  for (const std::string& r : reasons) spdlog::warn("triage: {}", r);
  const bool held = !reasons.empty() && !o.accept_expansion;
  if (held) spdlog::warn("triage: the refined splits are held back from unlearning (--accept-expansion to use them)");
  return {{"growth", growth},   {"max_growth", o.max_growth},
          {"share", share},     {"max_share", o.max_share},
          {"auc", auc},         {"min_auc", o.min_auc},
          {"reasons", reasons}, {"accepted", !reasons.empty() && o.accept_expansion},
          {"held", held}};
}

}  // namespace

TriageOptions WithMethodDefaults(const TriageOptions& options) {
  TriageOptions o = options;
  const bool similarity = o.method == "gradient" || o.method == "representation" || o.method == "embedding";
  const bool module = vlaf::policy::IsTorchScriptModel(o.model);
  if (o.rule.empty()) {
    o.rule = o.method == "counterfactual"       ? (module ? "seed_normal" : "mixture")
             : module && o.method == "gradient" ? "random_sets_mixture"
             : similarity                       ? "random_sets"
                                                : "";
  }
  if (!o.damping) o.damping = o.method == "representation" || module ? 0.0 : 0.3;
  return o;
}

void CheckTriageOptions(const TriageOptions& options) {
  const TriageOptions o = WithMethodDefaults(options);
  if (o.method != "gradient" && o.method != "representation" && o.method != "embedding" &&
      o.method != "counterfactual") {
    Fail("triage: unknown method \"{}\" (gradient, representation, embedding, counterfactual)", o.method);
  }
  const int given = static_cast<int>(!o.swaps.empty()) + static_cast<int>(o.propose_swaps);
  if ((o.method == "counterfactual") != (given > 0) || given > 1) {
    Fail(
        "triage: word swaps go with the counterfactual method, which needs them stated or proposed, not both "
        "(method {}, {} swaps, propose_swaps {})",
        o.method, o.swaps.size(), o.propose_swaps);
  }
  if (o.method == "counterfactual" && (o.rule == "random_sets" || o.rule == "random_sets_mixture")) {
    Fail(
        "triage: the counterfactual method's scores are not similarities to the seeds, so rule {} has no "
        "null to test against (use mixture, quantile or seed_normal)",
        o.rule);
  }
  if (!o.rollouts.empty() && o.propose_swaps) {
    Fail(
        "triage: from rollouts, swaps are stated (--swap), not proposed: the proposal reads seeds of the triaged "
        "store");
  }
  if (o.rollouts.empty() && !o.selection.empty()) {
    Fail("triage: a rollout selection ({}) needs rollouts to select from", o.selection.Describe());
  }
  if (!o.rollouts.empty()) CheckRolloutSelection(o.selection);
  if (!(o.max_share > 0 && o.max_share <= 1)) Fail("triage: max_share must be in (0, 1], got {}", o.max_share);
  if (o.gradients.target != "demonstration" && o.gradients.target != "predicted") {
    Fail("triage: target must be predicted or demonstration, not \"{}\"", o.gradients.target);
  }
  if (o.rule != "mixture" && o.rule != "quantile" && o.rule != "random_sets" && o.rule != "random_sets_mixture" &&
      o.rule != "seed_normal") {
    Fail("triage: unknown rule \"{}\" (mixture, quantile, random_sets, random_sets_mixture, seed_normal)", o.rule);
  }
  if (!(o.spread >= 0)) Fail("triage: spread must be 0 or more, got {}", o.spread);
  if (o.layer_groups != "best" && o.layer_groups != "joint") {
    Fail("triage: unknown layer_groups \"{}\" (best, joint)", o.layer_groups);
  }
  if (!(*o.damping >= 0)) Fail("triage: damping must be 0 or more, got {}", *o.damping);
  if ((o.max_growth != 0 && o.max_growth < 1) || !(o.min_auc >= 0 && o.min_auc <= 1)) {
    Fail("triage: max_growth must be 0 (no bound) or at least 1 and min_auc in [0, 1] (got {} and {})", o.max_growth,
         o.min_auc);
  }
  if (!(o.posterior >= 0.5 && o.posterior < 1)) Fail("triage: posterior must be in [0.5, 1), got {}", o.posterior);
  if (!(o.fdr > 0 && o.fdr < 1)) Fail("triage: fdr must be in (0, 1), got {}", o.fdr);
  if (o.rounds < 0 || (o.max_round_growth != 0 && o.max_round_growth < 1)) {
    Fail("triage: rounds must be 0 or more and max_round_growth 0 (no bound) or at least 1 (got {} and {})", o.rounds,
         o.max_round_growth);
  }
}

json RunTriage(const TriageOptions& options) {
  CheckTriageOptions(options);
  const TriageOptions o = WithMethodDefaults(options);
  const auto start = std::chrono::steady_clock::now();
  const splits::SplitsDir sdir = splits::SplitsDir::Open(o.splits);
  auto store = sdir.OpenStore(o.store);
  const fs::path index_dir = index::IndexDirFor(store->dir());
  index::CheckIndexes(*store, index_dir);
  splits::Request request = splits::LoadRequest(o.request);
  const std::string recorded = sdir.request_name();
  if (recorded != request.name) {
    Fail("{}: the splits were made from request \"{}\", not \"{}\"", o.request.string(), recorded, request.name);
  }
  std::unique_ptr<TriagePolicy> policy = LoadTriagePolicy(o.model, o.adapter);
  const std::set<uint32_t> datasets = policy->Datasets(*store);
  std::optional<RolloutSeeds> rollouts;
  if (!o.rollouts.empty()) {
    rollouts = LoadRolloutSeeds(o.rollouts, o.selection, vlaf::policy::ModelHash(o.model, o.adapter), *store);
    spdlog::info("triage: {} of {} rollouts are the seeds ({})", rollouts->selected.size(), rollouts->rollouts.size(),
                 o.selection.Describe());
  }

  // The pool: every episode of the policy's datasets; the seeds: the forget episodes.
  // The counterfactual method's candidates are the episodes whose instruction, as the policy
  // reads it, its swaps change.
  std::vector<uint64_t> known, forget;
  for (uint64_t e = 0; e < store->num_episodes(); ++e) {
    if (datasets.count(store->episode(e).dataset)) known.push_back(e);
  }
  for (splits::Split s : {splits::kTrain, splits::kVal, splits::kTest}) {
    if (rollouts) break;  // the rollouts are the seeds; the request's slice gives way
    for (uint64_t e : sdir.Ids(s, splits::kForget)) forget.push_back(e);
  }
  json proposal;
  const WordSwaps swaps = o.propose_swaps ? ProposedSwaps(o, *policy, *store, known, forget, &proposal) : o.swaps;
  auto swapped = [&](uint64_t e) {
    return policy->SwapIsVisible(std::string(store->str(store->episode(e).instruction)), swaps);
  };
  std::vector<uint64_t> pool;
  for (uint64_t e : known) {
    if (swaps.empty() || swapped(e)) pool.push_back(e);
  }
  std::map<uint64_t, size_t> row_of;
  for (size_t i = 0; i < pool.size(); ++i) row_of[pool[i]] = i;
  std::vector<size_t> seed_rows = ForgetSeedRows(o, *policy, *store, datasets, swaps, forget, row_of);
  if (rollouts) {
    for (size_t k = 0; k < rollouts->selected.size(); ++k) seed_rows.push_back(pool.size() + k);
  }
  if (seed_rows.size() < 2) Fail("{}: triage needs at least two forget episodes as seeds", o.splits.string());
  const size_t n_rows = pool.size() + (rollouts ? rollouts->selected.size() : 0);

  // Feature rows, then scores against the seeds. Under mpirun the ranks share the gradient work;
  // rank 0 owns OUT and does the rest.
  World& world = World::Get();
  if (world.size() > 1) vlaf::policy::SetTorchThreads(world.ThreadsPerRank());
  std::unique_ptr<AtomicDir> out;
  std::string out_dir;
  world.RunOnAllRanks("triage " + o.out.string(), [&] {
    if (!world.is_root()) return;
    out = std::make_unique<AtomicDir>(o.out);
    out_dir = out->path().string();
  });
  out_dir = world.Broadcast(out_dir);
  FeatureRows features;
  json settings = RuleSettings(o);
  std::vector<double> performance;
  if (o.method == "gradient" || o.method == "representation") {
    ExtraEpisodes extra;
    if (rollouts) {
      extra.store = rollouts->store.get();
      for (const sim::RecordedRollout& r : rollouts->rollouts) extra.episodes.push_back(r.episode);
    }
    features =
        policy->GradientRows(o, *store, sdir, pool, row_of, extra, fs::path(out_dir) / "gradients.emb", &settings);
    if (rollouts) performance = RolloutRows(*rollouts, pool.size(), &features, &settings);
  } else if (o.method == "embedding") {
    features.rows = EmbeddingRows(index_dir, pool, &features.dim);
    if (rollouts) AppendRolloutEmbeddings(*store, index_dir, *rollouts, features.dim, &features.rows);
    settings["channels"] = index::kChannels;
  }
  if (!world.is_root()) return nullptr;
  settings["features"] = features.dim;
  std::vector<bool> is_seed(n_rows, false);
  for (size_t s : seed_rows) is_seed[s] = true;
  json reseed;
  ScoredRows first;
  ReseedResult refinement;
  if (o.method == "counterfactual") {
    first.score = CounterfactualScores(o, swaps, *policy, *store, pool, &settings);
    if (rollouts) {
      for (double v : policy->ShortcutScores(*rollouts->store, rollouts->selected, swaps, o.gradients.batch_size)) {
        first.score.push_back(v);
      }
    }
    if (!proposal.is_null()) settings["proposal"] = proposal;
    refinement = OnePass(o, first.score, is_seed, &reseed);
  } else {
    first = Scores(o, features.rows, n_rows, features.dim, features.groups, seed_rows, is_seed, &settings);
    features = {};
    refinement = Refine(o, first, n_rows, seed_rows, known.size(), rollouts ? seed_rows.size() : 0, &reseed);
  }
  const std::vector<double>& score = refinement.score;
  const double threshold = refinement.threshold;

  // What joins and what is flagged. The guard reads the first pass: how well the user's seeds
  // alone set themselves apart.
  std::vector<double> seed_scores, pool_scores, first_seed_scores, first_pool_scores;
  for (size_t i = 0; i < n_rows; ++i) {
    (is_seed[i] ? seed_scores : pool_scores).push_back(score[i]);
    (is_seed[i] ? first_seed_scores : first_pool_scores).push_back(first.score[i]);
  }
  const double pool_median = pool_scores.empty() ? -INFINITY : Quantile(pool_scores, 0.5);
  std::vector<size_t> order(n_rows);
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return score[a] > score[b]; });
  std::vector<size_t> rank(n_rows);
  for (size_t r = 0; r < order.size(); ++r) rank[order[r]] = r + 1;
  std::vector<uint64_t> added, flagged, flagged_rollouts;
  for (size_t i : order) {
    if (!is_seed[i] && score[i] >= threshold && (o.budget == 0 || added.size() < o.budget)) added.push_back(pool[i]);
  }
  for (size_t s : seed_rows) {
    if (score[s] >= pool_median) continue;
    if (s < pool.size())
      flagged.push_back(pool[s]);
    else
      flagged_rollouts.push_back(rollouts->selected[s - pool.size()]);
  }

  // The refined slice: the request again, with the additions as flagged episodes, held back
  // when the guard says so.
  std::set<uint64_t> seeds(request.seeds.begin(), request.seeds.end());
  if (rollouts) {
    seeds.clear();
    request.select.reset();
    request.description = fmt::format("the demonstrations behind rollouts of {} ({}), by vlaf triage",
                                      o.rollouts.string(), o.selection.Describe());
  }
  seeds.insert(added.begin(), added.end());
  request.seeds.assign(seeds.begin(), seeds.end());
  // From rollouts nothing may join (a failure no demonstration taught): the report says so and no
  // refined splits are written. The refined splits keep the input's train / val / test, so the
  // policy triaged (trained on its train split) is still tested only on episodes it was not
  // trained on.
  const bool found = !rollouts || !seeds.empty();
  if (!found)
    spdlog::warn("triage: no candidate joins the rollouts' slice (threshold {:.4g}): no refined splits", threshold);
  splits::MakeOptions keep;
  keep.partition = sdir.Partition(*store);
  keep.partition_from = sdir.dir().string();
  splits::Splits refined = found ? splits::MakeSplits(*store, request, keep) : splits::Splits{};
  const size_t refined_forget =
      static_cast<size_t>(std::count(refined.role.begin(), refined.role.end(), splits::kForget));
  // The share is of every episode the policy knows, not of the counterfactual method's narrower pool.
  const json guard = Guard(o, seed_rows.size(), refined_forget, known.size(), rollouts.has_value(), first_seed_scores,
                           first_pool_scores);
  if (guard["held"].get<bool>())
    refined.held = fmt::format("vlaf triage: {}", fmt::join(guard["reasons"].get<std::vector<std::string>>(), "; "));
  auto scored = [&](const std::vector<uint64_t>& episodes) {
    json a = json::array();
    for (uint64_t e : episodes) {
      const size_t i = row_of.at(e);
      a.push_back({{"episode", e}, {"score", score[i]}, {"rank", rank[i]}});
    }
    return a;
  };
  refined.refinement = {{"by", "vlaf triage"},
                        {"method", o.method},
                        {"settings", settings},
                        {"rule", RuleDescription(o)},
                        {"threshold", threshold},
                        {"pool_median", pool_median},
                        {"added", scored(added)},
                        {"flagged", scored(flagged)},
                        {"flagged_rollouts", flagged_rollouts},
                        {"guard", guard},
                        {"reseed", reseed},
                        {"scores", {{"seeds", seed_scores}, {"candidates", pool_scores}}}};
  if (found) splits::WriteSplits(*store, request, refined, out->path() / "splits");

  const json episodes = EpisodeRows(pool, score, rank, is_seed, added, flagged, performance);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  json report = {{"request", request.name},
                 {"settings", settings},
                 {"seeds", seed_rows.size()},
                 {"candidates", n_rows - seed_rows.size()},
                 {"threshold", threshold},
                 {"pool_median", pool_median},
                 {"added", added},
                 {"flagged", flagged},
                 {"refined_forget", refined_forget},
                 {"refined_splits", found},
                 {"guard", guard},
                 {"reseed", reseed},
                 {"seconds", seconds},
                 {"episodes", episodes}};
  if (rollouts) {
    json seeds_scored = json::array();
    for (size_t k = 0; k < rollouts->selected.size(); ++k) {
      seeds_scored.push_back(
          {{"rollout", rollouts->selected[k]}, {"score", score[pool.size() + k]}, {"rank", rank[pool.size() + k]}});
    }
    report["rollouts"] = {{"dir", o.rollouts.string()},
                          {"selection", o.selection.Describe()},
                          {"recorded", rollouts->rollouts.size()},
                          {"seeds", seeds_scored},
                          {"flagged", flagged_rollouts}};
  }
  WriteFileAtomic(out->path() / "triage.json", report.dump(1) + "\n");
  out->Commit();
  return report;
}

}  // namespace vlaf::triage
