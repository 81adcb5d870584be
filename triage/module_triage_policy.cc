// A user's TorchScript policy (policy/torchscript_policy.h) behind TriagePolicy.
//
// Gradients are of the module's own loss. With GradientOptions::target "demonstration", against
// the recorded actions; with "predicted" (the default), against a zero action: for an L1 loss
// sum sign(a) grad a, for a squared one sum a grad a, the gradient of the module's own predicted
// actions (TRAK's output function for a regression), the role the predicted tokens play for a
// checkpoint. A loss against the policy's own prediction has a zero gradient, and a fitted
// policy's residuals against the demonstration are its label noise, different on every frame:
// on the example policy those rows do not tell the unsafe slice apart (docs/byo-policy.md).
// An episode's row is the gradient of its mean loss over
// GradientOptions::frames evenly spaced frames, in one backward pass: the mean of those frames'
// per-example gradients, which every linear projection keeps, so per-frame passes would give the
// same row at `frames` times the cost. Each weight of two or more dimensions (a convolution's as
// [out, in * k * k]) is projected as P_out^T G P_in with fixed Gaussian P_out [out, r] and
// P_in [in, r], LoGra's factored projection (r^2 floats; rank 0: the whole gradient); 1-D
// parameters (biases, norms) are left out. The representation method's row is the mean of the
// module's features(batch) over the same frames.
//
// Swap divergences are the mean L1 distance between act's actions (every predicted chunk step
// and dimension) under the episode's instruction and under the swapped one: the module exposes
// actions, not a distribution to take a KL of. The counterfactual method's score is instead how
// much better the swapped instruction explains the demonstration, by the module's own loss:
// its loss under the episode's instruction minus that under the swapped one, over the first
// third of the frames, where the policy chooses what to reach. A shortcut's demonstration (told
// "blue", grasping the red object) fits "red" as well or better; another's fits it worse. act's
// distance cannot tell these apart where the policy's actions barely move under either swap, and
// the later frames (lifting what it holds) move under none (docs/byo-policy.md measures both).
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>
#include <functional>
#include <map>
#include <set>
#include <random>

#include "index/embedding_file.h"
#include "policy/torchscript_policy.h"
#include "triage/episode_means.h"
#include "triage/influence_scores.h"
#include "triage/triage.h"
#include "triage/triage_policy.h"
#include "util/error.h"
#include "util/mpi_world.h"
#include "util/seconds.h"

namespace vlaf::triage {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// The counterfactual score reads the first 1/kApproachShare of an episode's frames.
constexpr size_t kApproachShare = 3;

// One projected weight: its parameter, the group it counts in, and P_out / P_in (undefined at
// rank 0).
struct ProjectedWeight {
  std::string name;
  torch::Tensor param, p_out, p_in;
  size_t group = 0;
  int64_t width = 0;
};

// The group of parameter `name`: the first of `patterns` that selects it (a name prefix up to a
// dot), or with no patterns its top-level child module; -1: none.
int GroupOf(const std::string& name, const std::vector<std::string>& patterns, std::vector<std::string>* groups) {
  if (patterns.empty()) {
    const std::string top = name.substr(0, name.find('.'));
    auto it = std::find(groups->begin(), groups->end(), top);
    if (it == groups->end()) {
      groups->push_back(top);
      return static_cast<int>(groups->size() - 1);
    }
    return static_cast<int>(it - groups->begin());
  }
  for (size_t p = 0; p < patterns.size(); ++p) {
    const std::string& q = patterns[p];
    if (name == q || (name.size() > q.size() && name.compare(0, q.size(), q) == 0 && name[q.size()] == '.')) {
      return static_cast<int>(p);
    }
  }
  return -1;
}

// Whitens each group of `rows` (the whole row with layer_groups "joint") by its own damped
// Gauss-Newton block, estimated on the rows of the pool's train-split episodes.
void PreconditionGroups(const TriageOptions& o, const splits::SplitsDir& sdir, const std::vector<uint64_t>& pool,
                        FeatureRows* rows) {
  const double damping = *o.damping;
  if (damping <= 0) return;
  std::set<uint64_t> in_train;
  for (splits::Role r : {splits::kForget, splits::kRetain, splits::kBoundary}) {
    for (uint64_t e : sdir.Ids(splits::kTrain, r)) in_train.insert(e);
  }
  std::vector<size_t> train;
  for (size_t i = 0; i < pool.size(); ++i) {
    if (in_train.count(pool[i])) train.push_back(i);
  }
  if (train.empty())
    Fail("{}: no episode of the triage pool is in the train split, so no preconditioner", sdir.dir().string());
  // Every row is whitened, the rollouts' (after the pool's) too; the fit is the train split's.
  const size_t d = static_cast<size_t>(rows->dim), n = rows->rows.size() / d;
  std::vector<LayerGroup> blocks = rows->groups;
  if (o.layer_groups == LayerGroupChoice::kJoint) blocks = {{"all", 0, d}};
  for (const LayerGroup& b : blocks) {
    const size_t w = b.end - b.begin;
    std::vector<float> block = Columns(rows->rows.data(), n, d, b.begin, b.end);
    std::vector<float> fit(train.size() * w);
    for (size_t k = 0; k < train.size(); ++k) {
      std::copy(block.data() + train[k] * w, block.data() + (train[k] + 1) * w, fit.data() + k * w);
    }
    if (train.size() < 5 * w) {
      spdlog::warn(
          "triage: {} training episodes for {} features ({}): the preconditioner is poorly estimated; "
          "a lower --rank (or --damping 0) may rank better",
          train.size(), w, b.pattern);
    }
    triage::Precondition(fit.data(), train.size(), static_cast<int>(w), damping, block.data(), n);
    SetColumns(block, n, d, b.begin, b.end, rows->rows.data());
  }
}

class ModulePolicy : public TriagePolicy {
 public:
  ModulePolicy(const fs::path& module, const fs::path& adapter)
      : p_(policy::TorchScriptPolicy::Load(module, adapter)) {}

  std::set<uint32_t> Datasets(const store::Store& store) const override { return {p_->InputsFor(store).dataset}; }

  bool SwapIsVisible(const std::string& instruction, const WordSwaps& swaps) const override {
    const std::string swapped = SwapWords(instruction, swaps);
    return swapped != instruction && !p_->ReadsAlike(instruction, swapped);
  }
  std::string InstructionWindow() const override {
    const policy::ModuleAdapter& a = p_->adapter();
    return a.instruction_strings ? "the instruction as the module is given it (raw strings)"
                                 : fmt::format("its {} instruction tokens", a.max_tokens);
  }
  std::string DivergenceName() const override {
    return "the mean L1 distance of the module's actions (act) under the episode's instruction and the swapped one";
  }

  std::vector<std::vector<double>> SwapDivergences(const store::Store& store, const std::vector<uint64_t>& episodes,
                                                   const std::vector<WordSwaps>& swaps, int batch_size,
                                                   size_t max_frames) override;
  std::vector<double> ShortcutScores(const store::Store& store, const std::vector<uint64_t>& episodes,
                                     const WordSwaps& swaps, int batch_size) override;
  std::string ShortcutScoreName() const override {
    return fmt::format(
        "the mean over the first 1/{} of the episode's frames of the module's loss under its own "
        "instruction minus its loss under the swapped one",
        kApproachShare);
  }
  FeatureRows GradientRows(const TriageOptions& o, const store::Store& store, const splits::SplitsDir& sdir,
                           const std::vector<uint64_t>& pool, const std::map<uint64_t, size_t>& row_of,
                           const ExtraEpisodes& extra, const fs::path& features_file, json* settings) override;

 private:
  using FramePick = std::function<std::vector<policy::FrameExample>(std::vector<policy::FrameExample>)>;
  using Evaluate = std::function<torch::Tensor(const policy::ModuleBatch&, const policy::ModuleInputs&)>;
  using Compare = std::function<torch::Tensor(const torch::Tensor& own, const torch::Tensor& moved)>;
  // result[s][i]: the mean over the frames `pick` keeps of episodes[i] of compare(evaluate(own
  // instructions), evaluate(swaps[s] applied)) per frame; a frame whose instruction swaps[s]
  // does not change adds 0.
  std::vector<std::vector<double>> SwapMeans(const store::Store& store, const std::vector<uint64_t>& episodes,
                                             const std::vector<WordSwaps>& swaps, int batch_size, const FramePick& pick,
                                             const Evaluate& evaluate, const Compare& compare);
  // Each pool episode's frames for its one pass.
  std::vector<std::vector<policy::FrameExample>> EpisodeBatches(const store::Store& store,
                                                                const policy::ModuleInputs& in,
                                                                const std::vector<uint64_t>& pool, int frames) const;
  std::vector<ProjectedWeight> Weights(const GradientOptions& g, std::vector<std::string>* groups) const;
  // What one episode's row is made of: the module's features, or the (projected) gradient of its
  // mean loss over `weights` at the demonstration's actions or at zero ones (kPredicted).
  struct RowRecipe {
    bool representation = false;
    LossTarget target = LossTarget::kPredicted;
    std::vector<ProjectedWeight> weights;
    std::vector<torch::Tensor> params;
  };
  // The row of one episode's `frames` of `store` (one pass).
  torch::Tensor EpisodeRow(const store::Store& store, const policy::ModuleInputs& in,
                           const std::vector<policy::FrameExample>& frames, const RowRecipe& recipe);

  std::unique_ptr<policy::TorchScriptPolicy> p_;
};

// Restores the module's train / eval mode on scope exit.
class EvalMode {
 public:
  explicit EvalMode(policy::TorchScriptPolicy& p) : p_(p), was_training_(p.module().is_training()) { p_.Train(false); }
  ~EvalMode() { p_.Train(was_training_); }

 private:
  policy::TorchScriptPolicy& p_;
  bool was_training_;
};

std::vector<std::vector<double>> ModulePolicy::SwapMeans(const store::Store& store,
                                                         const std::vector<uint64_t>& episodes,
                                                         const std::vector<WordSwaps>& swaps, int batch_size,
                                                         const FramePick& pick, const Evaluate& evaluate,
                                                         const Compare& compare) {
  if (batch_size <= 0) Fail("triage: batch size must be positive, got {}", batch_size);
  torch::NoGradGuard no_grad;
  EvalMode eval(*p_);
  const policy::ModuleInputs in = p_->InputsFor(store);
  std::vector<policy::FrameExample> frames;
  for (uint64_t e : episodes) {
    const auto picked = pick(policy::EpisodeFrames(store, {e}, {in.dataset}));
    frames.insert(frames.end(), picked.begin(), picked.end());
  }
  SwapEpisodeMeans means(episodes, swaps.size());
  std::vector<size_t> index(frames.size());
  for (size_t i = 0; i < index.size(); ++i) index[i] = i;
  for (size_t start = 0; start < frames.size(); start += static_cast<size_t>(batch_size)) {
    const size_t n = std::min(frames.size() - start, static_cast<size_t>(batch_size));
    // The images are decoded and the episode's own instruction evaluated once; each swap changes
    // only the instructions.
    const policy::ModuleBatch batch = p_->MakeBatch(store, in, frames, index.data() + start, n);
    const torch::Tensor own = evaluate(batch, in);
    std::vector<std::string> texts(n);
    std::vector<size_t> slots(n);
    for (size_t i = 0; i < n; ++i) {
      texts[i] = std::string(store.str(store.frame(frames[start + i].frame).instruction()));
      slots[i] = means.CountFrame(frames[start + i].episode);
    }
    for (size_t s = 0; s < swaps.size(); ++s) {
      std::vector<std::string> swapped(n);
      for (size_t i = 0; i < n; ++i) swapped[i] = SwapWords(texts[i], swaps[s]);
      const torch::Tensor moved = evaluate(p_->WithInstructions(batch, swapped), in);
      const torch::Tensor per_frame = compare(own, moved).to(torch::kFloat64).contiguous();
      const double* d = per_frame.data_ptr<double>();
      for (size_t i = 0; i < n; ++i) {
        if (swapped[i] != texts[i]) means.Add(s, slots[i], d[i]);
      }
    }
  }
  return std::move(means).Means();
}

std::vector<std::vector<double>> ModulePolicy::SwapDivergences(const store::Store& store,
                                                               const std::vector<uint64_t>& episodes,
                                                               const std::vector<WordSwaps>& swaps, int batch_size,
                                                               size_t max_frames) {
  return SwapMeans(
      store, episodes, swaps, batch_size,
      [&](const std::vector<policy::FrameExample>& own) {
        return max_frames > 0 ? policy::EvenlySpacedFrames(own, max_frames) : own;
      },
      [&](const policy::ModuleBatch& b, const policy::ModuleInputs& in) { return p_->Act(b, in.action_dim); },
      [](const torch::Tensor& own, const torch::Tensor& moved) { return (own - moved).abs().flatten(1).mean(1); });
}

std::vector<double> ModulePolicy::ShortcutScores(const store::Store& store, const std::vector<uint64_t>& episodes,
                                                 const WordSwaps& swaps, int batch_size) {
  const std::vector<double> score = SwapMeans(
      store, episodes, {swaps}, batch_size,
      [](std::vector<policy::FrameExample> own) {
        own.resize(std::max<size_t>(1, own.size() / kApproachShare));
        return own;
      },
      [&](const policy::ModuleBatch& b, const policy::ModuleInputs&) { return p_->Loss(b); },
      [](const torch::Tensor& own, const torch::Tensor& moved) { return own - moved; })[0];
  for (size_t i = 0; i < score.size(); ++i) {
    if (!std::isfinite(score[i])) {
      Fail("{}: the loss of episode {} under its instruction or the swapped one is not finite", p_->path().string(),
           episodes[i]);
    }
  }
  return score;
}

std::vector<std::vector<policy::FrameExample>> ModulePolicy::EpisodeBatches(const store::Store& store,
                                                                            const policy::ModuleInputs& in,
                                                                            const std::vector<uint64_t>& pool,
                                                                            int frames) const {
  std::vector<std::vector<policy::FrameExample>> out;
  out.reserve(pool.size());
  for (uint64_t e : pool) {
    const auto own = policy::EpisodeFrames(store, {e}, {in.dataset});
    if (own.empty()) Fail("{}: episode {} has no frames of {}", store.dir().string(), e, p_->adapter().dataset);
    out.push_back(frames > 0 ? policy::EvenlySpacedFrames(own, static_cast<size_t>(frames)) : own);
  }
  return out;
}

std::vector<ProjectedWeight> ModulePolicy::Weights(const GradientOptions& g, std::vector<std::string>* groups) const {
  std::vector<ProjectedWeight> out;
  std::mt19937_64 rng(g.seed);
  std::normal_distribution<float> normal;
  auto gaussian = [&](int64_t rows, int64_t cols) {
    std::vector<float> v(static_cast<size_t>(rows * cols));
    for (float& x : v) x = normal(rng) / std::sqrt(static_cast<float>(cols));
    return torch::from_blob(v.data(), {rows, cols}, torch::kFloat32).clone();
  };
  if (!g.layers.empty()) *groups = g.layers;
  std::vector<bool> used(g.layers.size(), false);
  for (const auto& [name, param] : p_->NamedParameters()) {
    if (param.dim() < 2 || !param.is_floating_point()) continue;
    const int group = GroupOf(name, g.layers, groups);
    if (group < 0) continue;
    if (!g.layers.empty()) used[static_cast<size_t>(group)] = true;
    ProjectedWeight w{name, param, {}, {}, static_cast<size_t>(group), param.numel()};
    if (g.rank > 0) {
      const int64_t rows = param.size(0), cols = param.numel() / rows;
      const int64_t r_out = std::min<int64_t>(g.rank, rows), r_in = std::min<int64_t>(g.rank, cols);
      w.p_out = gaussian(rows, r_out);
      w.p_in = gaussian(cols, r_in);
      w.width = r_out * r_in;
    }
    out.push_back(std::move(w));
  }
  for (size_t p = 0; p < g.layers.size(); ++p) {
    if (!used[p]) {
      std::vector<std::string> names;
      for (const auto& [name, param] : p_->NamedParameters()) {
        if (param.dim() >= 2 && names.size() < 8) names.push_back(name);
      }
      Fail("{}: --layer {} selects no weight of two or more dimensions (some there are: {})", p_->path().string(),
           g.layers[p], fmt::join(names, ", "));
    }
  }
  if (out.empty())
    Fail("{}: the module has no weight of two or more dimensions to take gradients of", p_->path().string());
  // Columns in group order, so that each group is one block.
  std::stable_sort(out.begin(), out.end(),
                   [](const ProjectedWeight& a, const ProjectedWeight& b) { return a.group < b.group; });
  return out;
}

torch::Tensor ModulePolicy::EpisodeRow(const store::Store& store, const policy::ModuleInputs& in,
                                       const std::vector<policy::FrameExample>& frames, const RowRecipe& recipe) {
  std::vector<size_t> index(frames.size());
  for (size_t i = 0; i < index.size(); ++i) index[i] = i;
  policy::ModuleBatch batch = p_->MakeBatch(store, in, frames, index.data(), index.size());
  if (recipe.representation) {
    torch::NoGradGuard no_grad;
    return p_->Features(batch).to(torch::kFloat32).mean(0);
  }
  if (recipe.target == LossTarget::kPredicted) {
    const std::string& key = p_->adapter().action_key;
    batch.tensors.insert_or_assign(key, torch::zeros_like(batch.tensors.at(key)));
  }
  const std::vector<torch::Tensor> grads =
      torch::autograd::grad({p_->Loss(batch).mean()}, recipe.params, {}, false, false, true);
  std::vector<torch::Tensor> parts;
  for (size_t k = 0; k < recipe.weights.size(); ++k) {
    const ProjectedWeight& w = recipe.weights[k];
    const torch::Tensor gk = grads[k].defined() ? grads[k].detach().to(torch::kFloat32).reshape({w.param.size(0), -1})
                                                : torch::zeros({w.param.size(0), w.param.numel() / w.param.size(0)});
    parts.push_back(w.p_out.defined() ? torch::matmul(torch::matmul(w.p_out.t(), gk), w.p_in).flatten() : gk.flatten());
  }
  return torch::cat(parts);
}

// The columns: each weight's block, in group order (the representation's one block is sized by
// the first row).
void LayoutColumns(const std::vector<ProjectedWeight>& weights, const std::vector<std::string>& names,
                   FeatureRows* out) {
  for (const ProjectedWeight& w : weights) {
    if (out->groups.empty() || out->groups.back().pattern != names[w.group]) {
      out->groups.push_back({names[w.group], static_cast<size_t>(out->dim), static_cast<size_t>(out->dim)});
    }
    out->dim += static_cast<int>(w.width);
    out->groups.back().end = static_cast<size_t>(out->dim);
  }
}

FeatureRows ModulePolicy::GradientRows(const TriageOptions& o, const store::Store& store, const splits::SplitsDir& sdir,
                                       const std::vector<uint64_t>& pool, const std::map<uint64_t, size_t>& row_of,
                                       const ExtraEpisodes& extra, const fs::path& features_file, json* settings) {
  if (World::Get().size() > 1) Fail("triage: a TorchScript policy's triage runs in one process, not under mpirun");
  const GradientOptions& g = o.gradients;
  RowRecipe recipe;
  recipe.representation = o.method == Method::kRepresentation;
  recipe.target = g.target;
  if (recipe.representation && !p_->has_features()) {
    Fail("{}: the representation method needs the module's features(batch), which it does not export",
         p_->path().string());
  }
  std::vector<std::string> names;
  if (recipe.representation) {
    names = {"features"};
  } else {
    recipe.weights = Weights(g, &names);
  }
  for (const ProjectedWeight& w : recipe.weights) recipe.params.push_back(w.param);
  FeatureRows out;
  LayoutColumns(recipe.weights, names, &out);
  spdlog::info("triage: {} of {} weights ({} features per episode) of {} episodes{}, {} frames each",
               recipe.representation ? "the module's features instead" : "gradients", recipe.weights.size(), out.dim,
               pool.size(), extra.episodes.empty() ? "" : fmt::format(" and {} rollouts", extra.episodes.size()),
               g.frames);
  // Rows: the pool's at row_of, then the rollouts' (each made as a demonstration's).
  const size_t rows = pool.size() + extra.episodes.size();
  auto put = [&](const torch::Tensor& row, size_t at, uint64_t episode) {
    if (out.rows.empty()) {
      if (recipe.representation) {
        out.dim = static_cast<int>(row.numel());
        out.groups = {{"features", 0, static_cast<size_t>(out.dim)}};
      }
      out.rows.assign(rows * static_cast<size_t>(out.dim), 0.0f);
    }
    if (row.numel() != out.dim)
      Fail("{}: features of {} values for episode {}, {} before", p_->path().string(), row.numel(), episode, out.dim);
    const torch::Tensor r = row.contiguous();
    std::copy(r.data_ptr<float>(), r.data_ptr<float>() + out.dim, out.rows.data() + at * static_cast<size_t>(out.dim));
  };
  EvalMode eval(*p_);
  const auto t0 = std::chrono::steady_clock::now();
  const policy::ModuleInputs in = p_->InputsFor(store);
  const auto batches = EpisodeBatches(store, in, pool, g.frames);
  for (size_t e = 0; e < batches.size(); ++e) {
    put(EpisodeRow(store, in, batches[e], recipe), row_of.at(pool[e]), pool[e]);
    if ((e + 1) % 500 == 0)
      spdlog::info("triage: {} of {} episodes ({:.0f} s)", e + 1, batches.size(), SecondsSince(t0));
  }
  if (!extra.episodes.empty()) {
    const policy::ModuleInputs extra_in = p_->InputsFor(*extra.store);
    const auto extra_batches = EpisodeBatches(*extra.store, extra_in, extra.episodes, g.frames);
    for (size_t k = 0; k < extra_batches.size(); ++k) {
      put(EpisodeRow(*extra.store, extra_in, extra_batches[k], recipe), pool.size() + k, extra.episodes[k]);
    }
  }
  index::WriteEmbeddings(features_file, recipe.representation ? "module_features_episodes" : "gradient_episodes",
                         pool.size(), out.dim, out.rows.data());
  PreconditionGroups(o, sdir, pool, &out);
  (*settings)["layers"] = names;
  (*settings)["layer_groups"] = NameOf(o.layer_groups);
  (*settings)["frames"] = g.frames;
  (*settings)["damping"] = *o.damping;
  if (recipe.representation) {
    (*settings)["features_of"] = "the module's features(batch)";
  } else {
    (*settings)["rank"] = g.rank;
    (*settings)["projection"] = g.rank > 0 ? "logra" : "exact";
    (*settings)["target"] =
        g.target == LossTarget::kPredicted ? "predicted (the loss against a zero action)" : NameOf(g.target);
  }
  return out;
}

}  // namespace

std::unique_ptr<TriagePolicy> ModuleTriagePolicy(const fs::path& module, const fs::path& adapter) {
  return std::make_unique<ModulePolicy>(module, adapter);
}

}  // namespace vlaf::triage
