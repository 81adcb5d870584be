// The project's own checkpoint behind TriagePolicy: gradient features of its Linear layers
// (triage/gradient_features.h), shared across mpirun ranks, and swap divergences as the KL of its
// action tokens' distributions (triage/swap_divergence.h).
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <numeric>

#include "index/embedding_file.h"
#include "policy/checkpoint.h"
#include "policy/policy.h"
#include "policy/scoring.h"
#include "triage/gradient_features.h"
#include "triage/influence_scores.h"
#include "triage/swap_divergence.h"
#include "triage/triage.h"
#include "triage/triage_policy.h"
#include "util/error.h"
#include "util/mpi_world.h"

namespace vlaf::triage {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// The groups of `patterns` in the column order of `f` (built on SelectLinearLayers(patterns)).
std::vector<LayerGroup> LayerGroups(policy::VlaModel& model, const std::vector<std::string>& patterns,
                                    const GradientFeaturizer& f) {
  std::map<std::string, size_t> pattern_of;
  for (size_t p = 0; p < patterns.size(); ++p) {
    for (const std::string& l : SelectLinearLayers(model, {patterns[p]})) pattern_of.emplace(l, p);
  }
  std::vector<LayerGroup> groups;
  size_t col = 0;
  for (size_t i = 0; i < f.layers().size(); ++i) {
    const std::string& pattern = patterns[pattern_of.at(f.layers()[i])];
    if (groups.empty() || groups.back().pattern != pattern) groups.push_back({pattern, col, col});
    col += static_cast<size_t>(f.width(i));
    groups.back().end = col;
  }
  return groups;
}

// The episode rows of `extra` (each the mean of its frames' features, as the pool's), appended to
// *rows. Every rank computes them all: they are a few rollouts.
void AppendExtraRows(policy::Checkpoint& ck, const ExtraEpisodes& extra, const GradientOptions& g, int dim,
                     std::vector<float>* rows) {
  const std::vector<policy::FrameExample> frames =
      policy::EpisodeFrames(*extra.store, extra.episodes, policy::DatasetsOf(ck, *extra.store));
  std::map<uint64_t, size_t> index;
  for (size_t i = 0; i < extra.episodes.size(); ++i) index[extra.episodes[i]] = i;
  std::vector<size_t> group(frames.size());
  std::vector<size_t> per(extra.episodes.size(), 0);
  for (size_t k = 0; k < frames.size(); ++k) ++per[group[k] = index.at(frames[k].episode)];
  for (size_t i = 0; i < per.size(); ++i) {
    if (per[i] == 0) {
      Fail("{}: episode {} has no frame of a dataset the policy was trained on", extra.store->dir().string(),
           extra.episodes[i]);
    }
  }
  const std::vector<float> features = GradientFeatures(ck, *extra.store, frames, g, "triage rollout gradients");
  const std::vector<float> means = GroupMeans(features.data(), frames.size(), dim, group, extra.episodes.size());
  rows->insert(rows->end(), means.begin(), means.end());
}

// Whitens the episode rows with the damped Gauss-Newton matrix of this rank's train-split frames'
// features, summed over the ranks: group by group (each by its own block), or with layer groups
// joint by the whole matrix.
void PreconditionRows(const TriageOptions& o, const splits::SplitsDir& sdir,
                      const std::vector<policy::FrameExample>& mine, const std::vector<float>& features,
                      const std::vector<LayerGroup>& groups, std::vector<float>* rows_out) {
  World& world = World::Get();
  std::vector<float>& rows = *rows_out;
  const size_t d = groups.back().end;
  const size_t n_rows = rows.size() / d;
  const double damping = *o.damping;
  std::set<uint64_t> in_train;
  for (splits::Role r : {splits::kForget, splits::kRetain, splits::kBoundary}) {
    for (uint64_t e : sdir.Ids(splits::kTrain, r)) in_train.insert(e);
  }
  std::vector<size_t> train_frames;
  for (size_t i = 0; i < mine.size(); ++i) {
    if (in_train.count(mine[i].episode)) train_frames.push_back(i);
  }
  double n = static_cast<double>(train_frames.size());
  world.SumInPlace(&n, 1);
  // Scored group by group, each group is whitened by its own block of the Gauss-Newton matrix;
  // scored jointly, by the whole matrix.
  std::vector<LayerGroup> blocks = groups;
  if (o.layer_groups == LayerGroupChoice::kJoint) blocks = {{"all", 0, d}};
  for (const LayerGroup& b : blocks) {
    const size_t w = b.end - b.begin;
    std::vector<float> train_rows(train_frames.size() * w);
    for (size_t k = 0; k < train_frames.size(); ++k) {
      const float* src = features.data() + train_frames[k] * d + b.begin;
      std::copy(src, src + w, train_rows.data() + k * w);
    }
    std::vector<double> moment = SecondMoment(train_rows.data(), train_frames.size(), static_cast<int>(w));
    world.SumInPlace(moment.data(), moment.size());
    if (n < 5.0 * static_cast<double>(w) && world.is_root()) {
      spdlog::warn(
          "triage: {} training frames for {} features ({}): the preconditioner is poorly estimated; "
          "a lower --rank (or --damping 0) may rank better",
          n, w, b.pattern);
    }
    std::vector<float> block = Columns(rows.data(), n_rows, d, b.begin, b.end);
    PreconditionWithMoment(moment, static_cast<size_t>(n), static_cast<int>(w), damping, block.data(), n_rows);
    SetColumns(block, n_rows, d, b.begin, b.end, rows.data());
  }
}

// The policy's per-episode gradient rows over `pool` (mean of its frames' features), optionally
// preconditioned with the train split's frames; `settings` receives what was used. The frame
// features are also written to `features_file`. Under mpirun each rank computes the features of a
// run of the pool's episodes (balanced by frames) and writes its rows of the shared file; the
// episode rows are gathered and the preconditioner's second moment summed over the ranks, so
// every rank ends with the same rows (up to the order of the moment's sums).
FeatureRows CheckpointGradientRows(const TriageOptions& o, policy::Checkpoint& ck, const store::Store& store,
                                   const splits::SplitsDir& sdir, const std::vector<uint64_t>& pool,
                                   const std::map<uint64_t, size_t>& row_of, const ExtraEpisodes& extra,
                                   const fs::path& features_file, json* settings) {
  FeatureRows out;
  int* dim = &out.dim;
  std::vector<LayerGroup>* groups = &out.groups;
  World& world = World::Get();
  const std::string job = "triage " + o.out.string();
  const std::set<uint32_t> datasets = policy::DatasetsOf(ck, store);
  const std::vector<policy::FrameExample> frames = policy::EpisodeFrames(store, pool, datasets);
  const std::vector<std::string> layers =
      SelectLinearLayers(ck.model, o.gradients.layers.empty() ? DefaultLayers(ck.config) : o.gradients.layers);
  GradientOptions g = o.gradients;
  g.layers = layers;
  if (o.method == Method::kRepresentation) g.features = FeatureKind::kInput;
  *groups = LayerGroups(ck.model, o.gradients.layers.empty() ? DefaultLayers(ck.config) : o.gradients.layers,
                        GradientFeaturizer(ck.model, layers, g.rank, g.projection, g.target, g.seed, g.features));
  *dim = static_cast<int>(groups->back().end);
  const size_t d = static_cast<size_t>(*dim);
  if (world.is_root()) {
    spdlog::info("triage: {} of {} layers, {} features per frame, {} frames of {} episodes",
                 g.features == FeatureKind::kInput ? "inputs" : "gradients", layers.size(), *dim, frames.size(),
                 pool.size());
  }
  // This rank's episodes [r0, r1) of the pool, and their frames [f0, f1).
  std::vector<uint64_t> per_row(pool.size(), 0);
  for (const auto& f : frames) ++per_row[row_of.at(f.episode)];
  const std::pair<size_t, size_t> range = BalancedRange(per_row, world.rank(), world.size());
  const size_t r0 = range.first, r1 = range.second;
  const size_t f0 = static_cast<size_t>(
      std::accumulate(per_row.begin(), per_row.begin() + static_cast<std::ptrdiff_t>(r0), uint64_t{0}));
  const size_t f1 =
      f0 + static_cast<size_t>(std::accumulate(per_row.begin() + static_cast<std::ptrdiff_t>(r0),
                                               per_row.begin() + static_cast<std::ptrdiff_t>(r1), uint64_t{0}));
  const std::vector<policy::FrameExample> mine(frames.begin() + static_cast<std::ptrdiff_t>(f0),
                                               frames.begin() + static_cast<std::ptrdiff_t>(f1));
  std::unique_ptr<index::EmbeddingFileWriter> file;
  world.RunOnAllRanks(job, [&] {
    if (world.is_root())
      file = std::make_unique<index::EmbeddingFileWriter>(features_file, "gradient_frames", frames.size(), *dim, true);
  });
  std::vector<float> features;
  world.RunOnAllRanks(job, [&] {
    if (!world.is_root())
      file = std::make_unique<index::EmbeddingFileWriter>(features_file, "gradient_frames", frames.size(), *dim, false);
    features = GradientFeatures(ck, store, mine, g, "triage gradients");
    file->WriteRows(f0, mine.size(), features.data());
    file->Close();
  });
  world.RunOnAllRanks(job, [&] {
    if (world.is_root()) file->Commit();
  });

  std::vector<size_t> group(mine.size());
  for (size_t i = 0; i < mine.size(); ++i) group[i] = row_of.at(mine[i].episode) - r0;
  const std::vector<float> own = GroupMeans(features.data(), mine.size(), *dim, group, r1 - r0);
  std::vector<float> rows;
  rows.reserve(pool.size() * d);
  for (const std::string& part :
       world.AllGather(std::string(reinterpret_cast<const char*>(own.data()), own.size() * sizeof(float)))) {
    const float* x = reinterpret_cast<const float*>(part.data());
    rows.insert(rows.end(), x, x + part.size() / sizeof(float));
  }
  if (!extra.episodes.empty()) AppendExtraRows(ck, extra, g, *dim, &rows);
  const double damping = *o.damping;
  if (damping > 0) PreconditionRows(o, sdir, mine, features, *groups, &rows);
  (*settings)["layers"] = layers;
  (*settings)["layer_groups"] = NameOf(o.layer_groups);
  (*settings)["rank"] = g.rank;
  (*settings)["damping"] = damping;
  if (g.features == FeatureKind::kInput) {
    (*settings)["features_of"] = "layer inputs";  // no loss: neither projection nor target applies
  } else {
    (*settings)["projection"] = g.rank > 0 ? NameOf(g.projection) : "exact";
    (*settings)["target"] = NameOf(g.target);
  }
  out.rows = std::move(rows);
  return out;
}

class CheckpointPolicy : public TriagePolicy {
 public:
  explicit CheckpointPolicy(const fs::path& dir) : ck_(policy::LoadCheckpoint(dir)) {}

  std::set<uint32_t> Datasets(const store::Store& store) const override { return policy::DatasetsOf(ck_, store); }
  bool SwapIsVisible(const std::string& instruction, const WordSwaps& swaps) const override {
    return triage::SwapIsVisible(ck_, instruction, swaps);
  }
  std::string InstructionWindow() const override {
    return fmt::format("its {} instruction tokens", ck_.config.max_instruction_tokens);
  }
  std::vector<std::vector<double>> SwapDivergences(const store::Store& store, const std::vector<uint64_t>& episodes,
                                                   const std::vector<WordSwaps>& swaps, int batch_size,
                                                   size_t max_frames) override {
    return triage::SwapDivergences(ck_, store, episodes, swaps, batch_size, max_frames);
  }
  std::string DivergenceName() const override {
    return "the mean KL divergence of the action tokens' distributions from the episode's instruction to the "
           "swapped one";
  }
  // Minus the log of the divergence: on the log scale the two populations (KL about 0.001-0.03
  // and 0.03-1 on the quickstart store) are near Gaussian, which the mixture rule's fit assumes
  // (docs/results/2026-12-21-triage-counterfactual.md has both).
  std::vector<double> ShortcutScores(const store::Store& store, const std::vector<uint64_t>& episodes,
                                     const WordSwaps& swaps, int batch_size) override {
    std::vector<double> score = triage::SwapDivergences(ck_, store, episodes, {swaps}, batch_size, 0)[0];
    for (double& s : score) s = -std::log(std::max(s, 1e-12));
    return score;
  }
  std::string ShortcutScoreName() const override { return "minus the log of " + DivergenceName(); }
  FeatureRows GradientRows(const TriageOptions& o, const store::Store& store, const splits::SplitsDir& sdir,
                           const std::vector<uint64_t>& pool, const std::map<uint64_t, size_t>& row_of,
                           const ExtraEpisodes& extra, const fs::path& features_file, json* settings) override {
    return CheckpointGradientRows(o, ck_, store, sdir, pool, row_of, extra, features_file, settings);
  }

 private:
  policy::Checkpoint ck_;
};

}  // namespace

std::unique_ptr<TriagePolicy> CheckpointTriagePolicy(const fs::path& checkpoint) {
  return std::make_unique<CheckpointPolicy>(checkpoint);
}

std::unique_ptr<TriagePolicy> LoadTriagePolicy(const fs::path& model, const fs::path& adapter) {
  if (policy::IsTorchScriptModel(model)) return ModuleTriagePolicy(policy::TorchScriptModule(model), adapter);
  if (!adapter.empty())
    Fail("{}: an adapter ({}) goes with a TorchScript policy, not a checkpoint", model.string(), adapter.string());
  return CheckpointTriagePolicy(model);
}

}  // namespace vlaf::triage
