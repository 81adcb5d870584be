#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>
#include <random>
#include <set>
#include <tuple>

#include "policy/checkpoint.h"
#include "policy/policy.h"
#include "policy/scoring.h"
#include "policy/training_loss.h"
#include "splits/splits.h"
#include "util/json_fields.h"
#include "util/error.h"
#include "util/hash.h"
#include "util/ordered_parallel.h"
#include "util/progress.h"
#include "util/seconds.h"

namespace vlaf::policy {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::vector<uint64_t> SplitEpisodes(const splits::SplitsDir& dir, splits::Split s, bool exclude_forget) {
  std::vector<uint64_t> out;
  for (splits::Role r : {splits::kForget, splits::kRetain, splits::kBoundary}) {
    if (r == splits::kForget && exclude_forget) continue;
    for (uint64_t e : dir.Ids(s, r)) out.push_back(e);
  }
  std::sort(out.begin(), out.end());
  return out;
}

double LearningRate(const PolicyConfig& c, int64_t step, int64_t total) {
  if (step < c.warmup_steps) return c.lr * static_cast<double>(step + 1) / c.warmup_steps;
  if (c.schedule == "constant" || total <= c.warmup_steps) return c.lr;
  const double progress = static_cast<double>(step - c.warmup_steps) / static_cast<double>(total - c.warmup_steps);
  return 0.5 * c.lr * (1 + std::cos(M_PI * std::min(1.0, progress)));
}

// The clean validation episodes the kept epoch is selected on (none when `n` is 0): n evenly
// spaced ones among those whose metadata plants no behaviour.
std::vector<sim::EvalEpisode> SelectionEpisodes(const store::Store& store, const splits::SplitsDir& dir,
                                                const std::set<uint32_t>& datasets, int n, bool exclude_forget,
                                                std::string* dataset) {
  if (n == 0) return {};
  std::vector<sim::EvalEpisode> clean =
      CleanEpisodes(TabletopEpisodes(store, SplitEpisodes(dir, splits::kVal, exclude_forget), datasets, dataset));
  if (clean.empty()) Fail("{}: select_episodes needs clean tabletop episodes in the val split", dir.dir().string());
  return EvenlySpaced(std::move(clean), n);
}

// The datasets trained on: named ones, or every dataset that has the config's camera.
std::set<uint32_t> TrainedDatasets(const store::Store& store, const PolicyConfig& cfg, const TrainOptions& opt) {
  std::set<uint32_t> datasets;
  const auto& ds = store.manifest().datasets;
  for (uint32_t d = 0; d < ds.size(); ++d) {
    const bool has_camera = std::any_of(ds[d].spec.cameras.begin(), ds[d].spec.cameras.end(),
                                        [&](const auto& c) { return c.name == cfg.camera; });
    const bool named = std::find(opt.datasets.begin(), opt.datasets.end(), ds[d].spec.name) != opt.datasets.end();
    if (opt.datasets.empty() ? has_camera : named) {
      if (!has_camera) Fail("dataset {} has no camera {} (the config's)", ds[d].spec.name, cfg.camera);
      datasets.insert(d);
    }
  }
  for (const auto& name : opt.datasets) {
    if (std::none_of(ds.begin(), ds.end(), [&](const auto& i) { return i.spec.name == name; })) {
      Fail("{}: no dataset named {}", store.dir().string(), name);
    }
  }
  if (datasets.empty()) Fail("{}: no dataset has the camera {}", store.dir().string(), cfg.camera);
  return datasets;
}

// A fresh checkpoint: the instruction tokenizer (trained on the train split's instructions, or
// given), per-dataset action tokenizers and state normalizers from the store's statistics, the
// horizon from the longest training episode, and an untrained model.
Checkpoint NewCheckpoint(const PolicyConfig& cfg, const store::Store& store,
                         const std::vector<uint64_t>& train_episodes, const std::set<uint32_t>& datasets,
                         const TrainOptions& opt) {
  std::vector<std::string> texts;
  uint32_t longest = 0;
  for (uint64_t e : train_episodes) {
    const store::EpisodeRecord& ep = store.episode(e);
    if (!datasets.count(ep.dataset)) continue;
    longest = std::max(longest, ep.length);
    std::set<uint32_t> seen;
    for (uint32_t t = 0; t < ep.length; ++t) {
      const uint32_t id = store.frame(ep.first_frame + t).instruction();
      if (seen.insert(id).second) texts.emplace_back(store.str(id));
    }
  }
  Checkpoint ck{cfg,
                opt.tokenizer.empty() ? InstructionTokenizer::Train(texts, cfg.instruction_vocab)
                                      : InstructionTokenizer::Load(opt.tokenizer),
                {},
                {},
                static_cast<int>(std::ceil(1.25 * longest)),
                json::object(),
                nullptr};
  const int vocab = ck.instruction.vocab_size() + cfg.action_bins;
  const auto& ds = store.manifest().datasets;
  for (uint32_t d : datasets) {
    const auto& st = ds[d].action_stats;
    std::vector<double> q01(st.q01.begin(), st.q01.begin() + cfg.step_dim());
    std::vector<double> q99(st.q99.begin(), st.q99.begin() + cfg.step_dim());
    ck.actions.emplace(ds[d].spec.name, ActionTokenizer(q01, q99, cfg.action_bins, vocab));
    if (cfg.proprio_dim > 0) {
      const auto& ss = ds[d].state_stats;
      if (static_cast<int>(ss.q01.size()) < cfg.proprio_dim) {
        Fail("{}: dataset {} has {} state dims, the config {} reads {}", store.dir().string(), ds[d].spec.name,
             ss.q01.size(), opt.config.string(), cfg.proprio_dim);
      }
      ck.states.emplace(ds[d].spec.name, StateNormalizer({ss.q01.begin(), ss.q01.begin() + cfg.proprio_dim},
                                                         {ss.q99.begin(), ss.q99.begin() + cfg.proprio_dim}));
    }
  }
  ck.model = VlaModel(cfg, vocab, ck.instruction.pad_id());
  return ck;
}

// The vision input's per-channel normalisation, from up to 2048 evenly spaced training frames.
void SetInputStatistics(Checkpoint& ck, const store::Store& store, const std::vector<FrameExample>& train,
                        const Encoders& enc) {
  const size_t n = std::min<size_t>(2048, train.size());
  std::vector<size_t> pick(n);
  for (size_t i = 0; i < n; ++i) pick[i] = i * train.size() / n;
  Batch sample = MakeBatch(store, train, pick.data(), n, enc);
  const torch::Tensor x = AsTensors(sample, enc, ck.config.action_dim).images;
  torch::NoGradGuard no_grad;
  const torch::Tensor mean = x.mean(0, true);
  const torch::Tensor sd = (x - mean).pow(2).mean({0, 2, 3}, true).sqrt().clamp_min(1e-3);
  ck.model->vision->input_mean.copy_(mean);
  ck.model->vision->input_scale.copy_(1.0 / sd);
}

struct EpochLosses {
  double loss = 0, locate = 0;  // means over the frames seen
  size_t seen = 0;
  double seconds = 0;
};

// One pass over `batches` batches of `train` in `order`, from global step `*step` of `total`;
// batches are built by loader threads while the model trains on the previous one.
EpochLosses TrainEpoch(Checkpoint& ck, torch::optim::AdamW& optimizer, const store::Store& store,
                       const std::vector<FrameExample>& train, const std::vector<size_t>& order, const Encoders& enc,
                       const torch::Tensor& soft_targets, int epoch, size_t batches, int64_t total, int loader_threads,
                       int64_t* step) {
  const PolicyConfig& cfg = ck.config;
  ck.model->train();
  EpochLosses out;
  double loss_sum = 0, locate_sum = 0;
  const auto start = std::chrono::steady_clock::now();
  Progress progress(fmt::format("epoch {}/{}", epoch + 1, cfg.epochs), batches);
  OrderedParallel<Batch>(
      batches, loader_threads,
      [&](size_t b) {
        const size_t first = b * cfg.batch_size;
        const size_t n = std::min<size_t>(cfg.batch_size, train.size() - first);
        std::mt19937_64 aug(cfg.seed ^ (static_cast<uint64_t>(epoch) << 32) ^ b);
        return MakeBatch(store, train, order.data() + first, n, enc, cfg.augment ? &aug : nullptr);
      },
      [&](size_t, Batch&& batch) {
        const BatchTensors t = AsTensors(batch, enc, cfg.action_dim);
        for (auto& group : optimizer.param_groups()) {
          static_cast<torch::optim::AdamWOptions&>(group.options()).lr(LearningRate(cfg, *step, total));
        }
        optimizer.zero_grad();
        ModelFeatures features;
        const torch::Tensor logits = ck.model->forward(t.images, t.instruction, t.actions, t.state, &features);
        torch::Tensor loss = ActionLoss(logits, t.actions, soft_targets);
        if (cfg.locate_loss > 0) {
          const torch::Tensor l = LocateLoss(ck.model->vision->Locate(features.vision, t.instruction), t.targets);
          locate_sum += l.item<double>() * static_cast<double>(batch.n);
          loss = loss + cfg.locate_loss * l;
        }
        loss.backward();
        torch::nn::utils::clip_grad_norm_(ck.model->parameters(), cfg.clip);
        optimizer.step();
        loss_sum += loss.item<double>() * static_cast<double>(batch.n);
        out.seen += batch.n;
        ++*step;
        progress.Advance();
      });
  out.seconds = SecondsSince(start);
  out.loss = loss_sum / static_cast<double>(std::max<size_t>(1, out.seen));
  out.locate = locate_sum / static_cast<double>(std::max<size_t>(1, out.seen));
  return out;
}

}  // namespace

torch::Tensor SoftTargets(const PolicyConfig& cfg, int vocab) {
  if (cfg.label_sigma_bins <= 0) return {};
  const auto bins = torch::arange(cfg.action_bins, torch::kFloat32);
  const auto d = bins.unsqueeze(0) - bins.unsqueeze(1);
  const auto w = torch::exp(-d * d / (2 * cfg.label_sigma_bins * cfg.label_sigma_bins));
  torch::Tensor soft = torch::zeros({cfg.action_bins, vocab});
  soft.narrow(1, vocab - cfg.action_bins, cfg.action_bins).copy_(w / w.sum(1, true));
  return soft;
}

torch::Tensor ActionLoss(const torch::Tensor& logits, const torch::Tensor& actions, const torch::Tensor& soft) {
  const int64_t vocab = logits.size(-1);
  if (!soft.defined()) return torch::nn::functional::cross_entropy(logits.reshape({-1, vocab}), actions.reshape({-1}));
  const auto target = soft.index_select(0, actions.reshape({-1}) - (vocab - soft.size(0)));
  return -(target * torch::log_softmax(logits.reshape({-1, vocab}), -1)).sum(-1).mean();
}

torch::Tensor LocateLoss(const torch::Tensor& located, const torch::Tensor& targets) {
  const torch::Tensor has = targets.select(1, 0).isnan().logical_not();
  if (!has.any().item<bool>()) return torch::zeros({});
  return torch::nn::functional::mse_loss(located.index({has}), targets.index({has}));
}

namespace {

// The epochs' course and the one kept: the best by closed-loop TSR on the selection episodes,
// then token accuracy, then cross-entropy.
struct EpochRun {
  json history = json::array();
  std::map<std::string, SafeTensor> best;
  double best_tsr = -1, best_acc = -1, best_ce = 1e30;
  int best_epoch = -1;
  int64_t step = 0;
  double train_seconds = 0;
  std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();
};

EpochRun RunEpochs(Checkpoint& ck, torch::optim::AdamW& optimizer, const PolicyConfig& cfg, const TrainOptions& opt,
                   const store::Store& store, const std::vector<FrameExample>& train,
                   const std::vector<FrameExample>& val, const Encoders& enc, const torch::Tensor& soft_targets,
                   const std::vector<sim::EvalEpisode>& select, const std::string& select_dataset, size_t batches,
                   int64_t total) {
  EpochRun r;
  json& history = r.history;
  int64_t& step = r.step;
  std::vector<size_t> order(train.size());
  for (int epoch = 0; epoch < cfg.epochs && step < total; ++epoch) {
    for (size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::mt19937_64 rng(cfg.seed * 1000003 + epoch);
    for (size_t i = order.size(); i > 1; --i) std::swap(order[i - 1], order[rng() % i]);
    const size_t this_epoch = std::min<size_t>(batches, static_cast<size_t>(total - step));
    const EpochLosses e = TrainEpoch(ck, optimizer, store, train, order, enc, soft_targets, epoch, this_epoch, total,
                                     opt.loader_threads, &step);
    r.train_seconds += e.seconds;
    const TokenScores v = ScoreFrames(ck.model, store, val.empty() ? train : val, enc, 256);
    history.push_back({{"epoch", epoch + 1},
                       {"steps", step},
                       {"train_ce", e.loss},
                       {"val_ce", v.ce},
                       {"val_token_acc", v.token_acc},
                       {"val_exact_match", v.exact_match},
                       {"seconds", e.seconds},
                       {"frames_per_second", static_cast<double>(e.seen) / e.seconds}});
    if (cfg.locate_loss > 0) history.back()["train_locate_mse"] = e.locate;
    double tsr = 0;
    if (!select.empty()) {
      sim::EvalOptions so;
      so.probes = 0;
      tsr = RunClosedLoop(ck, select, select_dataset, so).tsr;
      history.back()["val_tsr"] = tsr;
      spdlog::info("epoch {}: closed-loop TSR {:.3f} on {} clean val episodes", epoch + 1, tsr, select.size());
    }
    spdlog::info("epoch {}: train ce {:.4f}{}, val ce {:.4f}, token acc {:.3f}, exact match {:.3f}, {:.0f} frames/s",
                 epoch + 1, e.loss, cfg.locate_loss > 0 ? fmt::format(", locate mse {:.4f}", e.locate) : "", v.ce,
                 v.token_acc, v.exact_match, static_cast<double>(e.seen) / e.seconds);
    if (!opt.snapshots.empty()) {
      ck.info = {{"config", cfg.name},
                 {"epoch", epoch + 1},
                 {"steps", step},
                 {"train_seconds", r.train_seconds},
                 {"history", history}};
      SaveCheckpoint(ck, opt.snapshots / fmt::format("epoch_{:02d}", epoch + 1));
    }
    if (std::tie(tsr, v.token_acc) > std::tie(r.best_tsr, r.best_acc) ||
        (tsr == r.best_tsr && v.token_acc == r.best_acc && v.ce < r.best_ce)) {
      r.best_tsr = tsr;
      r.best_acc = v.token_acc;
      r.best_ce = v.ce;
      r.best_epoch = epoch + 1;
      r.best = ModuleTensors(*ck.model);
    }
  }
  return r;
}

}  // namespace

TrainRecord TrainPolicy(const TrainOptions& opt) {
  PolicyConfig cfg = LoadPolicyConfig(opt.config);
  if (opt.epochs > 0) cfg.epochs = opt.epochs;
  if (opt.threads > 0) cfg.threads = opt.threads;
  if (opt.select_episodes >= 0) cfg.select_episodes = opt.select_episodes;
  SetTorchThreads(cfg.threads);
  torch::manual_seed(cfg.seed);
  const splits::SplitsDir sdir = splits::SplitsDir::Open(opt.splits);
  auto store = sdir.OpenStore(opt.store);
  if (store->action_dim() != cfg.step_dim()) {
    Fail("{}: the store's actions have {} dims, the config {} expects {}", store->dir().string(), store->action_dim(),
         opt.config.string(), cfg.step_dim());
  }
  const std::set<uint32_t> datasets = TrainedDatasets(*store, cfg, opt);
  const std::vector<uint64_t> train_episodes = SplitEpisodes(sdir, splits::kTrain, opt.exclude_forget);
  const std::vector<FrameExample> train = EpisodeFrames(*store, train_episodes, datasets);
  const std::vector<FrameExample> val =
      EpisodeFrames(*store, SplitEpisodes(sdir, splits::kVal, opt.exclude_forget), datasets);
  if (train.empty()) Fail("{}: the train split has no frames of the chosen datasets", opt.splits.string());

  Checkpoint ck = NewCheckpoint(cfg, *store, train_episodes, datasets, opt);
  const int vocab = ck.instruction.vocab_size() + cfg.action_bins;
  Encoders enc = EncodersFor(ck, *store);
  std::map<uint64_t, GraspTarget> grasp_targets;
  if (cfg.locate_loss > 0) {
    grasp_targets = GraspTargets(*store, train_episodes);
    if (grasp_targets.empty())
      Fail("{}: locate_loss needs tabletop episodes (scene metadata) in the train split", opt.splits.string());
    enc.grasp_targets = &grasp_targets;
  }
  SetInputStatistics(ck, *store, train, enc);
  torch::optim::AdamW optimizer(ck.model->parameters(),
                                torch::optim::AdamWOptions(cfg.lr).weight_decay(cfg.weight_decay));
  const size_t batches = (train.size() + cfg.batch_size - 1) / cfg.batch_size;
  int64_t total = static_cast<int64_t>(batches) * cfg.epochs;
  if (opt.max_steps > 0) total = std::min<int64_t>(total, opt.max_steps);
  spdlog::info(
      "train: {} frames ({} batches of {}), {} val frames, {} parameters, vocabulary {}, {} steps", train.size(),
      batches, cfg.batch_size, val.size(),
      [&] {
        int64_t n = 0;
        for (const auto& p : ck.model->parameters()) n += p.numel();
        return n;
      }(),
      vocab, total);
  const torch::Tensor soft_targets = SoftTargets(cfg, vocab);
  std::string select_dataset;
  const std::vector<sim::EvalEpisode> select =
      SelectionEpisodes(*store, sdir, datasets, cfg.select_episodes, opt.exclude_forget, &select_dataset);

  const EpochRun r =
      RunEpochs(ck, optimizer, cfg, opt, *store, train, val, enc, soft_targets, select, select_dataset, batches, total);
  LoadModuleTensors(*ck.model, r.best, "best epoch");
  ck.model->eval();

  std::vector<std::string> names;
  for (uint32_t d : datasets) names.push_back(store->manifest().datasets[d].spec.name);
  TrainRecord record;
  record.config = cfg.name;
  record.datasets = names;
  record.train_frames = train.size();
  record.val_frames = val.size();
  record.steps = r.step;
  record.best_epoch = r.best_epoch;
  record.best_val_token_acc = r.best_acc;
  record.best_val_ce = r.best_ce;
  record.selected_by = select.empty() ? "val_token_acc" : "val_tsr";
  record.train_seconds = r.train_seconds;
  record.seconds = SecondsSince(r.start);
  if (!select.empty()) record.best_val_tsr = r.best_tsr;
  record.history = r.history;
  record.splits = fs::weakly_canonical(opt.splits).string();
  record.store_content_hash = HexDigest(store->manifest().content_hash);
  record.train_data_hash = TrainingDataHash(*store, sdir, names, opt.exclude_forget);
  record.threads = torch::get_num_threads();
  record.exclude_forget = opt.exclude_forget;
  ck.info = vlaf::ToJson(record);
  SaveCheckpoint(ck, opt.out);
  return record;
}

}  // namespace vlaf::policy
