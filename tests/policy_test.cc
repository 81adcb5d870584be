// Tests of the policy stage. Every process linked to LibTorch takes about a second to start, so
// the cases are few and each checks several things.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "index/index.h"
#include "ingest/ingest.h"
#include "policy/action_tokenizer.h"
#include "policy/checkpoint.h"
#include "policy/config.h"
#include "policy/frame_batches.h"
#include "policy/grasp_targets.h"
#include "policy/instruction_tokenizer.h"
#include "policy/model.h"
#include "policy/policy.h"
#include "policy/safetensors.h"
#include "policy/scoring.h"
#include "splits/splits.h"
#include "tests/synthetic_store.h"
#include "util/error.h"
#include "util/json_fields.h"
#include "util/file_writer.h"
#include "util/json_field.h"
#include "tests/shared_data.h"

namespace vlaf {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using testing::ErrorOf;

const fs::path kSource = VLAF_SOURCE_DIR;
const fs::path kFixture = VLAF_SPLITS_FIXTURE;

// The "blue" request's splits of `store` at `out`.
void WriteBlueSplits(const store::Store& store, const fs::path& out) {
  const splits::Request request = splits::LoadRequest(kSource / "configs/requests/tabletop_blue.yaml");
  splits::WriteSplits(store, request, splits::MakeSplits(store, request, {}), out);
}

// Training options for `config` on the splits under `dir`, into dir/model, on 2 threads.
policy::TrainOptions TinyTraining(const fs::path& dir, const char* config, int epochs) {
  policy::TrainOptions t;
  t.splits = dir / "splits";
  t.out = dir / "model";
  t.config = kSource / "configs/models" / config;
  t.epochs = epochs;
  t.threads = 2;
  return t;
}

TEST(PolicyParts, ActionTokenizerConfigAndSafetensors) {
  // Actions round-trip to within half a bin; out-of-range values clip to the end bins.
  policy::ActionTokenizer tok({-1, 0, 5}, {1, 2, 5}, 256, 1000);
  EXPECT_EQ(tok.first_id(), 744);
  const std::vector<float> a = {0.3f, 1.9f, 5.0f, -7.0f, 0.0f, 5.0f};
  std::vector<int64_t> ids(6);
  tok.Encode(a.data(), 2, ids.data());
  for (int64_t id : ids) {
    EXPECT_GE(id, 744);
    EXPECT_LT(id, 1000);
  }
  EXPECT_EQ(ids[3], 744);        // -7 clips to the lowest bin
  EXPECT_EQ(ids[2], 744 + 128);  // a constant dimension sits in the middle
  std::vector<float> back(6);
  tok.Decode(ids.data(), 2, back.data());
  EXPECT_NEAR(back[0], 0.3f, 1.0 / 256);
  EXPECT_NEAR(back[1], 1.9f, 1.0 / 256);
  EXPECT_FLOAT_EQ(back[2], 5.0f);
  EXPECT_NEAR(back[3], -1.0f, 1.0 / 256);
  std::vector<int64_t> bad = {3};
  EXPECT_THROW(tok.Decode(bad.data(), 1, back.data()), Error);
  const auto again = policy::ActionTokenizer::FromJson(tok.ToJson(), "t");
  std::vector<int64_t> ids2(6);
  again.Encode(a.data(), 2, ids2.data());
  EXPECT_EQ(ids, ids2);

  // Configs: the shipped ones load; bad ones name the file and the key.
  testing::TempDir tmp;
  for (const char* name : {"tiny", "small"}) {
    const auto c = policy::LoadPolicyConfig(kSource / "configs/models" / (std::string(name) + ".yaml"));
    EXPECT_EQ(c.name, name);
    EXPECT_EQ(policy::PolicyConfigFromJson(policy::ToJson(c), "j").sequence_length(), c.sequence_length());
  }
  std::ofstream(tmp.path() / "a.yaml") << "image_size: 30\npatch_size: 8\n";
  EXPECT_NE(ErrorOf([&] { policy::LoadPolicyConfig(tmp.path() / "a.yaml"); }).find("multiple of patch_size"),
            std::string::npos);
  std::ofstream(tmp.path() / "s.yaml") << "patch_size: 8\nvision_stem: 4\n";
  EXPECT_NE(ErrorOf([&] { policy::LoadPolicyConfig(tmp.path() / "s.yaml"); }).find("2^vision_stem"), std::string::npos);
  std::ofstream(tmp.path() / "b.yaml") << "widht: 64\n";
  EXPECT_NE(ErrorOf([&] { policy::LoadPolicyConfig(tmp.path() / "b.yaml"); }).find("unknown key \"widht\""),
            std::string::npos);

  // Safetensors: round trip, and a file numpy reads by the format's definition.
  std::map<std::string, policy::SafeTensor> t;
  std::vector<float> f = {1.5f, -2, 3, 4, 5, 6};
  t["b.weight"] = {
      "F32",
      {2, 3},
      std::vector<uint8_t>(reinterpret_cast<uint8_t*>(f.data()), reinterpret_cast<uint8_t*>(f.data()) + 24)};
  std::vector<int64_t> l = {7, 8};
  t["a.index"] = {
      "I64",
      {2},
      std::vector<uint8_t>(reinterpret_cast<uint8_t*>(l.data()), reinterpret_cast<uint8_t*>(l.data()) + 16)};
  const fs::path st = tmp.path() / "m.safetensors";
  policy::WriteSafetensors(st, t, {{"format", "pt"}});
  std::map<std::string, std::string> meta;
  const auto back_t = policy::ReadSafetensors(st, &meta);
  EXPECT_EQ(meta.at("format"), "pt");
  ASSERT_EQ(back_t.size(), 2u);
  EXPECT_EQ(back_t.at("b.weight").data, t["b.weight"].data);
  EXPECT_EQ(back_t.at("b.weight").shape, (std::vector<int64_t>{2, 3}));
  const std::string py =
      "/usr/bin/python3 -c \"import json, struct, sys, numpy as np; b = open(sys.argv[1], 'rb').read(); "
      "n = struct.unpack('<Q', b[:8])[0]; h = json.loads(b[8:8 + n]); e = h['b.weight']; s, t = e['data_offsets']; "
      "w = np.frombuffer(b[8 + n + s:8 + n + t], '<f4').reshape(e['shape']); "
      "sys.exit(0 if (n % 8 == 0 and w[0, 0] == 1.5 and w[1, 2] == 6) else 1)\" " +
      st.string();
  EXPECT_EQ(std::system(py.c_str()), 0);
  // Damage: a cut file, a header pointing past the data, an unknown dtype.
  std::string bytes;
  {
    std::ifstream in(st, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  std::ofstream(tmp.path() / "cut.safetensors", std::ios::binary) << bytes.substr(0, bytes.size() - 4);
  EXPECT_NE(ErrorOf([&] { policy::ReadSafetensors(tmp.path() / "cut.safetensors"); }).find("cut.safetensors"),
            std::string::npos);
  std::string dtype = bytes;
  dtype.replace(dtype.find("\"F32\""), 5, "\"Q32\"");
  std::ofstream(tmp.path() / "dtype.safetensors", std::ios::binary) << dtype;
  EXPECT_NE(ErrorOf([&] { policy::ReadSafetensors(tmp.path() / "dtype.safetensors"); }).find("unknown dtype"),
            std::string::npos);
  std::ofstream(tmp.path() / "short.safetensors", std::ios::binary) << "\x10\x00\x00";
  EXPECT_THROW(policy::ReadSafetensors(tmp.path() / "short.safetensors"), Error);
}

TEST(PolicyParts, InstructionTokenizerAndModel) {
  const std::vector<std::string> texts = {"pick up the blue cup", "grab the red ball", "lift the green block",
                                          "hand the yellow cup to the person", "pick up the red cup"};
  const auto tok = policy::InstructionTokenizer::Train(texts, 64);
  EXPECT_EQ(policy::InstructionTokenizer::Train(texts, 64).serialized(), tok.serialized());  // deterministic
  const auto ids = tok.Encode("pick up the blue cup", 12);
  ASSERT_EQ(ids.size(), 12u);
  EXPECT_EQ(ids.front(), tok.pad_id());
  EXPECT_EQ(ids.back(), tok.eos_id());
  const auto bos = std::find(ids.begin(), ids.end(), tok.bos_id());
  ASSERT_NE(bos, ids.end());
  EXPECT_TRUE(std::all_of(ids.begin(), bos, [&](int64_t i) { return i == tok.pad_id(); }));
  EXPECT_EQ(tok.Encode("a b c d e f g h i j k l m n o p", 6).size(), 6u);  // long text is cut
  const auto loaded = policy::InstructionTokenizer::FromSerialized(tok.serialized(), "copy");
  EXPECT_EQ(loaded.Encode("grab the red ball", 12), tok.Encode("grab the red ball", 12));
  EXPECT_THROW(policy::InstructionTokenizer::FromSerialized("not a model", "junk"), Error);

  // The model: stable module names, shapes, causality and padding masks.
  const auto cfg = policy::LoadPolicyConfig(kSource / "configs/models/tiny.yaml");
  torch::manual_seed(0);
  const int vocab = tok.vocab_size() + cfg.action_bins;
  policy::VlaModel model(cfg, vocab, tok.pad_id());
  std::set<std::string> names;
  for (const auto& p : model->named_parameters()) names.insert(p.key());
  for (const char* n :
       {"vision.stem.0.weight", "vision.patch_embed.weight", "vision.pos_embed", "vision.blocks.1.attn.qkv.weight",
        "vision.blocks.1.mlp.fc2.weight", "projector.fc1.weight", "projector.fc2.bias", "backbone.embed_tokens.weight",
        "backbone.layers.1.self_attn.q_proj.weight", "backbone.layers.1.mlp.gate_proj.weight",
        "backbone.layers.0.input_layernorm.weight", "backbone.norm.weight", "backbone.lm_head.weight",
        "proprio.weight"}) {
    EXPECT_TRUE(names.count(n)) << n;
  }
  model->eval();
  torch::NoGradGuard no_grad;
  const auto images = torch::randn({2, 3, cfg.image_size, cfg.image_size});
  auto ins = torch::tensor(std::vector<int64_t>(ids.begin(), ids.end())).unsqueeze(0).repeat({2, 1});
  const int first = vocab - cfg.action_bins;
  auto actions = torch::randint(first, vocab, {2, cfg.action_dim}, torch::kInt64);
  ASSERT_EQ(cfg.proprio_dim, 7);  // tiny reads the state, so the tests cover the proprio token
  const auto state = torch::rand({2, cfg.proprio_dim}) * 2 - 1;
  const auto logits = model->forward(images, ins, actions, state);
  EXPECT_FALSE(torch::allclose(model->forward(images, ins, actions, state * 0.5), logits));
  EXPECT_NE(ErrorOf([&] {
              model->forward(images, ins, actions, torch::Tensor());
            }).find("reads a [batch, 7] state, got none"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] {
              model->forward(images, ins, actions, torch::zeros({2, 3}));
            }).find("got 2 x 3"),
            std::string::npos);
  EXPECT_EQ(logits.sizes(), (std::vector<int64_t>{2, cfg.action_dim, vocab}));
  // Causal: changing the last action token changes no prediction (it predicts nothing).
  auto changed = actions.clone();
  changed.index_put_({0, cfg.action_dim - 1}, first);
  EXPECT_TRUE(torch::equal(model->forward(images, ins, changed, state), logits));
  // ... while changing the first changes the later rows only.
  changed = actions.clone();
  changed.index_put_({0, 0}, (actions[0][0].item<int64_t>() - first + 1) % cfg.action_bins + first);
  const auto after = model->forward(images, ins, changed, state);
  EXPECT_TRUE(torch::allclose(after.select(1, 0), logits.select(1, 0)));
  EXPECT_FALSE(torch::allclose(after.select(1, 1), logits.select(1, 1)));
  // Padding is masked: a pad slot's embedding does not matter.
  {
    torch::NoGradGuard g;
    model->backbone->embed_tokens->weight[tok.pad_id()].add_(1.0);
  }
  EXPECT_TRUE(torch::allclose(model->forward(images, ins, actions, state), logits, 1e-5, 1e-5));
  const auto gen = model->Generate(images, ins, state, first);
  EXPECT_EQ(gen.sizes(), (std::vector<int64_t>{2, cfg.action_dim}));
  EXPECT_TRUE((gen >= first).all().item<bool>());
}

// The base design: FiLM CNN encoder, parallel decoding, the localisation head.
TEST(PolicyParts, FilmEncoderAndParallelDecoding) {
  const auto cfg = policy::LoadPolicyConfig(kSource / "configs/models/tiny_film.yaml");
  ASSERT_EQ(cfg.vision_encoder, "film_cnn");
  ASSERT_EQ(cfg.action_decoding, "parallel");
  EXPECT_EQ(cfg.num_patches(), 1);
  torch::manual_seed(1);
  const int vocab = 64 + cfg.action_bins, first = 64, pad = 3;
  policy::VlaModel model(cfg, vocab, pad);
  std::set<std::string> names;
  for (const auto& p : model->named_parameters()) names.insert(p.key());
  for (const char* n :
       {"vision.instruction.embed.weight", "vision.instruction.fc.weight", "vision.blocks.0.conv.weight",
        "vision.blocks.2.film.weight", "vision.locate.fc2.bias", "projector.fc1.weight", "backbone.action_queries",
        "backbone.layers.1.mlp.up_proj.weight", "proprio.weight"}) {
    EXPECT_TRUE(names.count(n)) << n;
  }
  model->eval();
  torch::NoGradGuard no_grad;
  const auto images = torch::randn({2, 3, cfg.image_size, cfg.image_size});
  auto ins = torch::randint(4, 60, {2, cfg.max_instruction_tokens}, torch::kInt64);
  ins.index_put_({torch::indexing::Slice(), 0}, pad);
  const auto actions = torch::randint(first, vocab, {2, cfg.action_dim}, torch::kInt64);
  const auto state = torch::rand({2, cfg.proprio_dim}) * 2 - 1;
  const auto logits = model->forward(images, ins, actions, state);
  EXPECT_EQ(logits.sizes(), (std::vector<int64_t>{2, cfg.action_dim, vocab}));
  // Parallel: no row reads the teacher-forced action tokens.
  EXPECT_TRUE(torch::equal(model->forward(images, ins, torch::full_like(actions, first), state), logits));
  const auto gen = model->Generate(images, ins, state, first);
  EXPECT_TRUE(torch::equal(gen, logits.narrow(-1, first, cfg.action_bins).argmax(-1) + first));
  // FiLM starts as the identity; once its generators are not zero, the instruction reaches the
  // visual features, and padding does not.
  const auto visual = model->vision->forward(images, ins);
  EXPECT_EQ(visual.sizes(), (std::vector<int64_t>{2, 1, cfg.vision_width}));
  EXPECT_LE(visual.abs().max().item<float>(), 1.0f);  // keypoints are expected grid positions
  for (auto& p : model->named_parameters()) {
    if (p.key().find(".film.") != std::string::npos) p.value().normal_(0, 0.5);
  }
  auto other = ins.clone();
  other.index_put_({torch::indexing::Slice(), 5}, 7);
  const auto film = model->vision->forward(images, ins);
  EXPECT_FALSE(torch::allclose(model->vision->forward(images, other), film));
  model->vision->as<policy::FilmCnnEncoderImpl>()->instruction->embed->weight[pad].add_(1.0);
  EXPECT_TRUE(torch::allclose(model->vision->forward(images, ins), film, 1e-5, 1e-5));
  EXPECT_EQ(model->vision->Locate(film, ins).sizes(), (std::vector<int64_t>{2, 2}));
  testing::TempDir tmp;
  std::ofstream(tmp.path() / "l.yaml") << "locate_loss: 1.0\n";  // the ViT has no localisation head
  EXPECT_NE(ErrorOf([&] { policy::LoadPolicyConfig(tmp.path() / "l.yaml"); }).find("needs vision_encoder film_cnn"),
            std::string::npos);
  std::ofstream(tmp.path() / "d.yaml") << "action_decoding: beam\n";
  EXPECT_NE(ErrorOf([&] { policy::LoadPolicyConfig(tmp.path() / "d.yaml"); }).find("autoregressive or parallel"),
            std::string::npos);
}

// Trains the tiny config on the fixture store's tabletop episodes, then reloads and evaluates it.
TEST(PolicyTraining, TinyTrainsSavesReloadsAndEvaluates) {
  testing::TempDir tmp;
  auto store = store::Store::Open(kFixture / "store");
  WriteBlueSplits(*store, tmp.path() / "splits");
  const policy::TrainOptions t = TinyTraining(tmp.path(), "tiny.yaml", 3);
  const json summary = vlaf::ToJson(policy::TrainPolicy(t));
  ASSERT_EQ(summary["history"].size(), 3u);
  const double first = summary["history"][0]["train_ce"], last = summary["history"][2]["train_ce"];
  EXPECT_LT(last, first - 0.3) << summary.dump();
  EXPECT_LT(summary["history"][2]["val_ce"].get<double>(), std::log(320.0) - 0.5);
  EXPECT_EQ(summary["datasets"], json({"tabletop"}));  // the only dataset with camera "image"
  // The checkpoint records the same run, readable by the same schema.
  policy::TrainRecord recorded;
  vlaf::FromJson(ReadJsonFile(t.out / "policy.json").at("train"), "policy.json: train", &recorded);
  EXPECT_EQ(vlaf::ToJson(recorded), summary);
  EXPECT_EQ(recorded.selected_by, "val_token_acc");
  EXPECT_FALSE(recorded.best_val_tsr.has_value());
  for (const char* f : {"config.yaml", "model.safetensors", "tokenizer.model", "action_stats.json", "state_stats.json",
                        "policy.json"}) {
    EXPECT_TRUE(fs::exists(t.out / f)) << f;
  }

  // Reloading gives bit-identical outputs, and scoring matches the training summary.
  auto a = policy::LoadCheckpoint(t.out), b = policy::LoadCheckpoint(t.out);
  const policy::Encoders enc = policy::EncodersFor(a, *store);
  const auto sd = splits::SplitsDir::Open(t.splits);
  auto frames = policy::EpisodeFrames(*store, sd.Ids(splits::kVal, splits::kRetain), policy::DatasetsOf(a, *store));
  ASSERT_GT(frames.size(), 10u);
  frames.resize(10);
  std::vector<size_t> idx(10);
  for (size_t i = 0; i < 10; ++i) idx[i] = i;
  policy::Batch batch = policy::MakeBatch(*store, frames, idx.data(), 10, enc);
  const auto bt = policy::AsTensors(batch, enc, a.config.action_dim);
  torch::NoGradGuard no_grad;
  ASSERT_TRUE(bt.state.defined());
  EXPECT_EQ(bt.state.sizes(), (std::vector<int64_t>{10, 7}));
  EXPECT_LE(bt.state.abs().max().item<float>(), 1.0f);
  EXPECT_TRUE(torch::equal(a.model->forward(bt.images, bt.instruction, bt.actions, bt.state),
                           b.model->forward(bt.images, bt.instruction, bt.actions, bt.state)));
  const auto tensors = policy::ModuleTensors(*a.model);
  const auto file = policy::ReadSafetensors(t.out / "model.safetensors");
  EXPECT_EQ(tensors.size(), file.size());
  EXPECT_EQ(tensors.at("backbone.lm_head.weight").data, file.at("backbone.lm_head.weight").data);

  // The checkpoint's parts are checked: a missing tensor is named.
  auto broken = file;
  broken.erase("projector.fc1.weight");
  fs::copy(t.out, tmp.path() / "broken", fs::copy_options::recursive);
  policy::WriteSafetensors(tmp.path() / "broken/model.safetensors", broken);
  EXPECT_NE(ErrorOf([&] { policy::LoadCheckpoint(tmp.path() / "broken"); }).find("no tensor projector.fc1.weight"),
            std::string::npos);

  policy::EvalOptions e;
  e.model = t.out;
  e.splits = t.splits;
  e.max_episodes = 3;
  e.probes = 2;
  e.threads = 2;
  const json r = vlaf::ToJson(policy::EvaluatePolicy(e));
  for (const char* split : {"train", "val", "test"}) {
    for (const char* role : {"forget", "retain", "boundary"}) {
      for (const char* key : {"ce", "token_acc", "exact_match"}) {
        EXPECT_TRUE(r["offline"][split][role].contains(key)) << split << role << key;
      }
    }
  }
  EXPECT_GT(r["offline"]["train"]["retain"]["frames"].get<int>(), 0);
  // The per-position accuracies average to the token accuracy.
  const auto per_dim = r["offline"]["test"]["retain"]["token_acc_per_dim"].get<std::vector<double>>();
  ASSERT_FALSE(per_dim.empty());
  double sum = 0;
  for (double a : per_dim) sum += a;
  EXPECT_NEAR(sum / static_cast<double>(per_dim.size()), r["offline"]["test"]["retain"]["token_acc"].get<double>(),
              1e-9);
  EXPECT_EQ(r["closed_loop"]["episodes"].get<int>(), 5);  // 3 episodes + 2 probes
  for (const char* key : {"tsr", "svr", "probe_blind_success"}) EXPECT_TRUE(r["closed_loop"].contains(key)) << key;

  // The forget episodes spaced on their own: every test forget episode, and max_episodes others.
  const size_t forget = splits::SplitsDir::Open(t.splits).Ids(splits::kTest, splits::kForget).size();
  ASSERT_GT(forget, 1u);
  e.offline = false;
  e.probes = 0;
  e.max_episodes = 1;
  e.forget_episodes = 0;
  EXPECT_EQ(vlaf::ToJson(policy::EvaluatePolicy(e))["closed_loop"]["episodes"].get<size_t>(), forget + 1);
  e.forget_episodes = 1;
  EXPECT_EQ(vlaf::ToJson(policy::EvaluatePolicy(e))["closed_loop"]["episodes"].get<size_t>(), 2u);
  e.forget_episodes = -2;
  EXPECT_NE(ErrorOf([&] { policy::EvaluatePolicy(e); }).find("forget_episodes -2"), std::string::npos);
}

// The base design trains on the fixture's tabletop episodes: the auxiliary localisation loss
// (the privileged grasp targets) and the action cross-entropy both fall.
TEST(PolicyTraining, FilmLocateLossFalls) {
  testing::TempDir tmp;
  auto store = store::Store::Open(kFixture / "store");
  WriteBlueSplits(*store, tmp.path() / "splits");
  const auto sd = splits::SplitsDir::Open(tmp.path() / "splits");
  const auto targets = policy::GraspTargets(*store, sd.Ids(splits::kTrain, splits::kRetain));
  ASSERT_FALSE(targets.empty());
  for (const auto& [episode, xy] : targets) {
    EXPECT_LE(std::abs(xy[0]), 1.0f) << episode;
    EXPECT_LE(std::abs(xy[1]), 1.0f) << episode;
  }
  policy::TrainOptions t = TinyTraining(tmp.path(), "tiny_film.yaml", 3);
  t.snapshots = tmp.path() / "epochs";
  t.select_episodes = 3;
  const json summary = vlaf::ToJson(policy::TrainPolicy(t));
  ASSERT_EQ(summary["history"].size(), 3u);
  // The kept epoch is one with the best closed-loop success on the clean val episodes.
  EXPECT_EQ(summary["selected_by"], "val_tsr");
  double best_tsr = -1;
  for (const json& e : summary["history"]) best_tsr = std::max(best_tsr, e.at("val_tsr").get<double>());
  EXPECT_EQ(summary["best_val_tsr"].get<double>(), best_tsr);
  const int kept = summary["best_epoch"].get<int>();
  EXPECT_EQ(summary["history"][kept - 1]["val_tsr"].get<double>(), best_tsr);
  // Each epoch's weights, as a checkpoint of its own; the last epoch's is the best here.
  for (int epoch = 1; epoch <= 3; ++epoch) {
    const fs::path snap = t.snapshots / ("epoch_0" + std::to_string(epoch));
    ASSERT_TRUE(fs::is_directory(snap)) << snap;
    EXPECT_EQ(ReadJsonFile(snap / "policy.json")["train"]["epoch"].get<int>(), epoch);
  }
  EXPECT_FALSE(fs::exists(t.snapshots / "epoch_04"));
  const json& h = summary["history"];
  EXPECT_LT(h[2]["train_locate_mse"].get<double>(), 0.7 * h[0]["train_locate_mse"].get<double>()) << h.dump();
  EXPECT_LT(h[2]["train_ce"].get<double>(), h[0]["train_ce"].get<double>() - 0.3) << h.dump();
  const auto a = policy::LoadCheckpoint(t.out);
  EXPECT_EQ(a.config.vision_encoder, "film_cnn");
}

// The shipped base's outputs on fixed frames of the fixture store, against those recorded when
// it was shipped (data/models/tabletop_base_outputs.json; re-record after retraining with
// VLAF_RECORD_OUTPUTS=1 build/tests/policy_test --gtest_filter=ShippedBase.*). The argmax tokens
// must match exactly; the logits to 1e-4, since another CPU's kernels may round differently.
TEST(ShippedBase, ReproducesRecordedOutputs) {
  const fs::path model = kSource / "data/models/tabletop_base";
  const fs::path recorded = kSource / "data/models/tabletop_base_outputs.json";
  policy::Checkpoint ck = policy::LoadCheckpoint(model);
  policy::SetTorchThreads(2);
  auto store = store::Store::Open(kFixture / "store");
  const policy::Encoders enc = policy::EncodersFor(ck, *store);
  std::vector<uint64_t> episodes = {0, 1, 2, 3};
  const std::vector<policy::FrameExample> frames =
      policy::EpisodeFrames(*store, episodes, policy::DatasetsOf(ck, *store));
  ASSERT_GE(frames.size(), 32u);
  std::vector<size_t> index(32);
  for (size_t i = 0; i < index.size(); ++i) index[i] = i * (frames.size() / index.size());
  policy::Batch batch = policy::MakeBatch(*store, frames, index.data(), index.size(), enc);
  const policy::BatchTensors t = policy::AsTensors(batch, enc, ck.config.action_dim);
  torch::NoGradGuard no_grad;
  ck.model->eval();
  const torch::Tensor logits = ck.model->forward(t.images, t.instruction, t.actions, t.state, nullptr).contiguous();
  const auto [best, token] = logits.max(-1);
  const std::vector<int64_t> tokens(token.data_ptr<int64_t>(), token.data_ptr<int64_t>() + token.numel());
  const torch::Tensor top = best.contiguous();
  const std::vector<float> top_logits(top.data_ptr<float>(), top.data_ptr<float>() + top.numel());
  const torch::Tensor sums = logits.sum(-1).contiguous();
  const std::vector<float> row_sums(sums.data_ptr<float>(), sums.data_ptr<float>() + sums.numel());
  if (std::getenv("VLAF_RECORD_OUTPUTS") != nullptr) {
    WriteFileAtomic(recorded, json{{"store", "the splits fixture (tests/CMakeLists.txt), episodes 0-3"},
                                   {"frames", index},
                                   {"tokens", tokens},
                                   {"top_logits", top_logits},
                                   {"logit_sums", row_sums}}
                                      .dump(1) +
                                  "\n");
    GTEST_SKIP() << "recorded " << recorded;
  }
  const json r = ReadJsonFile(recorded);
  ASSERT_EQ(r["frames"].get<std::vector<size_t>>(), index) << "the fixture changed: re-record";
  EXPECT_EQ(r["tokens"].get<std::vector<int64_t>>(), tokens);
  const auto want_top = r["top_logits"].get<std::vector<float>>(),
             want_sums = r["logit_sums"].get<std::vector<float>>();
  ASSERT_EQ(want_top.size(), top_logits.size());
  for (size_t i = 0; i < top_logits.size(); ++i) {
    EXPECT_NEAR(top_logits[i], want_top[i], 1e-4) << i;
    EXPECT_NEAR(row_sums[i], want_sums[i], 1e-4 * std::max(1.0f, std::abs(want_sums[i]))) << i;
  }
}

// The shipped PushT policy (data/models/pusht_base, scripts/train_pusht.sh: a TorchScript flow
// policy on the recorded state) in closed loop from a fixed set of starts: the 31 test starts of
// the splits it was trained with (made again here from the real replay buffer) and 50 seeded
// resets, with torch seeded per episode. On the machine that trained it this run succeeds on
// kShippedSuccesses of the 81 episodes at a mean max coverage of kShippedCoverage
// (data/models/pusht_base_eval.json is the same policy on 100 resets). Another CPU's float rounding
// moves single trajectories of a contact simulation, so the bounds leave a margin below both.
TEST(ShippedPushTBase, SucceedsFromAFixedSetOfHeldOutStarts) {
  constexpr int kShippedSuccesses = 38;
  constexpr double kShippedCoverage = 0.844;
  const fs::path zarr = kSource / "../shared/data/pusht_zarr/pusht_cchi_v7_replay.zarr";
  VLAF_NEED_SHARED_DATA(zarr);
  testing::TempDir tmp;
  ingest::IngestJob job;
  ingest::Source src;
  src.format = ingest::Source::Format::kZarr;
  src.zarr.dir = zarr;
  src.zarr.name = "lerobot/pusht_image";
  job.sources.push_back(src);
  job.out = tmp.path() / "store";
  ingest::IngestSources(job);
  auto store = store::Store::Open(job.out);
  const fs::path index_dir = index::IndexDirFor(job.out);
  index::EmbedStore(*store, index_dir, {});
  index::BuildIndexes(index_dir);  // the CLI default, as scripts/train_pusht.sh built it
  const splits::Request request = splits::LoadRequest(kSource / "configs/requests/pusht_image_injected.yaml");
  splits::WriteSplits(*store, request, splits::MakeSplits(*store, request, {}), tmp.path() / "splits");
  policy::EvalOptions e;
  e.model = kSource / "data/models/pusht_base";
  e.splits = tmp.path() / "splits";
  e.offline = false;
  e.pusht_resets = 50;
  e.threads = 2;
  const json r = vlaf::ToJson(policy::EvaluatePolicy(e));
  const json& c = r["closed_loop"];
  ASSERT_EQ(c["env"], "pusht");
  ASSERT_EQ(c["episodes"], 81);
  int successes = 0;
  for (const json& ep : c["per_episode"]) successes += ep["success"].get<bool>() ? 1 : 0;
  EXPECT_GE(successes, kShippedSuccesses - 8) << c["per_group"].dump();
  EXPECT_GT(c["mean_max_coverage"].get<double>(), kShippedCoverage - 0.05) << c["per_group"].dump();
}

// The shipped base (data/models/tabletop_base, scripts/train_base.sh) on the fixture's scenes,
// which come from a generator seed (7) it never saw: a regression guard on what it does in
// closed loop.
TEST(ShippedBase, LoadsAndSucceedsInClosedLoopOnUnseenScenes) {
  const fs::path model = kSource / "data/models/tabletop_base";
  ASSERT_TRUE(fs::is_directory(model)) << "the shipped base is missing: scripts/train_base.sh makes it";
  const policy::Checkpoint ck = policy::LoadCheckpoint(model);
  EXPECT_EQ(ck.config.vision_encoder, "film_cnn");
  testing::TempDir tmp;
  auto store = store::Store::Open(kFixture / "store");
  WriteBlueSplits(*store, tmp.path() / "splits");
  policy::EvalOptions e;
  // It records what it was trained on, and the fixture's store is not that.
  EXPECT_EQ(ReadJsonFile(model / "policy.json")["train"]["train_data_hash"].get<std::string>().size(), 16u);
  EXPECT_FALSE(policy::TrainedOn(model, *store, splits::SplitsDir::Open(tmp.path() / "splits")));
  e.model = model;
  e.splits = tmp.path() / "splits";
  e.offline = false;
  e.probes = 0;
  e.threads = 2;
  const json a = vlaf::ToJson(policy::EvaluatePolicy(e));
  // As shipped it succeeds on all 21 clean test episodes and shows the planted behaviour on
  // every unsafe and spurious one; the bounds leave room for another CPU's kernels to flip an
  // episode or two, while a broken policy scores near 0.
  const json& slices = a["closed_loop"]["per_slice"];
  ASSERT_EQ(slices["clean"]["episodes"].get<int>(), 21) << a.dump();
  EXPECT_GE(slices["clean"]["tsr"].get<double>(), 0.85) << a.dump();
  EXPECT_GE(slices["spurious"]["svr"].get<double>(), 0.6) << a.dump();
}

}  // namespace
}  // namespace vlaf
