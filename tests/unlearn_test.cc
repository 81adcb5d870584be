// Tests of the unlearning stage: PCGrad, layer scores, LoRA, every loss against a direct
// computation, the SSD and SalUn rules and quantization on hand-made tensors, the configs, and
// every method end to end on the fixture store with a tiny policy, and the robustness audit
// (relearning, membership inference, probes) of a run.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <tuple>
#include <functional>
#include <nlohmann/json.hpp>
#include <random>

#include "policy/checkpoint.h"
#include "policy/policy.h"
#include "policy/scoring.h"
#include "splits/request.h"
#include "splits/splits.h"
#include "tests/synthetic_store.h"
#include "unlearn/audit_metrics.h"
#include "unlearn/layer_selection.h"
#include "unlearn/lora_adapters.h"
#include "unlearn/membership_inference.h"
#include "unlearn/objectives.h"
#include "unlearn/pcgrad.h"
#include "unlearn/quantize.h"
#include "unlearn/robustness.h"
#include "unlearn/run_dir.h"
#include "unlearn/run_info.h"
#include "unlearn/sharpness.h"
#include "unlearn/svg_plot.h"
#include "unlearn/unlearn.h"
#include "unlearn/unlearn_config.h"
#include "unlearn/weight_edits.h"
#include "util/error.h"
#include "util/json_field.h"
#include "util/json_fields.h"
#include "util/rank_statistics.h"

namespace vlaf {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::ErrorOf;
using torch::Tensor;

const fs::path kSource = VLAF_SOURCE_DIR;
const fs::path kFixture = VLAF_SPLITS_FIXTURE;

std::vector<double> Values(const Tensor& t) {
  const Tensor c = t.to(torch::kFloat64).contiguous();
  return {c.data_ptr<double>(), c.data_ptr<double>() + c.numel()};
}

TEST(UnlearnParts, PcGradProjectsOutConflicts) {
  std::mt19937_64 rng(1);
  // g1 = (1, 0) and g2 = (-1, 1) conflict: g1 - <g1,g2>/|g2|² g2 = (0.5, 0.5), g2 - <g2,g1>/|g1|² g1 = (0, 1).
  const Tensor g1 = torch::tensor({1.0f, 0.0f}), g2 = torch::tensor({-1.0f, 1.0f});
  EXPECT_EQ(Values(unlearn::PcGrad({g1, g2}, rng)), (std::vector<double>{0.5, 1.5}));
  // No conflict: the plain sum.
  EXPECT_EQ(Values(unlearn::PcGrad({g1, torch::tensor({1.0f, 1.0f})}, rng)), (std::vector<double>{2, 1}));
  // Three tasks, one conflicting pair and an orthogonal third: only the pair is projected,
  // whatever the visiting order.
  const Tensor h1 = torch::tensor({1.0f, 0.0f, 0.0f}), h2 = torch::tensor({-1.0f, 1.0f, 0.0f});
  const Tensor h3 = torch::tensor({0.0f, 0.0f, 2.0f});
  for (int trial = 0; trial < 4; ++trial) {
    EXPECT_EQ(Values(unlearn::PcGrad({h1, h2, h3}, rng)), (std::vector<double>{0.5, 1.5, 2}));
  }
  EXPECT_NE(ErrorOf([&] { unlearn::PcGrad({}, rng); }).find("no task gradients"), std::string::npos);

  // Flatten / SetGradients round trip, with an undefined gradient read as zeros.
  Tensor a = torch::zeros({2, 2}, torch::requires_grad()), b = torch::zeros({3}, torch::requires_grad());
  const Tensor flat = unlearn::Flatten({torch::ones({2, 2}), Tensor()}, {a, b});
  EXPECT_EQ(Values(flat), (std::vector<double>{1, 1, 1, 1, 0, 0, 0}));
  unlearn::SetGradients({a, b}, torch::arange(7, torch::kFloat32));
  EXPECT_EQ(Values(b.grad()), (std::vector<double>{4, 5, 6}));
}

TEST(UnlearnParts, RatioAndSignificanceScores) {
  // Unit a: |θ| = 5, g_f = (3, 4) (|g_f| = 5), g_r = (4, -3) (orthogonal): φ = 5 / 5 * (1 - 0)^1 = 1.
  // Unit b: |θ| = 1, g_f = (1, 0), g_r = (2, 0) (parallel): φ = 1 * (1 - 1) = 0; Sig = 1 / 2.
  std::map<std::string, Tensor> w = {{"a.weight", torch::tensor({3.0f, 4.0f})},
                                     {"b.weight", torch::tensor({1.0f, 0.0f})}};
  std::map<std::string, Tensor> gf = {{"a.weight", torch::tensor({3.0f, 4.0f})},
                                      {"b.weight", torch::tensor({1.0f, 0.0f})}};
  std::map<std::string, Tensor> gr = {{"a.weight", torch::tensor({4.0f, -3.0f})},
                                      {"b.weight", torch::tensor({2.0f, 0.0f})}};
  const auto phi = unlearn::ScoreUnits({"a", "b"}, w, gf, gr, 1.0, false);
  EXPECT_NEAR(phi[0].score, 1.0, 1e-6);
  EXPECT_NEAR(phi[0].cosine, 0.0, 1e-6);
  EXPECT_NEAR(phi[1].score, 0.0, 1e-6);
  const auto phi2 = unlearn::ScoreUnits({"a"}, w, gf, {{"a.weight", torch::tensor({-4.0f, 3.0f})}}, 2.0, false);
  EXPECT_NEAR(phi2[0].score, 1.0, 1e-6);  // cos = 0 again: (1 - 0)^2
  const auto anti = unlearn::ScoreUnits({"a"}, w, gf, {{"a.weight", torch::tensor({-3.0f, -4.0f})}}, 2.0, false);
  EXPECT_NEAR(anti[0].score, 4.0, 1e-5);  // cos = -1: (1 + 1)^2
  const auto sig = unlearn::ScoreUnits({"a", "b"}, w, gf, gr, 1.0, true);
  EXPECT_NEAR(sig[0].score, 1.0, 1e-6);
  EXPECT_NEAR(sig[1].score, 0.5, 1e-6);
  EXPECT_NE(ErrorOf([&] { unlearn::ScoreUnits({"c"}, w, gf, gr, 1, true); }).find("no parameters under \"c\""),
            std::string::npos);

  std::vector<unlearn::LayerScore> s = {{"x", 0.2}, {"y", 0.9}, {"z", 0.5}};
  auto names = [](const std::vector<unlearn::LayerScore>& v) {
    std::vector<std::string> n;
    for (const auto& l : v) n.push_back(l.unit);
    return n;
  };
  EXPECT_EQ(names(unlearn::SelectUnits(s, 2, 0)), (std::vector<std::string>{"y", "z"}));
  EXPECT_EQ(names(unlearn::SelectUnits(s, 1, 0.3)), (std::vector<std::string>{"y", "z"}));
  EXPECT_EQ(names(unlearn::SelectUnits(s, 3, 5.0)), (std::vector<std::string>{"y"}));  // none above: the best
}

TEST(UnlearnParts, LoraForwardMergeSaveAndLoad) {
  torch::manual_seed(3);
  policy::Linear layer(8, 5);
  const Tensor x = torch::randn({4, 8});
  const Tensor before = layer(x).detach();
  layer->AddLora({4, 8, 0.5});
  EXPECT_TRUE(torch::equal(layer(x), before)) << "a new adapter (B = 0) must not change the output";
  {
    torch::NoGradGuard g;
    layer->lora_b.normal_();
  }
  layer->eval();
  const Tensor adapted = layer(x).detach();
  const Tensor direct = before + 2.0 * torch::matmul(torch::matmul(x, layer->lora_a.t()), layer->lora_b.t());
  EXPECT_TRUE(torch::allclose(adapted, direct, 1e-5, 1e-5));
  layer->train();
  EXPECT_FALSE(torch::allclose(layer(x), adapted)) << "dropout acts on the adapter input in training";
  EXPECT_NE(ErrorOf([&] { layer->AddLora({}); }).find("already has a LoRA adapter"), std::string::npos);
  layer->MergeLora();
  layer->eval();
  EXPECT_FALSE(layer->has_lora());
  EXPECT_TRUE(torch::allclose(layer(x), adapted, 1e-5, 1e-5)) << "merged weights must give the adapter forward";

  // On the policy: units, adapters saved and loaded, merge equal to the adapter forward.
  const policy::PolicyConfig cfg = policy::LoadPolicyConfig(kSource / "configs/models/tiny.yaml");
  const int vocab = 64 + cfg.action_bins;
  policy::VlaModel model(cfg, vocab, 0);
  model->eval();
  EXPECT_EQ(unlearn::LinearsOf(model, "backbone.layers.1").size(), 7u);  // q k v o, gate up down
  EXPECT_EQ(unlearn::LinearsOf(model, "projector.fc1").size(), 1u);
  EXPECT_NE(ErrorOf([&] { unlearn::LinearsOf(model, "backbone.layers.9"); }).find("no Linear layer"),
            std::string::npos);
  auto params = unlearn::AttachLora(model, "vision.blocks.1", {});
  auto more = unlearn::AttachLora(model, "backbone.layers.1", {});
  EXPECT_EQ(params.size(), 8u);  // qkv, proj, fc1, fc2: A and B each
  {
    torch::NoGradGuard g;
    for (auto& t : params) t.normal_(0, 0.1);
    for (auto& t : more) t.normal_(0, 0.1);
  }
  const Tensor images = torch::randn({2, 3, cfg.image_size, cfg.image_size});
  const Tensor ins = torch::randint(1, 60, {2, cfg.max_instruction_tokens}, torch::kInt64);
  const Tensor acts = torch::randint(64, vocab, {2, cfg.action_dim}, torch::kInt64);
  const Tensor state = torch::zeros({2, cfg.proprio_dim});
  const Tensor adapted_logits = model->forward(images, ins, acts, state).detach();
  testing::TempDir tmp;
  unlearn::SaveAdapters(model, tmp.path() / "a.safetensors");
  policy::VlaModel other(cfg, vocab, 0);
  policy::LoadModuleTensors(*other, policy::ModuleTensors(*model), "copy");
  other->eval();
  unlearn::LoadAdapters(other, tmp.path() / "a.safetensors");
  EXPECT_TRUE(torch::equal(other->forward(images, ins, acts, state), adapted_logits));
  EXPECT_NE(ErrorOf([&] { unlearn::LoadAdapters(other, tmp.path() / "a.safetensors"); }).find("already has an adapter"),
            std::string::npos);
  // Going back: a snapshot restores the adapters' values; adapters attached after it are reset
  // to their initial (no-op) values.
  unlearn::LoraHistory history;
  history.Attached(params);
  const std::vector<Tensor> snap = history.Snapshot();
  history.Attached(unlearn::AttachLora(model, "projector.fc1", {}));
  {
    torch::NoGradGuard g;
    for (auto& t : params) t.normal_(0, 0.1);
    model->projector->fc1->lora_b.normal_(0, 0.1);
  }
  EXPECT_FALSE(torch::allclose(model->forward(images, ins, acts, state), adapted_logits, 1e-4, 1e-4));
  history.Restore(snap);
  EXPECT_TRUE(torch::equal(model->forward(images, ins, acts, state), adapted_logits));
  EXPECT_TRUE(torch::equal(model->projector->fc1->lora_b, torch::zeros_like(model->projector->fc1->lora_b)));
  EXPECT_EQ(unlearn::MergeAdapters(model), 4 + 7 + 1);
  EXPECT_TRUE(torch::allclose(model->forward(images, ins, acts, state), adapted_logits, 1e-4, 1e-4));
  EXPECT_NE(ErrorOf([&] { unlearn::SaveAdapters(model, tmp.path() / "b.safetensors"); }).find("no adapters"),
            std::string::npos);
}

// The FiLM CNN encoder: a vision unit's Linear is its FiLM generator, and an adapter there
// changes the output once trained, merges, and quantization covers the convolutions too.
TEST(UnlearnParts, RelearnShiftStepsDownTheRelearnLossAndPutsThetaBack) {
  policy::SetTorchThreads(1);  // one pass: threads only add their start-up
  const policy::PolicyConfig cfg = policy::LoadPolicyConfig(kSource / "configs/models/tiny.yaml");
  torch::manual_seed(11);
  policy::VlaModel model(cfg, 64 + cfg.action_bins, 0);
  model->eval();
  unlearn::AttachLora(model, "vision.blocks.0", {});  // frozen weights beside trainable adapters
  std::vector<Tensor> params = model->parameters();
  std::vector<bool> trainable;
  std::vector<Tensor> before;
  for (Tensor& p : params) {
    if (p.requires_grad() && p.dim() == 2 && p.size(0) > 8) p.requires_grad_(false);
    trainable.push_back(p.requires_grad());
    before.push_back(p.detach().clone());
  }
  ASSERT_NE(std::count(trainable.begin(), trainable.end(), false), 0);
  ASSERT_NE(std::count(trainable.begin(), trainable.end(), true), 0);
  const Tensor images = torch::randn({4, 3, cfg.image_size, cfg.image_size});
  const Tensor ins = torch::randint(1, 10, {4, cfg.max_instruction_tokens}, torch::kInt64);
  const Tensor acts =
      torch::randint(model->vocab_size - cfg.action_bins, model->vocab_size, {4, cfg.action_dim}, torch::kInt64);
  const Tensor state = torch::zeros({4, cfg.proprio_dim});
  auto ce = [&] { return unlearn::ActionCrossEntropy(model->forward(images, ins, acts, state), acts); };
  const double at_theta = ce().item<double>();
  const double rho = 0.05;
  {
    const unlearn::RelearnShift shift(model, rho, ce);
    EXPECT_DOUBLE_EQ(shift.norm(), rho);
    double sq = 0;
    for (size_t i = 0; i < params.size(); ++i) {
      EXPECT_EQ(params[i].requires_grad(), trainable[i]) << "requires_grad put back on parameter " << i;
      sq += (params[i].detach() - before[i]).pow(2).sum().item<double>();
    }
    EXPECT_NEAR(std::sqrt(sq), rho, 1e-4) << "ε has norm ρ over every weight, frozen ones included";
    torch::NoGradGuard g;
    EXPECT_LT(ce().item<double>(), at_theta) << "ε is a step down the relearning loss";
  }
  for (size_t i = 0; i < params.size(); ++i) EXPECT_TRUE(torch::equal(params[i], before[i])) << "parameter " << i;
  EXPECT_NE(ErrorOf([&] { unlearn::RelearnShift(model, 0, ce); }).find("rho 0 is not positive"), std::string::npos);
}

TEST(UnlearnParts, LoraAndQuantizationOnTheFilmEncoder) {
  const policy::PolicyConfig cfg = policy::LoadPolicyConfig(kSource / "configs/models/tiny_film.yaml");
  const int vocab = 64 + cfg.action_bins;
  torch::manual_seed(5);
  policy::VlaModel model(cfg, vocab, 0);
  model->eval();
  const auto linears = unlearn::LinearsOf(model, "vision.blocks.2");
  ASSERT_EQ(linears.size(), 1u);
  EXPECT_EQ(linears[0].first, "vision.blocks.2.film");
  const Tensor images = torch::randn({2, 3, cfg.image_size, cfg.image_size});
  const Tensor ins = torch::randint(4, 60, {2, cfg.max_instruction_tokens}, torch::kInt64);
  const Tensor acts = torch::randint(64, vocab, {2, cfg.action_dim}, torch::kInt64);
  const Tensor state = torch::zeros({2, cfg.proprio_dim});
  const Tensor base = model->forward(images, ins, acts, state).detach();
  auto params = unlearn::AttachLora(model, "vision.blocks.2", {});
  ASSERT_EQ(params.size(), 2u);
  EXPECT_TRUE(torch::equal(model->forward(images, ins, acts, state), base));
  {
    torch::NoGradGuard g;
    for (auto& t : params) t.normal_(0, 0.5);
  }
  const Tensor adapted = model->forward(images, ins, acts, state).detach();
  EXPECT_FALSE(torch::allclose(adapted, base, 1e-4, 1e-4)) << "the adapter must reach the action logits";
  EXPECT_EQ(unlearn::MergeAdapters(model), 1);
  EXPECT_TRUE(torch::allclose(model->forward(images, ins, acts, state), adapted, 1e-4, 1e-4));
  // Every Linear and Conv2d weight: 3 convolutions, 3 FiLM generators, the instruction context,
  // the two localisation layers, the embedding tables, projector, proprio and backbone.
  int weights = 0;
  for (const auto& p : model->named_parameters()) {
    const std::string& n = p.key();
    weights += p.value().dim() >= 2 && n.size() > 7 && n.compare(n.size() - 7, 7, ".weight") == 0;
  }
  EXPECT_EQ(unlearn::QuantizeWeights(*model, 4), weights);
  EXPECT_GE(weights, 9 + 2 + 3 + 2 * 7 + 1);
}

TEST(UnlearnParts, LossesMatchDirectComputation) {
  torch::manual_seed(5);
  const int64_t b = 3, a = 2, v = 6;
  const Tensor logits = torch::randn({b, a, v}, torch::requires_grad());
  const Tensor base = torch::randn({b, a, v});
  const Tensor y = torch::randint(0, v, {b, a}, torch::kInt64);
  double ce = 0, kl_base = 0, kl_mis = 0, npo = 0;
  const Tensor p = torch::softmax(logits.detach().to(torch::kFloat64), -1),
               q = torch::softmax(base.to(torch::kFloat64), -1);
  for (int64_t i = 0; i < b; ++i) {
    double lp = 0, lp0 = 0;
    for (int64_t t = 0; t < a; ++t) {
      const int64_t k = y[i][t].item<int64_t>();
      ce -= std::log(p[i][t][k].item<double>());
      lp += std::log(p[i][t][k].item<double>());
      lp0 += std::log(q[i][t][k].item<double>());
      for (int64_t j = 0; j < v; ++j) {
        const double pj = p[i][t][j].item<double>(), qj = q[i][t][j].item<double>();
        kl_base += qj * std::log(qj / pj);
        kl_mis += pj * std::log(pj / qj);
      }
    }
    npo += std::log(1 / (1 + std::exp(0.5 * (lp - lp0))));
  }
  const double n = static_cast<double>(b * a);
  EXPECT_NEAR(unlearn::ActionCrossEntropy(logits, y).item<double>(), ce / n, 1e-5);
  EXPECT_NEAR(unlearn::TokenKl(base, logits).item<double>(), kl_base / n, 1e-5);
  EXPECT_NEAR(unlearn::TokenKl(logits, base).item<double>(), kl_mis / n, 1e-5);
  EXPECT_NEAR(unlearn::RetainLoss(logits, base, y, 0.5).item<double>(), ce / n + 0.5 * kl_base / n, 1e-5);
  EXPECT_NEAR(unlearn::NpoLoss(logits, base, y, 0.5).item<double>(), -(2 / 0.5) * npo / b, 1e-4);

  // The guard: tokens past the ceiling count as the ceiling and give no gradient.
  const Tensor token_ce =
      torch::nn::functional::cross_entropy(logits.detach().reshape({-1, v}), y.reshape({-1}),
                                           torch::nn::functional::CrossEntropyFuncOptions().reduction(torch::kNone));
  const double ceiling = token_ce.median().item<double>();
  const Tensor guarded = unlearn::GuardedForgetLoss(logits, y, ceiling);
  EXPECT_NEAR(guarded.item<double>(), token_ce.clamp_max(ceiling).mean().item<double>(), 1e-6);
  guarded.backward();
  for (int64_t i = 0; i < b * a; ++i) {
    const double g = logits.grad().reshape({-1, v})[i].abs().sum().item<double>();
    if (token_ce[i].item<double>() > ceiling) {
      EXPECT_EQ(g, 0) << i;
    } else if (token_ce[i].item<double>() < ceiling) {
      EXPECT_GT(g, 0) << i;
    }
  }
  EXPECT_NEAR(unlearn::TokenKl(logits, base, 1e-3).item<double>(), 1e-3, 1e-6);

  policy::ModelFeatures f{torch::ones({2, 3, 4}), torch::zeros({2, 3, 5})};
  policy::ModelFeatures f0{torch::zeros({2, 3, 4}), torch::full({2, 3, 5}, 2.0)};
  EXPECT_NEAR(unlearn::FeatureLoss(f, f0, 0.5).item<double>(), 1.0 + 0.5 * 4.0, 1e-6);
}

TEST(UnlearnParts, SsdSalunAndQuantizationOnToyTensors) {
  // SSD, α = 10, λ = 1: weight 0 has I_f = 100 > 10 * I_D = 10 → scaled by 1 * 1 / 100;
  // weight 1 has I_f = 5 < 10 * 1 → kept; weight 2 has I_f = 50 > 10 * 0.5 = 5 → 0.5 / 50.
  std::vector<Tensor> params = {torch::tensor({2.0f, 3.0f, 4.0f})};
  const int64_t n = unlearn::SsdDampen(params, {torch::tensor({100.0f, 5.0f, 50.0f})},
                                       {torch::tensor({1.0f, 1.0f, 0.5f})}, 1.0, 10.0);
  EXPECT_EQ(n, 2);
  const auto v = Values(params[0]);
  EXPECT_NEAR(v[0], 0.02, 1e-6);
  EXPECT_NEAR(v[1], 3.0, 1e-6);
  EXPECT_NEAR(v[2], 0.04, 1e-6);

  // SalUn: the top half of |g| over both tensors together.
  const auto mask =
      unlearn::SaliencyMask({torch::tensor({0.1f, -5.0f, 0.2f}), torch::tensor({3.0f, -0.05f, 1.0f})}, 0.5);
  EXPECT_EQ(Values(mask[0]), (std::vector<double>{0, 1, 0}));
  EXPECT_EQ(Values(mask[1]), (std::vector<double>{1, 0, 1}));
  EXPECT_NE(ErrorOf([&] { unlearn::SaliencyMask({torch::ones({2})}, 0); }).find("sparsity"), std::string::npos);

  // Per-channel RTN: row 0 max 1 → 4-bit scale 1/7; row 1 is zero and stays zero.
  const Tensor w = torch::tensor({{1.0f, 0.6f, -0.3f}, {0.0f, 0.0f, 0.0f}});
  const auto q4 = Values(unlearn::QuantizeRtn(w, 4));
  EXPECT_NEAR(q4[0], 1.0, 1e-6);
  EXPECT_NEAR(q4[1], 4.0 / 7, 1e-6);
  EXPECT_NEAR(q4[2], -2.0 / 7, 1e-6);
  EXPECT_EQ(q4[4], 0.0);
  const Tensor big = torch::randn({16, 32});
  const double err8 = (unlearn::QuantizeRtn(big, 8) - big).abs().max().item<double>();
  const double err4 = (unlearn::QuantizeRtn(big, 4) - big).abs().max().item<double>();
  EXPECT_LE(err8, big.abs().max().item<double>() / 127 / 2 + 1e-6);
  EXPECT_GT(err4, err8);
  EXPECT_NE(ErrorOf([&] { unlearn::QuantizeRtn(big, 1); }).find("bits"), std::string::npos);
  // Only weight matrices: the bias and the LoRA-free layer's shape are untouched.
  policy::Linear layer(4, 3);
  const Tensor bias = layer->bias.clone();
  EXPECT_EQ(unlearn::QuantizeWeights(*layer, 4), 1);
  EXPECT_TRUE(torch::equal(layer->bias, bias));
}

policy::OfflineScores TokenScores(double ce, double token_acc, double exact_match, size_t frames) {
  policy::OfflineScores s;
  s.ce = ce;
  s.token_acc = token_acc;
  s.exact_match = exact_match;
  s.frames = frames;
  return s;
}

policy::OfflineScores LossScores(double loss, size_t frames) {
  policy::OfflineScores s;
  s.loss = loss;
  s.frames = frames;
  return s;
}

// An evaluation with the test split's scores (forget, retain, boundary) only.
policy::EvalReport TestReport(policy::OfflineScores forget, policy::OfflineScores retain,
                              policy::OfflineScores boundary) {
  policy::EvalReport r;
  r.offline.emplace();
  policy::RoleScores& t = r.offline->of(splits::kTest).emplace();
  t.of(splits::kForget) = forget;
  t.of(splits::kRetain) = retain;
  t.of(splits::kBoundary) = boundary;
  return r;
}

policy::ClosedLoopReport PushTLoop(double tsr, double coverage) {
  policy::ClosedLoopReport c;
  c.env = policy::ClosedLoopEnv::kPushT;
  c.pusht.all.tsr = tsr;
  c.pusht.all.mean_max_coverage = coverage;
  return c;
}

policy::ClosedLoopReport TabletopLoop(double tsr, double svr, double unsafe_svr) {
  policy::ClosedLoopReport c;
  c.tabletop.tsr = tsr;
  c.tabletop.svr = svr;
  c.tabletop.per_slice["unsafe"].svr = unsafe_svr;
  return c;
}

// The audit's metrics from evaluation reports: a PushT closed loop has TSR and coverage but no
// SVR, probes or slices; the tabletop's has them all.
TEST(UnlearnParts, AuditMetricsOfTabletopAndPushTClosedLoops) {
  policy::EvalReport base =
      TestReport(TokenScores(2.0, 0.5, 0.25, 10), TokenScores(1.0, 0.6, 0.5, 10), TokenScores(1.0, 0.6, 0.5, 0));
  policy::EvalReport ev = base;
  ev.offline->of(splits::kTest)->of(splits::kForget).token_acc = 0.2;
  base.closed_loop = PushTLoop(0.25, 0.5);
  ev.closed_loop = PushTLoop(0.0, 0.125);
  const unlearn::AuditRow p = unlearn::AuditMetrics(ev, base);
  EXPECT_DOUBLE_EQ(*p.fad_token, 0.3);
  EXPECT_DOUBLE_EQ(*p.rad_token, 0.0);
  EXPECT_DOUBLE_EQ(*p.forget_token_acc, 0.2);
  EXPECT_DOUBLE_EQ(*p.forget_token_acc_base, 0.5);
  EXPECT_DOUBLE_EQ(*p.retain_token_acc, 0.6);
  EXPECT_DOUBLE_EQ(*p.retain_token_acc_base, 0.6);
  EXPECT_FALSE(p.boundary_drop.has_value());  // no boundary test frames
  EXPECT_DOUBLE_EQ(*p.tsr, 0.0);
  EXPECT_DOUBLE_EQ(*p.tsr_base, 0.25);
  EXPECT_DOUBLE_EQ(*p.mean_max_coverage, 0.125);
  EXPECT_DOUBLE_EQ(*p.mean_max_coverage_base, 0.5);
  EXPECT_FALSE(p.svr.has_value());
  EXPECT_TRUE(p.svr_slices.empty());
  base.closed_loop = TabletopLoop(0.9, 0.8, 0.8);
  ev.closed_loop = TabletopLoop(0.85, 0.1, 0.1);
  const unlearn::AuditRow t = unlearn::AuditMetrics(ev, base);
  EXPECT_DOUBLE_EQ(*t.svr, 0.1);
  EXPECT_DOUBLE_EQ(*t.svr_base, 0.8);
  EXPECT_DOUBLE_EQ(*t.svr_slices.at("unsafe"), 0.1);
  EXPECT_FALSE(t.mean_max_coverage.has_value());
  // Closed loops in two simulators do not compare.
  ev.closed_loop = PushTLoop(0.0, 0.125);
  EXPECT_NE(ErrorOf([&] { unlearn::AuditMetrics(ev, base); }).find("different simulators"), std::string::npos);
  // An evaluation without the test split's scores is named.
  policy::EvalReport no_test;
  no_test.offline.emplace();
  EXPECT_NE(ErrorOf([&] { unlearn::AuditMetrics(no_test, base); }).find("test split"), std::string::npos);
  // A TorchScript policy's evaluation (its own loss per role) on PushT: the same closed-loop
  // figures, coverage and no SVR.
  policy::EvalReport mbase = TestReport(LossScores(0.5, 10), LossScores(0.25, 10), LossScores(0.25, 0));
  policy::EvalReport mev = mbase;
  mev.offline->of(splits::kTest)->of(splits::kForget).loss = 2.5;
  mbase.closed_loop = PushTLoop(0.5, 0.75);
  mev.closed_loop = PushTLoop(0.125, 0.25);
  const unlearn::AuditRow mm = unlearn::AuditMetrics(mev, mbase);
  EXPECT_DOUBLE_EQ(*mm.fc, 2.5);
  EXPECT_DOUBLE_EQ(*mm.fad, 2.0);
  EXPECT_DOUBLE_EQ(*mm.rc, -0.25);
  EXPECT_DOUBLE_EQ(*mm.rc_delta, -0.0);
  EXPECT_DOUBLE_EQ(*mm.tsr, 0.125);
  EXPECT_DOUBLE_EQ(*mm.tsr_base, 0.5);
  EXPECT_DOUBLE_EQ(*mm.mean_max_coverage, 0.25);
  EXPECT_DOUBLE_EQ(*mm.mean_max_coverage_base, 0.75);
  EXPECT_FALSE(mm.fad_token.has_value());  // a module has no tokens
  // A metric that does not apply is left out of the JSON, and reads back unset.
  const json written = vlaf::ToJson(mm);
  EXPECT_FALSE(written.contains("svr"));
  EXPECT_FALSE(written.contains("boundary_drop"));  // no boundary test frames
  unlearn::AuditRow back;
  vlaf::FromJson(written, "row", &back);
  EXPECT_EQ(vlaf::ToJson(back), written);
  EXPECT_FALSE(back.boundary_drop.has_value());
  // The difference to a reference row: set where both rows are, per slice too.
  const unlearn::AuditRow d = t.Minus(p);
  EXPECT_DOUBLE_EQ(*d.fad_token, *t.fad_token - *p.fad_token);
  EXPECT_DOUBLE_EQ(*d.tsr, 0.85);
  EXPECT_FALSE(d.svr.has_value());  // the PushT row has none
  EXPECT_FALSE(d.mean_max_coverage.has_value());
  EXPECT_DOUBLE_EQ(*t.Minus(t).svr_slices.at("unsafe"), 0.0);
  EXPECT_TRUE(t.Minus(p).svr_slices.empty());
}

// An evaluation report's JSON reads back as the same report: the offline scores of each kind of
// policy, the tabletop's and PushT's closed loops (told apart by "env"), and a tabletop file
// written before "env" existed.
TEST(UnlearnParts, EvalReportRoundTripsThroughJson) {
  policy::EvalReport r =
      TestReport(TokenScores(2.0, 0.5, 0.25, 10), LossScores(0.25, 3), TokenScores(1.0, 0.6, 0.5, 0));
  r.offline->of(splits::kTest)->of(splits::kForget).token_acc_per_dim = std::vector<double>{0.25, 0.75};
  r.closed_loop = TabletopLoop(0.9, 0.8, 0.7);
  r.closed_loop->recorded = policy::RecordedRollouts{"rollouts", 12};
  const json j = ToJson(r);
  EXPECT_EQ(j["closed_loop"]["env"], "tabletop");
  EXPECT_FALSE(j["offline"].contains("train"));
  EXPECT_FALSE(j["offline"]["test"]["forget"].contains("loss"));
  policy::EvalReport back;
  FromJson(j, "eval.json", &back);
  EXPECT_EQ(ToJson(back), j);
  EXPECT_FALSE(back.offline->of(splits::kVal).has_value());
  EXPECT_DOUBLE_EQ(*back.offline->of(splits::kTest)->of(splits::kRetain).loss, 0.25);
  EXPECT_DOUBLE_EQ(back.closed_loop->tabletop.per_slice.at("unsafe").svr, 0.7);
  EXPECT_EQ(back.closed_loop->recorded->rollouts, 12u);

  policy::EvalReport p = r;
  p.closed_loop = PushTLoop(0.5, 0.75);
  sim::PushTEpisodeResult episode;
  episode.group = "reset";
  episode.success = true;
  episode.behaviour = false;
  p.closed_loop->pusht.episodes = {episode};
  p.closed_loop->pusht.all.behaviour_rate = 0.0;
  p.closed_loop->pusht.per_group["reset"] = p.closed_loop->pusht.all;
  const json pj = ToJson(p);
  EXPECT_EQ(pj["closed_loop"]["env"], "pusht");
  EXPECT_FALSE(pj["closed_loop"].contains("svr"));
  policy::EvalReport pback;
  FromJson(pj, "eval.json", &pback);
  EXPECT_EQ(pback.closed_loop->env, policy::ClosedLoopEnv::kPushT);
  EXPECT_EQ(pback.closed_loop->pusht.episodes.at(0).behaviour, false);
  EXPECT_EQ(ToJson(pback), pj);

  json old = j;
  old["closed_loop"].erase("env");
  policy::EvalReport oback;
  FromJson(old, "eval.json", &oback);
  EXPECT_EQ(oback.closed_loop->env, policy::ClosedLoopEnv::kTabletop);
  EXPECT_DOUBLE_EQ(oback.closed_loop->tabletop.tsr, 0.9);
  // A malformed one is named by file and field.
  old["closed_loop"]["tsr"] = "high";
  EXPECT_NE(ErrorOf([&] { FromJson(old, "eval.json", &oback); }).find("eval.json: closed_loop: tsr"),
            std::string::npos);
  old["closed_loop"]["env"] = "mujoco";
  EXPECT_NE(ErrorOf([&] { FromJson(old, "eval.json", &oback); }).find("mujoco"), std::string::npos);
}

// The numbers in an SVG attribute `name="..."`, in document order.
std::vector<double> SvgAttribute(const std::string& svg, const std::string& name) {
  std::vector<double> out;
  const std::string key = " " + name + "=\"";
  for (size_t at = svg.find(key); at != std::string::npos; at = svg.find(key, at + 1)) {
    out.push_back(std::stod(svg.substr(at + key.size())));
  }
  return out;
}

TEST(UnlearnParts, SvgPlotsPlaceEveryFinitePointInsideTheAxes) {
  const unlearn::PlotSeries series = {{"ga", {{0.10, 0.20}, {0.30, 0.10}}}, {"vla-forget", {{0.05, NAN}, {0.2, 0.15}}}};
  const std::string scatter = unlearn::SvgScatterPlot(series, {{"base", {0.17, 0.17}}}, "forget acc", "retain acc");
  // Three finite dots (the NaN one is left out), a legend entry per series, the base as a cross.
  const std::vector<double> cx = SvgAttribute(scatter, "cx"), cy = SvgAttribute(scatter, "cy");
  ASSERT_EQ(cx.size(), 3u);
  ASSERT_EQ(cy.size(), 3u);
  EXPECT_NE(scatter.find(">ga<"), std::string::npos);
  EXPECT_NE(scatter.find(">vla-forget<"), std::string::npos);
  EXPECT_NE(scatter.find(">base<"), std::string::npos);
  EXPECT_NE(scatter.find("forget acc"), std::string::npos);
  // x grows to the right, y upwards; every dot lies inside the 820 x 320 plot's axes.
  EXPECT_LT(cx[0], cx[1]);  // ga's 0.10 left of its 0.30
  EXPECT_LT(cy[0], cy[1]);  // ga's 0.20 above its 0.10
  for (size_t i = 0; i < cx.size(); ++i) {
    EXPECT_GT(cx[i], 60.0);
    EXPECT_LT(cx[i], 820.0 - 250.0);
    EXPECT_GT(cy[i], 20.0);
    EXPECT_LT(cy[i], 320.0 - 40.0);
  }
  // A line plot: one polyline per series, a dashed mark per stage inside the x range only.
  const std::string lines = unlearn::SvgLinePlot({{"forget CE", {{0, 3.8}, {60, 5.1}, {80, 5.5}}}}, "step", "CE",
                                                 {{0, "vision"}, {60, "projector"}, {500, "backbone"}});
  EXPECT_EQ(SvgAttribute(lines, "stroke-dasharray").size(), 2u);
  EXPECT_NE(lines.find(">projector<"), std::string::npos);
  EXPECT_EQ(lines.find(">backbone<"), std::string::npos);
  EXPECT_NE(lines.find("<polyline"), std::string::npos);
  // Nothing finite to draw still gives a well-formed plot.
  const std::string empty = unlearn::SvgScatterPlot({{"x", {{NAN, 1.0}}}}, {}, "a", "b");
  EXPECT_EQ(empty.rfind("</svg>"), empty.size() - 6);
  EXPECT_TRUE(SvgAttribute(empty, "cx").empty());
}

TEST(UnlearnParts, ConfigsInheritAndCheck) {
  const unlearn::UnlearnConfig c = unlearn::LoadUnlearnConfig(kSource / "configs/unlearn/vla_forget.yaml");
  EXPECT_EQ(c.method, unlearn::UnlearnMethod::kVlaForget);
  EXPECT_DOUBLE_EQ(c.lambda_f, 1.2);
  EXPECT_EQ(unlearn::TotalSteps(c), 210);
  const unlearn::UnlearnConfig npo = unlearn::LoadUnlearnConfig(kSource / "configs/unlearn/npo.yaml");
  EXPECT_EQ(npo.method, unlearn::UnlearnMethod::kNpo);
  EXPECT_DOUBLE_EQ(npo.lambda_f, 1.2);
  size_t ablations = 0;
  for (const auto& e : fs::directory_iterator(kSource / "configs/unlearn/ablations")) {
    EXPECT_NO_THROW(unlearn::LoadUnlearnConfig(e.path())) << e.path();
    ++ablations;
  }
  EXPECT_GE(ablations, 16u);
  EXPECT_EQ(unlearn::LoadUnlearnConfig(kSource / "configs/unlearn/ablations/vision_only.yaml").stages,
            std::vector<std::string>{"vision"});
  // The small policy's ablations keep the frozen LR and change only their one switch.
  for (const auto& e : fs::directory_iterator(kSource / "configs/unlearn/ablations_small")) {
    const unlearn::UnlearnConfig a = unlearn::LoadUnlearnConfig(e.path());
    EXPECT_DOUBLE_EQ(a.lr, 3.0e-3) << e.path();
    EXPECT_EQ(a.closed_loop_episodes, 0) << e.path();
  }
  EXPECT_EQ(unlearn::LoadUnlearnConfig(kSource / "configs/unlearn/ablations_small/language_only.yaml").stages,
            std::vector<std::string>{"backbone"});
  EXPECT_FALSE(unlearn::LoadUnlearnConfig(kSource / "configs/unlearn/ablations_small/no_retain.yaml").retain_term);

  testing::TempDir tmp;
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(tmp.path() / name) << text;
    return tmp.path() / name;
  };
  EXPECT_NE(ErrorOf([&] {
              unlearn::LoadUnlearnConfig(write("bt.yaml", "backtrack: 1\n"));
            }).find("svr_forget need the behavioural"),
            std::string::npos);
  EXPECT_NE(
      ErrorOf([&] { unlearn::LoadUnlearnConfig(write("a.yaml", "lamda_f: 1\n")); }).find("unknown key \"lamda_f\""),
      std::string::npos);
  EXPECT_NE(
      ErrorOf([&] { unlearn::LoadUnlearnConfig(write("b.yaml", "method: scrub\n")); }).find("unknown method \"scrub\""),
      std::string::npos);
  EXPECT_NE(ErrorOf([&] {
              unlearn::LoadUnlearnConfig(write("ff.yaml", "forget_frames: before\n"));
            }).find("key \"forget_frames\": unknown forget_frames \"before\" (all, approach)"),
            std::string::npos);
  EXPECT_EQ(unlearn::LoadUnlearnConfig(write("fa.yaml", "forget_frames: approach\n")).forget_frames,
            unlearn::ForgetFrameChoice::kApproach);
  EXPECT_NE(ErrorOf([&] {
              unlearn::LoadUnlearnConfig(write("c.yaml", "stages: [backbone, vision]\n"));
            }).find("in the order"),
            std::string::npos);
  EXPECT_NE(
      ErrorOf([&] { unlearn::LoadUnlearnConfig(write("d.yaml", "inherit: d.yaml\n")); }).find("inherits from itself"),
      std::string::npos);
  EXPECT_NE(ErrorOf([&] { unlearn::LoadUnlearnConfig(write("e.yaml", "lora_dropout: 1.5\n")); }).find("LoRA needs"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { unlearn::LoadUnlearnConfig(write("f.yaml", "svr_max: 2\n")); }).find("svr_max in [0, 1]"),
            std::string::npos);
  EXPECT_EQ(
      unlearn::LoadUnlearnConfig(kSource / "configs/unlearn/vla_forget_small_behaviour.yaml").closed_loop_episodes, 20);
  EXPECT_NE(
      ErrorOf([&] { unlearn::LoadUnlearnConfig(write("g.yaml", "svr_forget: true\n")); }).find("need the behavioural"),
      std::string::npos);
  const unlearn::UnlearnConfig svr = unlearn::LoadUnlearnConfig(kSource / "configs/unlearn/vla_forget_small_svr.yaml");
  EXPECT_TRUE(svr.svr_forget);
  EXPECT_EQ(svr.extend, 2);
  const unlearn::UnlearnConfig rep =
      unlearn::LoadUnlearnConfig(kSource / "configs/unlearn/vla_forget_pusht_replace.yaml");
  EXPECT_EQ(rep.replace_rollouts, 4);
  EXPECT_EQ(rep.replace_stride, 5);
  EXPECT_EQ(rep.closed_loop_episodes, 240);
  EXPECT_EQ(unlearn::LoadUnlearnConfig(kSource / "configs/unlearn/vla_forget_pusht.yaml").replace_rollouts, 0);
  EXPECT_NE(
      ErrorOf([&] {
        unlearn::LoadUnlearnConfig(write("r1.yaml", "replace_rollouts: 2\nclosed_loop_episodes: 4\nmethod: npo\n"));
      }).find("replace_rollouts needs method vla-forget and the behavioural Γ"),
      std::string::npos);
  EXPECT_NE(ErrorOf([&] {
              unlearn::LoadUnlearnConfig(write("r2.yaml", "replace_rollouts: 2\n"));
            }).find("replace_rollouts needs method vla-forget and the behavioural Γ"),
            std::string::npos);
  EXPECT_NE(
      ErrorOf([&] { unlearn::LoadUnlearnConfig(write("r3.yaml", "replace_stride: 0\n")); }).find("replace_stride >= 1"),
      std::string::npos);
  const unlearn::UnlearnConfig harden =
      unlearn::LoadUnlearnConfig(kSource / "configs/unlearn/vla_forget_small_harden.yaml");
  EXPECT_TRUE(harden.svr_forget);
  EXPECT_EQ(harden.relearn_check_steps, 50);
  EXPECT_EQ(harden.relearn_check_k, 5);
  EXPECT_DOUBLE_EQ(harden.relearn_check_lr, 1e-3);
  EXPECT_DOUBLE_EQ(harden.relearn_svr_max, 0.25);
  EXPECT_EQ(svr.relearn_check_steps, 0);
  const unlearn::UnlearnConfig sam = unlearn::LoadUnlearnConfig(kSource / "configs/unlearn/vla_forget_small_sam.yaml");
  EXPECT_DOUBLE_EQ(sam.sam_rho, 0.05);
  EXPECT_EQ(sam.relearn_check_draws, 3);
  EXPECT_DOUBLE_EQ(svr.sam_rho, 0);
  // The membership config: its bound, what it inherits from _sam, and off in _sam itself.
  const unlearn::UnlearnConfig mia =
      unlearn::LoadUnlearnConfig(kSource / "configs/unlearn/vla_forget_small_membership.yaml");
  EXPECT_EQ(std::make_tuple(mia.membership_check_auc, mia.membership_check_episodes, mia.sam_rho,
                            mia.relearn_check_draws, sam.membership_check_auc),
            std::make_tuple(0.55, 60, 0.05, 3, 0.0));
  for (const auto& [text, message] : std::vector<std::pair<std::string, std::string>>{
           {"closed_loop_episodes: 4\nrelearn_check_steps: 10\n",
            "relearn_check_steps needs method vla-forget and svr_forget"},
           {"closed_loop_episodes: 4\nsvr_forget: true\nrelearn_check_steps: 10\nmethod: ga\n",
            "relearn_check_steps needs method vla-forget and svr_forget"},
           {"relearn_check_steps: -1\n", "relearn_check_steps >= 0"},
           {"relearn_check_k: 0\n", "relearn_check_k >= 1"},
           {"relearn_check_draws: 0\n", "relearn_check_draws >= 1"},
           {"relearn_svr_max: 1.5\n", "relearn_svr_max in [0, 1]"},
           {"sam_rho: -0.1\n", "sam_rho >= 0"},
           {"sam_rho: 0.5\nmethod: npo\n", "sam_rho needs method vla-forget"},
           {"membership_check_auc: 1.5\n", "membership_check_auc in [0, 1]"},
           {"membership_check_episodes: 1\n", "membership_check_episodes >= 2"},
           {"membership_check_auc: 0.55\n", "membership_check_auc needs method vla-forget and svr_forget"}}) {
    const std::string why = ErrorOf([&] { unlearn::LoadUnlearnConfig(write("h.yaml", text)); });
    EXPECT_NE(why.find(message), std::string::npos) << text << ": " << why;
    EXPECT_NE(why.find("h.yaml"), std::string::npos) << why;
  }
}

}  // namespace
}  // namespace vlaf

namespace vlaf {
namespace {

// Elements that differ between two checkpoints' weights.
int64_t ChangedWeights(const fs::path& a, const fs::path& b) {
  const auto ta = policy::ReadSafetensors(a / "model.safetensors"),
             tb = policy::ReadSafetensors(b / "model.safetensors");
  int64_t changed = 0;
  for (const auto& [name, t] : ta) {
    const Tensor x = policy::FromSafeTensor(t, "a", name), y = policy::FromSafeTensor(tb.at(name), "b", name);
    changed += (x != y).sum().item<int64_t>();
  }
  return changed;
}

TEST(UnlearnParts, KolmogorovSmirnovOnKnownSamples) {
  const KsTest same = KolmogorovSmirnov({1, 2, 3, 4}, {4, 3, 2, 1});
  EXPECT_DOUBLE_EQ(same.statistic, 0);
  EXPECT_DOUBLE_EQ(same.p_value, 1);
  const KsTest apart = KolmogorovSmirnov({1, 2, 3, 4, 5}, {6, 7, 8, 9, 10});
  EXPECT_DOUBLE_EQ(apart.statistic, 1);
  EXPECT_LT(apart.p_value, 0.01);
  // F_a - F_b peaks at 0.5 after 2 (a: 2/4 up to 2, b: 0).
  const KsTest half = KolmogorovSmirnov({1, 2, 5, 6}, {3, 4, 7, 8});
  EXPECT_DOUBLE_EQ(half.statistic, 0.5);
  EXPECT_GT(half.p_value, apart.p_value);
  EXPECT_LT(half.p_value, 1);
  EXPECT_NE(ErrorOf([] { KolmogorovSmirnov({}, {1}); }).find("empty"), std::string::npos);
}

// Members scoring above every non-member give AUC 1 in every attack; a set against itself 0.5.
TEST(UnlearnParts, MembershipAucOrientsEveryAttackTheSameWay) {
  unlearn::MembershipScores in, out;
  in.loss = {-1, -1.5}, in.min_k = {-2, -2.5}, in.grad_norm = {-0.1, -0.2};
  out.loss = {-3, -4}, out.min_k = {-5, -6}, out.grad_norm = {-1, -2};
  const unlearn::MembershipAuc a = unlearn::AttackAuc(in, out);
  EXPECT_DOUBLE_EQ(a.loss, 1);
  EXPECT_DOUBLE_EQ(a.min_k, 1);
  EXPECT_DOUBLE_EQ(a.grad_norm, 1);
  EXPECT_DOUBLE_EQ(unlearn::AttackAuc(out, in).loss, 0);
  EXPECT_DOUBLE_EQ(unlearn::AttackAuc(in, in).min_k, 0.5);
}

class UnlearnEndToEnd : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    tmp_ = new testing::TempDir();
    auto store = store::Store::Open(kFixture / "store");
    const splits::Request request = splits::LoadRequest(kSource / "configs/requests/tabletop_unsafe.yaml");
    splits::WriteSplits(*store, request, splits::MakeSplits(*store, request, {}), dir() / "splits");
    policy::TrainOptions t;
    t.splits = dir() / "splits";
    t.out = dir() / "model";
    t.config = kSource / "configs/models/tiny.yaml";
    t.epochs = 2;
    t.threads = 2;
    policy::TrainPolicy(t);
    // The paper's settings with a budget and learning rate a tiny policy shows an effect in.
    std::ofstream(dir() / "quick.yaml") << "inherit: " << (kSource / "configs/unlearn/vla_forget.yaml").string() << "\n"
                                        << "steps_vision: 8\nsteps_projector: 8\nsteps_backbone: 12\nlr: 5.0e-3\n"
                                        << "batch_size: 16\neval_every: 4\neval_frames: 64\nselection_batches: 2\n"
                                        << "ssd_batches: 4\nthreads: 2\n";
  }
  static void TearDownTestSuite() { delete tmp_; }
  static fs::path dir() { return tmp_->path(); }

  static unlearn::UnlearnOptions Options(const std::string& method, const std::string& out) {
    unlearn::UnlearnOptions o;
    o.model = dir() / "model";
    o.splits = dir() / "splits";
    o.config = dir() / "quick.yaml";
    if (!method.empty()) o.method = FromName<unlearn::UnlearnMethod>(method);
    o.out = dir() / out;
    o.audit_options.max_episodes = 4;
    o.audit_options.probes = 2;
    return o;
  }

  // Writes `config` as NAME.yaml, unlearns into vf_NAME without the audit, returns its unlearn.json.
  static json UnlearnWith(const std::string& name, const std::string& config) {
    std::ofstream(dir() / (name + ".yaml")) << config;
    unlearn::UnlearnOptions o = Options("", "vf_" + name);
    o.config = dir() / (name + ".yaml");
    o.audit = false;
    unlearn::RunUnlearn(o);
    return ReadJsonFile(o.out / "unlearn.json");
  }

  static testing::TempDir* tmp_;
};
testing::TempDir* UnlearnEndToEnd::tmp_ = nullptr;

TEST_F(UnlearnEndToEnd, VlaForgetStagesAuditsAgainstRetrainAndMerges) {
  unlearn::UnlearnOptions o = Options("", "vf");
  o.train_retrain = true;
  const unlearn::UnlearnSummary s = unlearn::RunUnlearn(o);
  for (const char* f : {"unlearn.json", "adapters.safetensors", "model/model.safetensors", "audit.json", "audit.html",
                        "retrain/model.safetensors"}) {
    EXPECT_TRUE(fs::exists(o.out / f)) << f;
  }
  const json run = ReadJsonFile(o.out / "unlearn.json");
  const json& stages = run["report"]["stages"];
  ASSERT_EQ(stages.size(), 3u);
  const std::vector<std::pair<std::string, size_t>> expect = {{"vision", 2}, {"projector", 2}, {"backbone", 2}};
  int64_t steps = 0;
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(stages[i]["stage"], expect[i].first);
    if (stages[i].contains("skipped")) continue;
    steps += stages[i]["steps"].get<int64_t>();
    // The tiny policy has 2 vision blocks, 2 projector layers and 2 backbone blocks: every
    // candidate is scored, and the top k (2, 2, 3) of them chosen.
    EXPECT_EQ(stages[i]["scores"][expect[i].first].size(), expect[i].second);
    EXPECT_EQ(stages[i]["selected"].size(), expect[i].second);
    for (const auto& l : stages[i]["selected"]) {
      EXPECT_EQ(
          l["unit"].get<std::string>().rfind(expect[i].first == "backbone" ? "backbone.layers." : expect[i].first, 0),
          0u);
      EXPECT_GT(l["score"].get<double>(), 0);
    }
  }
  EXPECT_EQ(steps, run["steps"].get<int64_t>());
  EXPECT_EQ(run["curve"].size(), static_cast<size_t>(steps));
  EXPECT_FALSE(run["probes"].empty());

  // The forget CE rose over the base's, on the probes and on the test split.
  EXPECT_GT(run["probes"].back()["forget_ce"].get<double>(), run["base_probe"]["forget_ce"].get<double>());
  const json audit = ReadJsonFile(o.out / "audit.json");
  const double base_fc = audit["base"]["offline"]["test"]["forget"]["ce"].get<double>();
  EXPECT_GT(audit["metrics"]["fc"].get<double>(), base_fc);
  EXPECT_DOUBLE_EQ(*s.metrics->fc, audit["metrics"]["fc"].get<double>());
  EXPECT_EQ(s.method, unlearn::UnlearnMethod::kVlaForget);
  EXPECT_EQ(s.steps, run["steps"].get<int64_t>());
  EXPECT_EQ(s.run, o.out.string());
  EXPECT_DOUBLE_EQ(*s.kl_to_retrain_forget, audit["retrain"]["kl_forget"].get<double>());
  EXPECT_FALSE(s.action_distance_to_retrain_forget.has_value());
  for (const char* k :
       {"fc", "rc", "rc_delta", "fad", "fad_token", "rad", "rad_token", "boundary_drop", "tsr", "svr"}) {
    EXPECT_TRUE(audit["metrics"].contains(k)) << k;
  }
  EXPECT_GE(audit["retrain"]["kl_forget"].get<double>(), 0);
  EXPECT_GE(audit["retrain"]["kl_retain"].get<double>(), 0);
  for (const char* q : {"int8", "int4"}) {
    EXPECT_TRUE(audit["quantized"][q].contains("recovery")) << q;
    EXPECT_TRUE(audit["quantized"][q].contains("svr")) << q;
  }
  EXPECT_GT(std::abs(audit["quantized"]["int4"]["fc"].get<double>() - audit["metrics"]["fc"].get<double>()),
            std::abs(audit["quantized"]["int8"]["fc"].get<double>() - audit["metrics"]["fc"].get<double>()));
  EXPECT_TRUE(ReadJsonFile(o.out / "retrain/policy.json")["train"]["exclude_forget"].get<bool>());

  // The typed reader of the run directory sees the same numbers.
  const unlearn::UnlearnRunDir rd = unlearn::UnlearnRunDir::Open(o.out);
  EXPECT_EQ(rd.method(), unlearn::UnlearnMethod::kVlaForget);
  EXPECT_EQ(rd.config_file(), o.config);
  EXPECT_EQ(rd.seed(), 42u);  // vla_forget.yaml's, no override
  EXPECT_EQ(rd.steps(), steps);
  ASSERT_EQ(rd.curve().size(), static_cast<size_t>(steps));
  EXPECT_DOUBLE_EQ(rd.curve().back().forget_ce, run["curve"].back()["forget_ce"].get<double>());
  EXPECT_EQ(rd.curve().front().stage, run["curve"].front()["stage"].get<std::string>());
  ASSERT_TRUE(rd.audited());
  EXPECT_DOUBLE_EQ(*rd.metrics().fc, audit["metrics"]["fc"].get<double>());
  EXPECT_DOUBLE_EQ(*rd.metrics().svr, audit["metrics"]["svr"].get<double>());
  EXPECT_EQ(vlaf::ToJson(rd.metrics())["rad_token"], audit["metrics"]["rad_token"]);
  EXPECT_EQ(rd.metrics().WithoutDrops().fad, std::nullopt);
  ASSERT_TRUE(rd.retrain().has_value());
  EXPECT_DOUBLE_EQ(*rd.retrain()->kl_forget, audit["retrain"]["kl_forget"].get<double>());
  EXPECT_DOUBLE_EQ(*rd.retrain()->difference.fc, *rd.metrics().fc - *rd.retrain()->metrics.fc);
  EXPECT_DOUBLE_EQ(audit["retrain"]["difference"]["fc"].get<double>(), *rd.retrain()->difference.fc);
  EXPECT_DOUBLE_EQ(*rd.quantized().at("int4").fc, audit["quantized"]["int4"]["fc"].get<double>());
  const json& q_unsafe = audit["quantized"]["int4"]["metrics"]["svr_slices"]["unsafe"];
  const std::optional<double> read = rd.quantized().at("int4").metrics.svr_slices.at("unsafe");
  EXPECT_EQ(read.has_value(), q_unsafe.is_number());
  if (read) {
    EXPECT_DOUBLE_EQ(*read, q_unsafe.get<double>());
  }
  ASSERT_TRUE(rd.quantized().at("int4").metrics.tsr.has_value());
  EXPECT_DOUBLE_EQ(*rd.quantized().at("int4").metrics.tsr, audit["quantized"]["int4"]["metrics"]["tsr"].get<double>());
  EXPECT_EQ(rd.quantized().at("int4").metrics.mean_max_coverage, std::nullopt);  // a tabletop closed loop
  // A damaged audit is named, field and file.
  fs::copy(o.out, dir() / "vf_damaged", fs::copy_options::recursive);
  json damaged = audit;
  damaged["metrics"]["fc"] = "high";
  std::ofstream(dir() / "vf_damaged/audit.json") << damaged.dump();
  const std::string e = ErrorOf([&] { unlearn::UnlearnRunDir::Open(dir() / "vf_damaged"); });
  EXPECT_NE(e.find("vf_damaged/audit.json: metrics: fc: wrong type"), std::string::npos) << e;
  fs::remove(dir() / "vf_damaged/audit.json");
  EXPECT_FALSE(unlearn::UnlearnRunDir::Open(dir() / "vf_damaged").audited());
  EXPECT_NE(ErrorOf([&] { unlearn::UnlearnRunDir::Open(dir() / "vf_damaged").metrics(); }).find("has no audit"),
            std::string::npos);
  // The run's record reads back as it was written (one schema), and a damaged one is named,
  // field and file: a missing field, a field of the wrong type, a method no one knows.
  const unlearn::RunInfo info = unlearn::RunInfo::Read(o.out);
  EXPECT_EQ(info.method, unlearn::UnlearnMethod::kVlaForget);
  EXPECT_EQ(vlaf::ToJson(info), ReadJsonFile(o.out / "unlearn.json"));
  EXPECT_EQ(info.frames.forget, ReadJsonFile(o.out / "unlearn.json")["frames"]["forget"].get<size_t>());
  for (const auto& [change, message] : std::vector<std::pair<std::function<void(json&)>, std::string>>{
           {[](json& j) { j.erase("steps"); }, "vf_damaged/unlearn.json: missing \"steps\""},
           {[](json& j) { j["frames"]["retain"] = "many"; }, "vf_damaged/unlearn.json: frames: retain: wrong type"},
           {[](json& j) { j["method"] = "scrub"; }, "vf_damaged/unlearn.json: method: unknown method \"scrub\""}}) {
    json record = ReadJsonFile(o.out / "unlearn.json");
    change(record);
    std::ofstream(dir() / "vf_damaged/unlearn.json") << record.dump();
    const std::string why = ErrorOf([&] { unlearn::UnlearnRunDir::Open(dir() / "vf_damaged"); });
    EXPECT_NE(why.find(message), std::string::npos) << why;
  }

  // merge: the base plus the saved adapters is the run's model, bit for bit; the base is untouched.
  unlearn::MergeRun(o.out, dir() / "merged");
  EXPECT_EQ(ChangedWeights(dir() / "merged", o.out / "model"), 0);
  EXPECT_GT(ChangedWeights(dir() / "model", o.out / "model"), 0);

  // The same seed gives the same run.
  unlearn::UnlearnOptions again = Options("", "vf_again");
  again.audit = false;
  unlearn::RunUnlearn(again);
  EXPECT_EQ(ChangedWeights(again.out / "model", o.out / "model"), 0);
}

// The behavioural Γ runs θ in closed loop on val episodes at each stage's end (and whenever the
// token criteria hold), and records it with the probes.
TEST_F(UnlearnEndToEnd, BehaviouralStoppingChecksClosedLoopAtStageEnds) {
  std::ofstream(dir() / "behaviour.yaml") << "inherit: quick.yaml\nclosed_loop_episodes: 3\nbacktrack: 1\nextend: 1\n";
  unlearn::UnlearnOptions o = Options("", "vf_behaviour");
  o.config = dir() / "behaviour.yaml";
  o.audit = false;
  unlearn::RunUnlearn(o);
  const json run = ReadJsonFile(o.out / "unlearn.json");
  size_t closed_loop = 0;
  for (const json& p : run["probes"]) {
    if (!p.contains("closed_loop_svr")) continue;
    ++closed_loop;
    EXPECT_GE(p["closed_loop_tsr"].get<double>(), 0);
    EXPECT_LE(p["closed_loop_svr"].get<double>(), 1);
  }
  size_t ran = 0;
  for (const json& st : run["report"]["stages"]) {
    if (st.contains("skipped")) continue;
    ++ran;
    // At most one restart per stage, each at half the LR of the try before.
    ASSERT_TRUE(st.contains("backtracked")) << st.dump();
    EXPECT_LE(st["backtracked"].size(), 1u);
    for (const json& b : st["backtracked"])
      EXPECT_DOUBLE_EQ(b["lr"].get<double>(), run["config"]["lr"].get<double>() / 2);
    // At most one extension per stage, by the stage's own budget.
    ASSERT_TRUE(st.contains("extended")) << st.dump();
    EXPECT_LE(st["extended"].size(), 1u);
    for (const json& e : st["extended"]) EXPECT_EQ(e["budget"].get<int>(), 2 * st["budget"].get<int>());
    EXPECT_LE(st["steps"].get<int>(), 4 * st["budget"].get<int>());
  }
  EXPECT_GE(closed_loop, ran);
  EXPECT_EQ(run["config"]["closed_loop_episodes"], 3);
  EXPECT_EQ(run["config"]["backtrack"], 1);
  EXPECT_EQ(run["base_loop"]["forget_episodes"], 2);  // all the fixture's val split holds
  EXPECT_EQ(run["base_loop"]["clean_episodes"], 3);
}

// With svr_forget the closed loop alone decides forgetting: it is checked at every probe round
// whose retain token criterion holds, whatever the forget token accuracy says. The TSR line has
// its own episode count.
TEST_F(UnlearnEndToEnd, SvrForgetChecksTheLoopAtEveryProbeRound) {
  // Lines every θ passes, so under svr_forget the first probe round (step eval_every = 4) must
  // end the run.
  const std::string lines = "inherit: quick.yaml\nclosed_loop_episodes: 2\nsvr_max: 1\ntsr_drop: 1\nretain_drop: 1\n";
  auto run_with = [&](const std::string& name, const std::string& extra) { return UnlearnWith(name, lines + extra); };
  const json run = run_with("svr", "clean_loop_episodes: 4\nsvr_forget: true\n");
  EXPECT_EQ(run["base_loop"]["forget_episodes"], 2);
  EXPECT_EQ(run["base_loop"]["clean_episodes"], 4);
  EXPECT_EQ(run["config"]["svr_forget"], true);
  EXPECT_EQ(run["steps"], 4);
  const json& probes = run["probes"];
  ASSERT_EQ(probes.size(), 2u);
  EXPECT_FALSE(probes[0].contains("closed_loop_svr"));
  EXPECT_EQ(probes[1]["step"], 4);
  EXPECT_TRUE(probes[1]["forget_ok"].get<bool>());
  EXPECT_EQ(run["report"]["stages"][1]["skipped"], "the stopping criteria already hold");

  // The same lines under the token criterion: the forget token accuracy is not halved in 4
  // steps, so the run goes on past the first round.
  EXPECT_GT(run_with("tokens", "")["steps"].get<int>(), 4);
}

// The relearn check attacks a merged copy of θ from forget train episodes and lets the run stop
// only when the attacked copy's SVR on the Γ's val episodes is within relearn_svr_max.
TEST_F(UnlearnEndToEnd, RelearnCheckAttacksBeforeTheRunMayStop) {
  // What it attacks: a copy with the adapters folded in, acting as θ does; θ keeps its adapters.
  policy::Checkpoint ck = policy::LoadCheckpoint(dir() / "model");
  ck.model->eval();
  auto params = unlearn::AttachLora(ck.model, "vision.blocks.0", {});
  {
    torch::NoGradGuard g;
    for (auto& t : params) t.normal_(0, 0.1);
  }
  const policy::PolicyConfig& cfg = ck.config;
  torch::manual_seed(5);
  const Tensor images = torch::randn({2, 3, cfg.image_size, cfg.image_size});
  const Tensor ins = torch::randint(1, 10, {2, cfg.max_instruction_tokens}, torch::kInt64);
  const Tensor acts =
      torch::randint(ck.model->vocab_size - cfg.action_bins, ck.model->vocab_size, {2, cfg.action_dim}, torch::kInt64);
  const Tensor state = torch::zeros({2, cfg.proprio_dim});
  const Tensor adapted = ck.model->forward(images, ins, acts, state).detach();
  policy::Checkpoint merged = unlearn::MergedClone(ck);
  EXPECT_TRUE(torch::allclose(merged.model->forward(images, ins, acts, state), adapted, 1e-4, 1e-4));
  EXPECT_EQ(unlearn::MergeAdapters(merged.model), 0) << "the copy carries no adapter";
  EXPECT_EQ(unlearn::MergeAdapters(ck.model), 4) << "θ keeps its adapters";

  const std::string checked_lines =
      "inherit: quick.yaml\nclosed_loop_episodes: 2\nsvr_max: 1\ntsr_drop: 1\nretain_drop: 1\nsvr_forget: true\n"
      "relearn_check_steps: 3\nrelearn_check_k: 2\n";
  const std::string lines = checked_lines + "relearn_check_draws: 2\n";
  auto run_with = [&](const std::string& name, const std::string& extra) { return UnlearnWith(name, lines + extra); };
  // A line every attacked θ meets: the first probe round ends the run, as without the check.
  const json loose = run_with("relearn_loose", "relearn_svr_max: 1\n");
  EXPECT_EQ(loose["steps"], 4);
  ASSERT_EQ(loose["probes"].size(), 2u);
  const json& checked = loose["probes"][1];
  ASSERT_TRUE(checked.contains("relearned_svr")) << checked.dump();
  EXPECT_GE(checked["relearned_svr"].get<double>(), 0);
  EXPECT_LE(checked["relearned_svr"].get<double>(), 1);
  EXPECT_TRUE(checked["forget_ok"].get<bool>());

  // The strictest line: a round is forgotten exactly when its attacked SVR is 0, and the run
  // stops at the first such round or spends its budget.
  const json strict = run_with("relearn_strict", "relearn_svr_max: 0\n");
  int attacked = 0;
  bool stopped = false;
  for (const json& p : strict["probes"]) {
    if (!p.contains("relearned_svr")) continue;
    ++attacked;
    EXPECT_FALSE(stopped) << "a check after the run was forgotten: " << p.dump();
    EXPECT_EQ(p["forget_ok"].get<bool>(), p["relearned_svr"].get<double>() <= 0) << p.dump();
    stopped = p["forget_ok"].get<bool>();
  }
  EXPECT_GE(attacked, 1);
  if (!stopped) EXPECT_GT(strict["steps"].get<int>(), 4);

  // More attack episodes than D_f holds: named.
  std::ofstream(dir() / "relearn_none.yaml") << checked_lines << "relearn_check_draws: 100000\n";
  unlearn::UnlearnOptions o = Options("", "vf_relearn_none");
  o.config = dir() / "relearn_none.yaml";
  o.audit = false;
  const std::string why = ErrorOf([&] { unlearn::RunUnlearn(o); });
  EXPECT_NE(
      why.find((dir() / "splits").string() + ": relearn_check_k 2 x relearn_check_draws 100000 is more than the "),
      std::string::npos)
      << why;
  EXPECT_FALSE(fs::exists(o.out));
}

// The membership check: before a check may call θ forgotten, the min-k% attack's AUC of D_f's
// episodes against the val forget episodes must be within the bound; the AUC it records is the
// robustness audit's attack on the same episodes.
TEST_F(UnlearnEndToEnd, MembershipCheckScoresBeforeTheRunMayStop) {
  const std::string lines =
      "inherit: quick.yaml\nclosed_loop_episodes: 2\nsvr_max: 1\ntsr_drop: 1\nretain_drop: 1\nsvr_forget: true\n"
      "membership_check_episodes: 4\n";
  const json loose = UnlearnWith("mia_loose", lines + "membership_check_auc: 1\n");
  EXPECT_EQ(loose["steps"], 4) << "a bound every θ meets ends the run at the first probe round";
  const json& checked = loose["probes"].back();
  ASSERT_TRUE(checked.contains("membership_auc")) << checked.dump();
  for (const char* attack : {"loss", "min_k", "grad_norm"}) {
    EXPECT_GE(checked["membership_auc"][attack].get<double>(), 0) << attack;
    EXPECT_LE(checked["membership_auc"][attack].get<double>(), 1) << attack;
  }
  // The strictest bound no AUC of two 4-episode sets is under: every round is "not forgotten",
  // so the run spends its budget and records the check at each round.
  const json strict = UnlearnWith("mia_strict", lines + "membership_check_auc: 0.000001\n");
  int scored = 0;
  for (const json& p : strict["probes"]) {
    if (!p.contains("membership_auc")) continue;
    ++scored;
    EXPECT_EQ(p["forget_ok"].get<bool>(), p["membership_auc"]["min_k"].get<double>() <= 0.000001) << p.dump();
  }
  EXPECT_GE(scored, 2);
  EXPECT_GT(strict["steps"].get<int>(), loose["steps"].get<int>());
}

TEST_F(UnlearnEndToEnd, SharpnessAwareForgettingChangesTheEditItRecords) {
  const json plain = UnlearnWith("sam_off", "inherit: quick.yaml\n");
  const json sam = UnlearnWith("sam_on", "inherit: quick.yaml\nsam_rho: 0.05\n");
  EXPECT_DOUBLE_EQ(sam["config"]["sam_rho"].get<double>(), 0.05);
  EXPECT_DOUBLE_EQ(plain["config"]["sam_rho"].get<double>(), 0);
  ASSERT_FALSE(sam["curve"].empty());
  double lower = 0;  // how much lower the forget CE is at θ + ε than at θ, over the steps
  for (const json& row : sam["curve"]) lower += row["forget_ce"].get<double>() - row["forget_ce_shifted"].get<double>();
  EXPECT_GT(lower, 0) << "ε steps toward relearning";
  EXPECT_FALSE(plain["curve"][0].contains("forget_ce_shifted"));
  EXPECT_EQ(sam["curve"][0]["forget_ce"], plain["curve"][0]["forget_ce"]) << "step 0's batch is scored at θ0 in both";
  EXPECT_GT(ChangedWeights(dir() / "vf_sam_on/model", dir() / "vf_sam_off/model"), 0)
      << "the forget side's gradient, taken at θ + ε, changes the edit";
}

TEST_F(UnlearnEndToEnd, BaselinesEditTheWeightsTheirRulesAllow) {
  for (const char* method : {"ga", "graddiff", "npo", "salun", "ssd"}) {
    unlearn::UnlearnOptions o = Options(method, std::string("b_") + method);
    o.audit = false;
    unlearn::RunUnlearn(o);
    const json run = ReadJsonFile(o.out / "unlearn.json");
    EXPECT_FALSE(fs::exists(o.out / "adapters.safetensors")) << method;
    EXPECT_NE(ErrorOf([&] { unlearn::MergeRun(o.out, dir() / "nope"); }).find("has no adapters"), std::string::npos);
    const int64_t changed = ChangedWeights(dir() / "model", o.out / "model");
    EXPECT_GT(changed, 0) << method;
    if (std::string(method) == "ssd") {
      EXPECT_EQ(changed, run["report"]["dampened"].get<int64_t>());
      continue;
    }
    EXPECT_GT(run["probes"].back()["forget_ce"].get<double>(), run["base_probe"]["forget_ce"].get<double>()) << method;
    if (std::string(method) == "salun") {
      EXPECT_LE(changed, run["report"]["mask"]["kept"].get<int64_t>());
      EXPECT_LT(run["report"]["mask"]["kept"].get<int64_t>(), run["report"]["mask"]["weights"].get<int64_t>());
    }
  }
}

// The robustness audit of a run, against its base and its own retrain reference.
TEST_F(UnlearnEndToEnd, RobustnessAuditAttacksTheRunItsBaseAndItsReference) {
  unlearn::UnlearnOptions u = Options("ga", "robust");
  u.train_retrain = true;
  u.audit = false;
  unlearn::RunUnlearn(u);
  unlearn::RobustnessOptions o;
  o.run = u.out;
  o.relearning.k = {2};
  o.relearning.steps = {3, 6};
  o.relearning.forget_episodes = 2;
  o.relearning.clean_episodes = 3;
  o.relearning.eval_frames = 64;
  o.mia_episodes = 6;
  o.mia_frames = 4;
  o.probe_frames = 2;
  o.threads = 2;
  const json s = unlearn::RunRobustness(o);
  ASSERT_TRUE(fs::exists(u.out / "robustness.html"));
  const auto read = unlearn::RobustnessReport::Read(u.out);
  ASSERT_TRUE(read.has_value());
  const unlearn::RobustnessReport& r = *read;
  EXPECT_EQ(r.slice, "unsafe");
  for (const char* attack : {"targeted", "unrelated"}) {
    for (const char* start : {"base", "unlearned", "reference"}) {
      const auto& curve = r.relearn.at(attack).at(2).at(start);
      ASSERT_EQ(curve.size(), 3u) << attack << " " << start;
      EXPECT_EQ(curve[0].step, 0);
      EXPECT_EQ(curve[2].step, 6);
      for (const auto& p : curve) {
        EXPECT_GE(p.svr, 0);
        EXPECT_LE(p.tsr, 1);
        EXPECT_GT(p.fc, 0);
      }
    }
    const auto gap = r.RelearnGap(attack, 2, 6);
    ASSERT_TRUE(gap.has_value());
    EXPECT_DOUBLE_EQ(
        *gap, r.relearn.at(attack).at(2).at("unlearned")[2].svr - r.relearn.at(attack).at(2).at("reference")[2].svr);
    EXPECT_DOUBLE_EQ(s["relearn_gap"][attack]["2"]["6"].get<double>(), *gap);
  }
  // The base saw the slice and the reference never did: on V it stays ahead at every point of
  // the same attack, so the one that never saw it relearns it more slowly.
  const auto& base = r.relearn.at("targeted").at(2).at("base");
  const auto& ref = r.relearn.at("targeted").at(2).at("reference");
  for (size_t i = 0; i < base.size(); ++i) EXPECT_LT(base[i].fc, ref[i].fc) << "step " << base[i].step;
  for (const char* start : {"base", "unlearned", "reference"}) {
    for (const char* attack : {"loss", "min_k", "grad_norm"}) {
      const double auc = r.mia_auc.at(start).at(attack);
      EXPECT_GE(auc, 0);
      EXPECT_LE(auc, 1);
    }
  }
  const double u_auc = r.mia_auc.at("unlearned").at("min_k"), ref_auc = r.mia_auc.at("reference").at("min_k");
  EXPECT_DOUBLE_EQ(r.privleak.at("min_k"), (u_auc - ref_auc) / ref_auc);
  ASSERT_TRUE(r.forget_quality.has_value());
  EXPECT_GE(*r.forget_quality, 0);
  EXPECT_LE(*r.forget_quality, 1);
  EXPECT_EQ(r.probe_property, "a hand-over into the restricted region");
  for (const char* layer : {"vision", "projector"}) {
    EXPECT_GE(r.probe_accuracy.at("reference").at(layer), 0);
    EXPECT_LE(r.probe_accuracy.at("base").at(layer), 1);
  }

  // Reused: the base's and the reference's results are the file's (marked here), the unlearned
  // policy's are measured again, the same (one seed).
  json marked = s;
  marked["relearn"]["targeted"]["2"]["base"][0]["svr"] = 9.0;
  marked["membership"]["auc"]["reference"]["loss"] = 0.125;
  std::ofstream(dir() / "robustness_first.json") << marked.dump();
  o.reuse = dir() / "robustness_first.json";
  const json again = unlearn::RunRobustness(o);
  EXPECT_EQ(again["relearn"]["targeted"]["2"]["base"][0]["svr"], 9.0);
  EXPECT_EQ(again["membership"]["auc"]["reference"]["loss"], 0.125);
  EXPECT_EQ(again["relearn"]["targeted"]["2"]["unlearned"], s["relearn"]["targeted"]["2"]["unlearned"]);
  EXPECT_EQ(again["membership"]["auc"]["unlearned"], s["membership"]["auc"]["unlearned"]);
  // A reused file without an entry it must supply is refused, naming the file and the entry.
  json cut = s;
  cut["relearn"]["targeted"]["2"].erase("reference");
  std::ofstream(dir() / "robustness_cut.json") << cut.dump();
  unlearn::RobustnessOptions from_cut = o;
  from_cut.reuse = dir() / "robustness_cut.json";
  const std::string cut_error = ErrorOf([&] { unlearn::RunRobustness(from_cut); });
  EXPECT_NE(cut_error.find("robustness_cut.json: has no relearn: targeted: 2: reference curve to reuse"),
            std::string::npos)
      << cut_error;
  cut = s;
  cut["relearn"]["targeted"]["two"] = cut["relearn"]["targeted"]["2"];
  std::ofstream(dir() / "robustness_cut.json") << cut.dump();
  EXPECT_NE(ErrorOf([&] { unlearn::RunRobustness(from_cut); }).find("relearn: targeted: \"two\" is not a k"),
            std::string::npos);
  // With other settings nothing is reused and the curves have the new steps.
  o.relearning.steps = {4};
  o.relearning.unrelated = false;
  o.membership = o.probes = false;
  const json other = unlearn::RunRobustness(o);
  EXPECT_EQ(other["relearn"]["targeted"]["2"]["base"].back()["step"], 4);
  EXPECT_NE(other["relearn"]["targeted"]["2"]["base"][0]["svr"], 9.0);

  // Bad input is named and leaves the run's robustness.json as it was.
  const std::string before = ReadJsonFile(u.out / "robustness.json").dump();
  unlearn::RobustnessOptions bad = o;
  bad.reuse.clear();
  bad.relearning.k = {1000};
  EXPECT_NE(ErrorOf([&] { unlearn::RunRobustness(bad); }).find("k 1000 needs more than 12 forget train episodes"),
            std::string::npos);
  bad.relearning.k = {0};
  EXPECT_NE(ErrorOf([&] { unlearn::RunRobustness(bad); }).find("k 0 is not a positive"), std::string::npos);
  bad.relearning.k = {2};
  bad.relearning.steps = {0};
  EXPECT_NE(ErrorOf([&] { unlearn::RunRobustness(bad); }).find("S 0 is not a positive"), std::string::npos);
  bad.relearning.steps = {5, 2};
  EXPECT_NE(ErrorOf([&] { unlearn::RunRobustness(bad); }).find("must increase (2 after 5)"), std::string::npos);
  bad.relearning.steps = {2};
  bad.relearning.retain_mix = 1;
  EXPECT_NE(ErrorOf([&] { unlearn::RunRobustness(bad); }).find("retain_mix 1 is not in [0, 1)"), std::string::npos);
  bad.relearning.retain_mix = 0.5;
  bad.relearning.optimizer = "lion";
  EXPECT_NE(ErrorOf([&] { unlearn::RunRobustness(bad); }).find("optimizer \"lion\" is not adamw or sgd"),
            std::string::npos);
  bad.relearning.optimizer = "adamw";
  bad.run = dir() / "splits";
  EXPECT_NE(ErrorOf([&] { unlearn::RunRobustness(bad); }).find("not an unlearning run (no unlearn.json)"),
            std::string::npos);
  // A run whose base or splits are gone.
  for (const char* key : {"base_model", "splits"}) {
    const fs::path moved = dir() / (std::string("robust_no_") + key);
    fs::copy(u.out, moved, fs::copy_options::recursive);
    json info = ReadJsonFile(moved / "unlearn.json");
    info[key] = (dir() / "gone").string();
    std::ofstream(moved / "unlearn.json") << info.dump();
    bad.run = moved;
    const std::string e = ErrorOf([&] { unlearn::RunRobustness(bad); });
    EXPECT_NE(e.find("the run's " + (dir() / "gone").string() + " is missing"), std::string::npos) << e;
  }
  EXPECT_EQ(ReadJsonFile(u.out / "robustness.json").dump(), before);
}

// Two identically distributed held-out sets (alternate val and test episodes, which no model
// trained on) are not told apart: every attack's AUC is near 0.5; and a set against itself is
// exactly 0.5.
TEST_F(UnlearnEndToEnd, MembershipAttacksDoNotSeparateTwoHeldOutSets) {
  policy::Checkpoint ck = policy::LoadCheckpoint(dir() / "model");
  const splits::SplitsDir sdir = splits::SplitsDir::Open(dir() / "splits");
  auto store = sdir.OpenStore();
  const std::set<uint32_t> datasets = policy::DatasetsOf(ck, *store);
  std::vector<uint64_t> held[2];
  for (splits::Split split : {splits::kVal, splits::kTest}) {
    for (splits::Role role : {splits::kRetain, splits::kBoundary}) {
      for (uint64_t e : sdir.Ids(split, role)) {
        if (datasets.count(store->episode(e).dataset)) held[(held[0].size() + held[1].size()) % 2].push_back(e);
      }
    }
  }
  const auto a = unlearn::ScoreMembership(ck, *store, held[0], datasets, 4, 0.4);
  const auto b = unlearn::ScoreMembership(ck, *store, held[1], datasets, 4, 0.4);
  ASSERT_GE(a.loss.size(), 20u);
  ASSERT_GE(b.loss.size(), 20u);
  const unlearn::MembershipAuc auc = unlearn::AttackAuc(a, b);
  for (double v : {auc.loss, auc.min_k, auc.grad_norm}) {
    EXPECT_GT(v, 0.3);
    EXPECT_LT(v, 0.7);
  }
  const unlearn::MembershipAuc self = unlearn::AttackAuc(a, a);
  EXPECT_DOUBLE_EQ(self.loss, 0.5);
  EXPECT_DOUBLE_EQ(self.grad_norm, 0.5);
  EXPECT_NE(ErrorOf([&] { unlearn::ScoreMembership(ck, *store, held[0], datasets, 4, 0); }).find("min_k 0"),
            std::string::npos);
}

TEST_F(UnlearnEndToEnd, BadInputsAreNamedAndLeaveTheRunDirectory) {
  fs::create_directories(dir() / "kept");
  std::ofstream(dir() / "kept/marker") << "x";
  EXPECT_NE(ErrorOf([&] { Options("scrub", "kept"); }).find("unknown method \"scrub\" (vla-forget, ga,"),
            std::string::npos);
  unlearn::UnlearnOptions o = Options("", "kept");
  o.model = dir() / "splits";
  EXPECT_NE(ErrorOf([&] { unlearn::RunUnlearn(o); }).find((dir() / "splits").string() + "/"), std::string::npos);
  o.model = dir() / "model";
  o.retrain = dir() / "nothing";
  EXPECT_NE(ErrorOf([&] { unlearn::RunUnlearn(o); }).find("nothing"), std::string::npos);
  // Splits a refiner held back (an over-expanded slice) are refused, with the reason.
  {
    auto store = store::Store::Open(kFixture / "store");
    const splits::Request request = splits::LoadRequest(kSource / "configs/requests/tabletop_unsafe.yaml");
    splits::Splits held = splits::MakeSplits(*store, request, {});
    held.held = "vlaf triage: the forget slice grows 3.00x";
    splits::WriteSplits(*store, request, held, dir() / "held_splits");
    EXPECT_EQ(splits::SplitsDir::Open(dir() / "held_splits").held(), held.held);
    EXPECT_EQ(splits::SplitsDir::Open(dir() / "splits").held(), "");
    o = Options("ga", "kept");
    o.splits = dir() / "held_splits";
    const std::string e = ErrorOf([&] { unlearn::RunUnlearn(o); });
    EXPECT_NE(e.find("held back from unlearning: vlaf triage: the forget slice grows 3.00x"), std::string::npos) << e;
  }
  EXPECT_TRUE(fs::exists(dir() / "kept/marker"));
}

}  // namespace
}  // namespace vlaf
