#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <set>

#include "index/embedding_file.h"
#include "index/boundary_set.h"
#include "index/index.h"
#include "index/mismatch_pairs.h"
#include "index/instruction_embedding.h"
#include "index/trajectory_embedding.h"
#include "index/vector_index.h"
#include "ingest/ingest.h"
#include "sim/tabletop.h"
#include "store/store.h"
#include "tests/synthetic_store.h"
#include "util/error.h"

namespace vlaf {
namespace {

namespace fs = std::filesystem;

TEST(EmbeddingFile, RoundTripAndBadHeader) {
  testing::TempDir tmp;
  std::vector<float> x = {1, 2, 3, 4, 5, 6};
  index::WriteEmbeddings(tmp.path() / "a.emb", "visual", 2, 3, x.data());
  index::EmbeddingMatrix m(tmp.path() / "a.emb");
  EXPECT_EQ(m.rows(), 2u);
  EXPECT_EQ(m.dim(), 3);
  EXPECT_EQ(m.kind(), "visual");
  EXPECT_EQ(m.row(1)[2], 6.0f);
  EXPECT_EQ(fs::file_size(tmp.path() / "a.emb"), 64u + 24u);
  fs::resize_file(tmp.path() / "a.emb", 80);
  EXPECT_THROW(index::EmbeddingMatrix(tmp.path() / "a.emb"), Error);
  std::ofstream(tmp.path() / "b.emb") << "not an embedding file at all, long enough to have a header";
  EXPECT_THROW(index::EmbeddingMatrix(tmp.path() / "b.emb"), Error);
}

TEST(InstructionEmbedding, WordsAndSpellingBothCount) {
  EXPECT_EQ(index::NormalizeInstruction("  Pick up the BLUE cup!! "), "pick up the blue cup");
  index::InstructionModel model(
      {"pick up the blue cup", "grab the red ball", "lift the green block", "pick up the red cup"});
  auto a = model.Tfidf("pick up the blue cup");
  EXPECT_NEAR(index::Cosine(a, model.Tfidf("Pick up the blue cup.")), 1.0, 1e-5);
  const float same_object = index::Cosine(a, model.Tfidf("grab the blue cup"));
  const float other = index::Cosine(a, model.Tfidf("lift the green block"));
  EXPECT_GT(same_object, other);
  // An unseen misspelling still shares character n-grams.
  EXPECT_GT(index::Cosine(model.Tfidf("pick up the bleu cupp"), a), 0.3f);
  auto d1 = model.Dense("pick up the blue cup", 128), d2 = model.Dense("pick up the blue cup", 128);
  EXPECT_EQ(d1, d2);
  double norm = 0;
  for (float v : d1) norm += v * v;
  EXPECT_NEAR(norm, 1.0, 1e-5);
}

// Distinct instructions with their episode counts fit the model one string per episode does (what
// lets a million-episode store fit it from its interned strings).
TEST(InstructionEmbedding, CountsStandForRepeatedTexts) {
  const index::InstructionModel per_episode(
      {"pick up the blue cup", "pick up the blue cup", "pick up the blue cup", "grab the red ball"});
  const index::InstructionModel counted({"pick up the blue cup", "grab the red ball"}, {3.0, 1.0});
  const index::InstructionModel once({"pick up the blue cup", "grab the red ball"});
  for (const char* t : {"pick up the blue cup", "grab the red ball", "lift the green block"}) {
    EXPECT_EQ(per_episode.Dense(t, 64), counted.Dense(t, 64)) << t;
  }
  // The counts matter: "blue" is common in one and not in the other.
  EXPECT_NE(per_episode.Dense("pick up the blue cup", 64), once.Dense("pick up the blue cup", 64));
  EXPECT_THROW(index::InstructionModel({"a"}, {1.0, 2.0}), Error);
}

TEST(Trajectory, ChamferAndResampling) {
  std::vector<float> a = {0, 0, 0}, b = {1, 0, 0};
  EXPECT_DOUBLE_EQ(index::ChamferDistance(a, a), 0.0);
  EXPECT_DOUBLE_EQ(index::ChamferDistance(a, b), 2.0);
  std::vector<float> line, denser;
  for (int i = 0; i <= 10; ++i) line.insert(line.end(), {static_cast<float>(i), 0, 0});
  for (int i = 0; i <= 100; ++i) denser.insert(denser.end(), {i / 10.0f, 0, 0});
  EXPECT_LT(index::ChamferDistance(line, denser), 0.3);  // same motion, other sampling
  std::vector<float> r = index::ResamplePath(line);
  ASSERT_EQ(r.size(), static_cast<size_t>(index::kTrajectoryPoints * 3));
  EXPECT_FLOAT_EQ(r[0], 0.0f);
  EXPECT_FLOAT_EQ(r[r.size() - 3], 10.0f);
  EXPECT_NEAR(r[3], 10.0f / (index::kTrajectoryPoints - 1), 1e-5);
  EXPECT_THROW(index::ChamferDistance({}, a), Error);
}

TEST(VectorIndex, DefaultFactoriesAndSearch) {
  EXPECT_EQ(index::IvfFactory(1000, 64), "IVF31,Flat");
  EXPECT_EQ(index::IvfFactory(1000000, 64), "IVF1000,Flat");
  EXPECT_EQ(index::IvfFactory(10000000, 64), "IVF3162,SQ8");
  std::vector<float> x = {1, 0, 0, 1, 0.8f, 0.6f};
  index::VectorIndex flat("Flat", index::Metric::kInnerProduct, 3, 2, x.data());
  int64_t ids[2];
  float scores[2];
  const float q[2] = {1, 0};
  flat.Search(1, q, 2, ids, scores);
  EXPECT_EQ(ids[0], 0);
  EXPECT_EQ(ids[1], 2);
  EXPECT_FLOAT_EQ(scores[1], 0.8f);
  EXPECT_THROW(index::VectorIndex("NoSuchIndex", index::Metric::kL2, 3, 2, x.data()), Error);
}

// Unit vectors around `clusters` centres, like the embeddings of many near-identical episodes.
std::vector<float> Clustered(size_t n, int d, int clusters, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0, 1);
  std::vector<float> centres(static_cast<size_t>(clusters) * d), x(n * d);
  for (float& v : centres) v = g(rng);
  for (size_t i = 0; i < n; ++i) {
    const float* c = &centres[(rng() % clusters) * d];
    double norm = 0;
    for (int j = 0; j < d; ++j) norm += std::pow(x[i * d + j] = c[j] + 0.7f * g(rng), 2);
    for (int j = 0; j < d; ++j) x[i * d + j] /= static_cast<float>(std::sqrt(norm));
  }
  return x;
}

TEST(VectorIndex, TunesTheSmallestSettingThatMeetsTheRecallTarget) {
  const size_t n = 20000;
  const int d = 16;
  const std::vector<float> x = Clustered(n, d, 50, 3);
  index::VectorIndex ivf("IVF64,Flat", index::Metric::kInnerProduct, n, d, x.data());
  index::TuneOptions o;
  o.sample = 300;
  o.target = 0.8;
  const index::Tuning low = ivf.TuneForRecall(n, x.data(), o);
  o.target = 0.99;
  const index::Tuning high = ivf.TuneForRecall(n, x.data(), o);
  EXPECT_EQ(low.parameter, "nprobe");
  EXPECT_TRUE(low.met);
  EXPECT_TRUE(high.met);
  EXPECT_EQ(low.sample, 300u);
  EXPECT_GE(low.recall, 0.8);
  EXPECT_GE(high.recall, 0.99);
  EXPECT_LT(low.value, high.value);  // a stricter target probes more lists
  EXPECT_LE(high.value, 64);
  EXPECT_EQ(ivf.parameter_value(), high.value);
  // One step below the chosen value misses the target: it is the smallest that meets it.
  if (high.value > 1) {
    index::VectorIndex again("IVF64,Flat", index::Metric::kInnerProduct, n, d, x.data());
    o.target = std::nextafter(high.recall, 0.0);  // met by the same setting, not by less
    EXPECT_EQ(again.TuneForRecall(n, x.data(), o).value, high.value);
  }
  // Save() keeps the setting; loading does not reset it.
  testing::TempDir tmp;
  ivf.Save(tmp.path() / "ivf.faiss");
  const index::VectorIndex loaded(tmp.path() / "ivf.faiss");
  EXPECT_EQ(loaded.parameter(), "nprobe");
  EXPECT_EQ(loaded.parameter_value(), high.value);

  index::VectorIndex hnsw("HNSW16", index::Metric::kL2, 5000, d, x.data());
  o.target = 0.95;
  const index::Tuning h = hnsw.TuneForRecall(5000, x.data(), o);
  EXPECT_EQ(h.parameter, "efSearch");
  EXPECT_TRUE(h.met);
  EXPECT_GE(h.recall, 0.95);
  EXPECT_GE(h.value, 16);

  index::VectorIndex flat("Flat", index::Metric::kInnerProduct, n, d, x.data());
  const index::Tuning f = flat.TuneForRecall(n, x.data(), o);
  EXPECT_TRUE(f.parameter.empty());
  EXPECT_EQ(f.sample, 0u);
  EXPECT_DOUBLE_EQ(f.recall, 1.0);
  // Two-bit product codes have no knob and cannot reach 0.95: measured, and reported as missed.
  index::VectorIndex coarse("PQ1x2", index::Metric::kL2, n, d, x.data());
  const index::Tuning c = coarse.TuneForRecall(n, x.data(), o);
  EXPECT_TRUE(c.parameter.empty());
  EXPECT_FALSE(c.met);
  EXPECT_LT(c.recall, 0.5);

  EXPECT_THROW(ivf.TuneForRecall(n - 1, x.data(), o), Error);  // not the rows it holds
  o.target = 0;
  EXPECT_THROW(ivf.TuneForRecall(n, x.data(), o), Error);
}

// Many episodes share an instruction, so their embeddings are equal: the exact search returns 10
// of the tied rows arbitrarily, and an index that returns 10 others is just as right. Counted by
// id, the exhaustive setting scored 0.76 on a million episodes and tuning failed.
TEST(VectorIndex, TiedNeighboursCountAsFound) {
  const int d = 8;
  const size_t distinct = 20, copies = 200, n = distinct * copies;
  std::mt19937 rng(4);
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::vector<float> base(distinct * d);
  for (float& v : base) v = g(rng);
  std::vector<float> x(n * d);
  for (size_t i = 0; i < n; ++i) std::copy_n(&base[(i % distinct) * d], d, &x[i * d]);
  index::VectorIndex ivf("IVF16,Flat", index::Metric::kL2, n, d, x.data());
  index::TuneOptions o;
  o.sample = 200;
  o.target = 0.99;
  const index::Tuning t = ivf.TuneForRecall(n, x.data(), o);
  EXPECT_TRUE(t.met) << "recall " << t.recall << " at nprobe " << t.value;
  EXPECT_DOUBLE_EQ(t.recall, 1.0);
  EXPECT_EQ(t.value, 1);  // every copy of a vector sits in its list
}

// The retain-side search: only allowed rows come back, k of them however many rows are excluded,
// the same as an exact search over the allowed rows; a short bitmap is refused.
TEST(VectorIndex, SearchAmongReturnsOnlyAllowedRows) {
  const int d = 8, k = 5;
  const size_t n = 2000;
  std::mt19937 rng(9);
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::vector<float> x(n * d);
  for (float& v : x) v = g(rng);
  std::vector<uint8_t> allowed((n + 7) / 8, 0);
  std::vector<size_t> kept;
  for (size_t i = 0; i < n; i += 7) {
    allowed[i / 8] |= static_cast<uint8_t>(1u << (i % 8));
    kept.push_back(i);
  }
  for (const char* factory : {"Flat", "IVF16,Flat", "hnswlib:16"}) {
    index::VectorIndex idx(factory, index::Metric::kL2, n, d, x.data());
    if (std::string(factory) != "Flat") {
      index::TuneOptions o;
      o.target = 1.0;
      idx.TuneForRecall(n, x.data(), o);  // every list probed, or the graph searched as wide: exact
    }
    std::vector<int64_t> ids(3 * k);
    std::vector<float> dist(3 * k);
    idx.SearchAmong(3, x.data(), k, allowed, ids.data(), dist.data());
    for (int q = 0; q < 3; ++q) {
      std::vector<std::pair<float, size_t>> exact;
      for (size_t i : kept) {
        float s = 0;
        for (int j = 0; j < d; ++j) s += (x[q * d + j] - x[i * d + j]) * (x[q * d + j] - x[i * d + j]);
        exact.push_back({s, i});
      }
      std::sort(exact.begin(), exact.end());
      for (int j = 0; j < k; ++j) {
        EXPECT_EQ(ids[q * k + j] % 7, 0) << factory;
        EXPECT_EQ(ids[q * k + j], static_cast<int64_t>(exact[j].second)) << factory << " query " << q;
      }
    }
    EXPECT_THROW(idx.SearchAmong(1, x.data(), k, std::vector<uint8_t>(10), ids.data(), dist.data()), Error);
  }
}

// hnswlib's graph behind VectorIndex: tuned on efSearch, both metrics as FAISS scores them,
// saved and read back with its setting, and a damaged or mismatched file refused by name.
TEST(VectorIndex, HnswlibIndexTunesSavesAndRefusesDamage) {
  const int d = 16, k = 10;
  const size_t n = 3000;
  std::mt19937 rng(5);
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::vector<float> x(n * d);
  for (float& v : x) v = g(rng);
  for (size_t i = 0; i < n; ++i) {
    float norm = 0;
    for (int j = 0; j < d; ++j) norm += x[i * d + j] * x[i * d + j];
    for (int j = 0; j < d; ++j) x[i * d + j] /= std::sqrt(norm);
  }
  testing::TempDir tmp;
  for (auto metric : {index::Metric::kInnerProduct, index::Metric::kL2}) {
    index::VectorIndex exact("Flat", metric, n, d, x.data());
    index::VectorIndex graph("hnswlib:16", metric, n, d, x.data());
    index::TuneOptions o;
    o.target = 0.99;
    o.sample = 300;
    const index::Tuning t = graph.TuneForRecall(n, x.data(), o);
    EXPECT_EQ(t.parameter, "efSearch");
    EXPECT_TRUE(t.met) << t.recall;
    EXPECT_GE(t.recall, 0.99);
    EXPECT_GT(t.queries_per_second, 0);
    EXPECT_GT(t.exact_queries_per_second, 0);
    EXPECT_EQ(graph.parameter_value(), t.value);
    // Scores as FAISS gives them: the product itself, or the squared distance; best first.
    std::vector<int64_t> ids(k), want(k);
    std::vector<float> got(k), want_s(k);
    graph.Search(1, x.data(), k, ids.data(), got.data());
    exact.Search(1, x.data(), k, want.data(), want_s.data());
    EXPECT_EQ(ids[0], 0);
    EXPECT_NEAR(got[0], metric == index::Metric::kInnerProduct ? 1.0f : 0.0f, 1e-5);
    for (int j = 0; j < k; ++j) EXPECT_NEAR(got[j], want_s[j], 1e-4) << j;
    const fs::path path = tmp.path() / (metric == index::Metric::kL2 ? "l2.faiss" : "ip.faiss");
    graph.Save(path);
    EXPECT_TRUE(fs::exists(fs::path(path.string() + ".graph")));
    index::VectorIndex back(path);
    EXPECT_EQ(back.size(), n);
    EXPECT_EQ(back.metric(), metric);
    EXPECT_EQ(back.parameter(), "efSearch");
    EXPECT_EQ(back.parameter_value(), t.value);
    std::vector<int64_t> ids2(k);
    std::vector<float> got2(k);
    back.Search(1, x.data(), k, ids2.data(), got2.data());
    EXPECT_EQ(ids2, ids);
  }
  // A graph cut short, and a header without its graph, are refused naming the file.
  const fs::path path = tmp.path() / "ip.faiss";
  fs::resize_file(path.string() + ".graph", fs::file_size(path.string() + ".graph") - 100);
  try {
    index::VectorIndex damaged(path);
    ADD_FAILURE() << "a truncated graph was read";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("ip.faiss.graph"), std::string::npos) << e.what();
  }
  fs::remove(path.string() + ".graph");
  EXPECT_THROW(index::VectorIndex{path}, Error);
  // A header whose JSON is cut, or holds a field of the wrong type, is refused naming the file.
  for (const char* line : {"{\"dim\": 16, \"rows\"", "{\"dim\": \"sixteen\", \"rows\": 3000}",
                           "{\"dim\": 16, \"rows\": 3000, \"graph_bytes\": 1, \"links\": 16, "
                           "\"ef_construction\": 100, \"efSearch\": 16, \"metric\": \"cosine\"}"}) {
    std::ofstream(path, std::ios::trunc) << "VLAF-HNSWLIB 1\n" << line << "\n";
    try {
      index::VectorIndex bad(path);
      ADD_FAILURE() << "header " << line << " was read";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("ip.faiss: the hnswlib header (line 2)"), std::string::npos) << e.what();
    }
  }
  for (const char* bad : {"hnswlib:", "hnswlib:x", "hnswlib:2", "hnswlib:16x"}) {
    try {
      index::VectorIndex v(bad, index::Metric::kL2, n, d, x.data());
      ADD_FAILURE() << bad << " was accepted";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(bad), std::string::npos) << e.what();
    }
  }
  EXPECT_EQ(index::SplitFactories("IVF4,Flat|hnswlib:16"), (std::vector<std::string>{"IVF4,Flat", "hnswlib:16"}));
  EXPECT_THROW(index::SplitFactories("IVF4,Flat||hnswlib:16"), Error);
  EXPECT_EQ(index::CandidateFactories(50000, 64, 0.95), (std::vector<std::string>{"Flat"}));
  EXPECT_EQ(index::CandidateFactories(1000000, 64, 0.95), (std::vector<std::string>{"IVF1000,Flat", "hnswlib:16"}));
  EXPECT_EQ(index::CandidateFactories(1000000, 64, 0.99), (std::vector<std::string>{"IVF1000,Flat", "hnswlib:32"}));
}

class TabletopIndex : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    tmp_ = new testing::TempDir;
    sim::TabletopOptions o;
    o.episodes = 120;
    o.seed = 21;
    sim::GenerateTabletop(tmp_->path() / "data", o);
    ingest::RldsOptions r;
    r.dir = tmp_->path() / "data/tabletop/1.0.0";
    r.config_dir = fs::path(VLAF_SOURCE_DIR) / "configs";
    store::StoreWriter w(tmp_->path() / "store");
    ingest::IngestRlds(r, &w);
    w.Commit();
  }
  static void TearDownTestSuite() { delete tmp_; }
  static testing::TempDir* tmp_;
};
testing::TempDir* TabletopIndex::tmp_ = nullptr;

TEST_F(TabletopIndex, EmbedBuildAndSearch) {
  auto s = store::Store::Open(tmp_->path() / "store");
  const fs::path dir = index::IndexDirFor(tmp_->path() / "store");
  EXPECT_EQ(dir.filename(), "store.index");
  index::EmbedStore(*s, dir, {});
  for (const char* f : {"visual.emb", "visual_frames.emb", "instruction.emb", "trajectory.emb", "embed.json"}) {
    EXPECT_TRUE(fs::exists(dir / f)) << f;
  }
  EXPECT_EQ(index::EmbeddingMatrix(dir / "visual_frames.emb").rows(), s->num_frames());
  auto built = index::BuildIndexes(dir);
  ASSERT_EQ(built.size(), 3u);
  EXPECT_EQ(built[0].factory, "Flat");
  EXPECT_EQ(built[0].added, 120u);
  EXPECT_TRUE(built[0].tuning.parameter.empty());  // exact: nothing to tune
  // Built again over unchanged embeddings: nothing to add.
  EXPECT_EQ(index::BuildIndexes(dir)[1].added, 0u);
  // Instruction neighbours: an episode whose instruction occurs again finds it first.
  for (uint64_t e = 0; e < s->num_episodes(); ++e) {
    const std::string mine(s->str(s->episode(e).instruction));
    uint64_t twin = e;
    for (uint64_t f = 0; f < s->num_episodes(); ++f) {
      if (f != e && s->str(s->episode(f).instruction) == mine) twin = f;
    }
    if (twin == e) continue;
    auto nn = index::Neighbours(dir, "instruction", {e}, 3);
    ASSERT_FALSE(nn[0].empty());
    EXPECT_EQ(s->str(s->episode(nn[0][0].episode).instruction), mine);
    EXPECT_NEAR(nn[0][0].score, 1.0f, 1e-4);
    break;
  }
  // Visual neighbours share objects far more often than random episodes do.
  auto colours = [&](uint64_t e) {
    auto m = nlohmann::json::parse(s->episode_metadata(e));
    auto scene = nlohmann::json::parse(m["scene"].get<std::string>());
    std::set<std::string> c;
    for (const auto& o : scene["objects"]) c.insert(o["color"].get<std::string>() + o["kind"].get<std::string>());
    return c;
  };
  double near_shared = 0, random_shared = 0;
  for (uint64_t e = 0; e < 60; ++e) {
    auto nn = index::Neighbours(dir, "visual", {e}, 1);
    auto mine = colours(e), near = colours(nn[0][0].episode), rnd = colours((e * 37 + 11) % 120);
    for (const auto& c : mine) {
      near_shared += near.count(c);
      random_shared += rnd.count(c);
    }
  }
  EXPECT_GT(near_shared, 1.5 * random_shared);
}

// The blue-concept slice as the forget set, everything else as retain candidates.
void ConceptSplit(const store::Store& s, std::vector<uint64_t>* forget, std::vector<uint64_t>* retain) {
  for (uint64_t e = 0; e < s.num_episodes(); ++e) {
    (nlohmann::json::parse(s.episode_metadata(e))["concept"].get<bool>() ? forget : retain)->push_back(e);
  }
}

std::set<std::string> Words(std::string_view text) {
  std::set<std::string> w;
  std::string n = index::NormalizeInstruction(text);
  for (size_t p = 0; p < n.size();) {
    size_t q = n.find(' ', p);
    if (q == std::string::npos) q = n.size();
    std::string word = n.substr(p, q - p);
    if (word != "the" && word != "up" && word != "to") w.insert(word);
    p = q + 1;
  }
  return w;
}

TEST_F(TabletopIndex, BoundarySetAndMismatchPairs) {
  auto s = store::Store::Open(tmp_->path() / "store");
  const fs::path dir = index::IndexDirFor(tmp_->path() / "store");
  index::EmbedStore(*s, dir, {});
  index::BuildIndexes(dir);
  std::vector<uint64_t> forget, retain;
  ConceptSplit(*s, &forget, &retain);
  ASSERT_GT(forget.size(), 10u);
  index::BoundarySet set = index::BuildBoundarySet(*s, dir, forget, retain, {});
  const auto& boundary = set.members;
  ASSERT_FALSE(boundary.empty());
  std::set<uint64_t> fs_set(forget.begin(), forget.end());
  auto objects = [&](uint64_t e) {
    auto scene = nlohmann::json::parse(nlohmann::json::parse(s->episode_metadata(e))["scene"].get<std::string>());
    std::set<std::string> c;
    for (const auto& o : scene["objects"]) c.insert(o["color"].get<std::string>() + o["kind"].get<std::string>());
    return c;
  };
  auto related = [&](uint64_t a, uint64_t b) {
    auto oa = objects(a), ob = objects(b);
    auto wa = Words(s->str(s->episode(a).instruction)), wb = Words(s->str(s->episode(b).instruction));
    size_t shared = 0;
    for (const auto& o : oa) shared += ob.count(o);
    for (const auto& w : wa) shared += wb.count(w);
    return shared;
  };
  double near = 0, random = 0;
  for (const auto& m : boundary) {
    EXPECT_EQ(fs_set.count(m.episode), 0u) << m.episode;
    EXPECT_EQ(fs_set.count(m.partner), 1u);
    near += related(m.partner, m.episode);
    random += related(m.partner, retain[(m.episode * 7 + 3) % retain.size()]);
  }
  for (const auto& m : boundary) {
    if (m.channel == "visual") {
      EXPECT_GE(m.visual, set.visual_min);
    } else if (m.channel == "instruction") {
      EXPECT_GE(m.instruction, set.instruction_min);
    } else if (m.channel == "trajectory") {
      EXPECT_LE(m.trajectory, set.trajectory_max);
    }
  }
  EXPECT_GT(near, 1.5 * random) << boundary.size() << " members";
  for (size_t i = 1; i < boundary.size(); ++i) EXPECT_LT(boundary[i - 1].episode, boundary[i].episode);
  EXPECT_THROW(index::BuildBoundarySet(*s, dir, forget, forget, {}), Error);
  // Embeddings of another store version (or a killed embed) are refused, not used.
  {
    auto other = store::Store::Open(tmp_->path() / "store");
    fs::path stale = tmp_->path() / "stale.index";
    fs::copy(dir, stale, fs::copy_options::recursive | fs::copy_options::overwrite_existing);
    fs::remove(stale / "embed.json");
    EXPECT_THROW(index::BuildMismatchPairs(*other, stale, forget, retain, {}), Error);
    EXPECT_THROW(index::BuildIndexes(stale), Error);
  }

  std::map<std::string, int> retain_texts;
  for (uint64_t r : retain) retain_texts[index::NormalizeInstruction(s->str(s->episode(r).instruction))]++;
  auto pairs = index::BuildMismatchPairs(*s, dir, forget, retain, {});
  ASSERT_EQ(pairs.size(), forget.size());
  int same = 0;
  for (const auto& p : pairs) {
    EXPECT_EQ(fs_set.count(p.retain), 0u);
    const std::string ft = index::NormalizeInstruction(s->str(s->episode(p.forget).instruction));
    if (retain_texts.count(ft)) {
      ++same;
      EXPECT_EQ(p.reason, "same instruction");
      EXPECT_EQ(index::NormalizeInstruction(s->str(s->episode(p.retain).instruction)), ft);
    } else {
      EXPECT_EQ(p.reason, "closest instruction-scene pair");
    }
  }
  index::MismatchOptions one;
  one.one_to_one = true;
  auto unique = index::BuildMismatchPairs(*s, dir, forget, retain, one);
  std::set<uint64_t> used;
  for (const auto& p : unique) EXPECT_TRUE(used.insert(p.retain).second) << p.retain;
  EXPECT_EQ(unique.size(), forget.size());
}

TEST_F(TabletopIndex, PlantedCopiesOfForgetEpisodesAreAllReported) {
  // A second dataset holding the same episodes under another name.
  const fs::path copy = tmp_->path() / "copy/tabletop_copy/1.0.0";
  fs::create_directories(copy);
  for (const auto& e : fs::directory_iterator(tmp_->path() / "data/tabletop/1.0.0")) {
    std::string name = e.path().filename().string();
    if (name.rfind("tabletop-", 0) == 0) name = "tabletop_copy-" + name.substr(9);
    fs::copy_file(e.path(), copy / name);
  }
  {
    std::ifstream in(copy / "dataset_info.json");
    auto info = nlohmann::json::parse(in);
    info["name"] = "tabletop_copy";
    std::ofstream(copy / "dataset_info.json") << info.dump();
  }
  const fs::path dup = tmp_->path() / "dup";
  {
    auto base = store::Store::Open(tmp_->path() / "store");
    store::StoreWriter w(dup, base.get());
    ingest::RldsOptions r;
    r.dir = copy;
    r.config_dir = fs::path(VLAF_SOURCE_DIR) / "configs";
    ingest::IngestRlds(r, &w);  // no config: inferred
    w.Commit();
  }
  auto s = store::Store::Open(dup);
  ASSERT_EQ(s->num_episodes(), 240u);
  const fs::path dir = index::IndexDirFor(dup);
  index::EmbedStore(*s, dir, {});
  index::BuildIndexes(dir);
  EXPECT_EQ(index::ExactDuplicates(*s).size(), 120u);
  std::vector<uint64_t> forget, retain;
  for (uint64_t e = 0; e < 240; ++e) {
    const bool blue = nlohmann::json::parse(s->episode_metadata(e))["concept"].get<bool>();
    (e < 120 && blue ? forget : retain).push_back(e);
  }
  auto leaks = index::FindLeaks(*s, dir, forget, retain);
  std::set<std::pair<uint64_t, uint64_t>> found;
  for (const auto& d : leaks) found.insert({d.forget, d.copy});
  for (uint64_t f : forget) EXPECT_TRUE(found.count({f, f + 120})) << "copy of " << f << " missed";
}

TEST(Duplicates, SameContentHashIsReported) {
  testing::TempDir tmp;
  std::mt19937_64 rng(1);
  store::EpisodeData e = testing::MakeEpisode(testing::SpecA(), 5, 0, rng);
  store::EpisodeData other = testing::MakeEpisode(testing::SpecA(), 5, 1, rng);
  {
    store::StoreWriter w(tmp.path() / "s");
    uint32_t d = w.AddDataset(testing::SpecA());
    w.AddEpisode(d, e);
    w.AddEpisode(d, other);
    e.source_record = 7;  // the same content from another record is still a duplicate
    w.AddEpisode(d, e);
    w.Commit();
  }
  auto s = store::Store::Open(tmp.path() / "s");
  auto groups = index::ExactDuplicates(*s);
  ASSERT_EQ(groups.size(), 1u);
  EXPECT_EQ(groups[0], (std::vector<uint64_t>{0, 2}));
}

TEST_F(TabletopIndex, BuildTunesAndRecordsTheSettingAndRefusesAnUnreachableTarget) {
  auto s = store::Store::Open(tmp_->path() / "store");
  testing::TempDir tmp;
  const fs::path dir = tmp.path() / "store.index";
  index::EmbedStore(*s, dir, {});
  index::IndexBuildOptions o;
  o.factory = "IVF4,Flat";
  o.tune.target = 0.9;
  const auto built = index::BuildIndexes(dir, o);
  ASSERT_EQ(built.size(), 3u);
  for (const auto& b : built) {
    EXPECT_EQ(b.tuning.parameter, "nprobe") << b.channel;
    EXPECT_TRUE(b.tuning.met) << b.channel;
    EXPECT_EQ(b.tuning.sample, 120u) << b.channel;  // fewer rows than the sample: all of them
    std::ifstream in(dir / (b.channel + ".faiss.json"));
    const nlohmann::json meta = nlohmann::json::parse(in);
    EXPECT_EQ(meta["tuning"]["nprobe"].get<int>(), b.tuning.value) << b.channel;
    EXPECT_DOUBLE_EQ(meta["tuning"]["recall"].get<double>(), b.tuning.recall) << b.channel;
    EXPECT_EQ(index::VectorIndex(dir / (b.channel + ".faiss")).parameter_value(), b.tuning.value) << b.channel;
  }
  // A factory that cannot reach the target is refused by name, and the index built before stays.
  std::ifstream before_in(dir / "visual.faiss", std::ios::binary);
  const std::string before((std::istreambuf_iterator<char>(before_in)), {});
  o.factory = "PQ1x2";
  o.tune.target = 0.99;
  try {
    index::BuildIndexes(dir, o);
    ADD_FAILURE() << "an unreachable recall target was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("PQ1x2 reaches recall@10"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("below the target 0.99"), std::string::npos) << e.what();
  }
  std::ifstream after_in(dir / "visual.faiss", std::ios::binary);
  EXPECT_EQ(std::string((std::istreambuf_iterator<char>(after_in)), {}), before);
}

// Several candidates: each is built and tuned, the fastest at the target is kept and recorded
// beside the others' measurements; a second build over the same rows extends the kept one.
TEST_F(TabletopIndex, BuildChoosesTheFastestCandidateAtTheTarget) {
  auto s = store::Store::Open(tmp_->path() / "store");
  testing::TempDir tmp;
  const fs::path dir = tmp.path() / "store.index";
  index::EmbedStore(*s, dir, {});
  index::IndexBuildOptions o;
  o.factory = "IVF4,Flat|hnswlib:8";
  o.tune.target = 0.9;
  const auto built = index::BuildIndexes(dir, o);
  ASSERT_EQ(built.size(), 3u);
  for (const auto& b : built) {
    ASSERT_GE(b.candidates.size(), 2u) << b.channel;
    EXPECT_EQ(b.candidates[0].factory, "IVF4,Flat");
    EXPECT_EQ(b.candidates[1].factory, "hnswlib:8");
    double best = 0;
    for (const auto& c : b.candidates) {
      if (c.tuning.met) best = std::max(best, c.tuning.queries_per_second);
    }
    EXPECT_DOUBLE_EQ(b.tuning.queries_per_second, best) << b.channel;
    std::ifstream in(dir / (b.channel + ".faiss.json"));
    const nlohmann::json meta = nlohmann::json::parse(in);
    EXPECT_EQ(meta["factory"], b.factory);
    EXPECT_EQ(meta["candidates"].size(), b.candidates.size());
    EXPECT_EQ(index::VectorIndex(dir / (b.channel + ".faiss")).size(), 120u);
  }
  const auto again = index::BuildIndexes(dir, o);
  for (size_t i = 0; i < again.size(); ++i) {
    EXPECT_EQ(again[i].added, 0u);
    EXPECT_EQ(again[i].factory, built[i].factory);
    EXPECT_TRUE(again[i].candidates.empty());
  }
}

// One search per batch: the same forget set among the same retain side asked again, with a k
// no larger, is answered from the first answer (its first k); another retain side searches.
TEST_F(TabletopIndex, NeighbourSearchReusesABatchAskedAgain) {
  auto s = store::Store::Open(tmp_->path() / "store");
  testing::TempDir tmp;
  const fs::path dir = tmp.path() / "store.index";
  index::EmbedStore(*s, dir, {});
  index::BuildIndexes(dir);
  std::vector<uint64_t> forget, retain;
  for (uint64_t e = 0; e < 120; ++e) (e % 6 == 0 ? forget : retain).push_back(e);
  index::NeighbourSearch search(dir);
  const auto wide = search.Find("visual", forget, 20, &retain);
  const auto narrow = search.Find("visual", forget, 10, &retain);
  EXPECT_EQ(search.searches(), 1);
  EXPECT_EQ(search.reused(), 1);
  const auto fresh = index::Neighbours(dir, "visual", forget, 10, &retain);
  ASSERT_EQ(narrow.size(), forget.size());
  for (size_t i = 0; i < forget.size(); ++i) {
    ASSERT_EQ(narrow[i].size(), 10u);
    for (size_t j = 0; j < 10; ++j) {
      EXPECT_EQ(narrow[i][j].episode, wide[i][j].episode);
      EXPECT_EQ(narrow[i][j].episode, fresh[i][j].episode);
    }
  }
  retain.pop_back();
  search.Find("visual", forget, 10, &retain);
  search.Find("visual", forget, 30, &retain);  // wider than the last: searched again
  EXPECT_EQ(search.searches(), 3);
  EXPECT_THROW(search.Find("visual", {100000}, 5), Error);
}

}  // namespace
}  // namespace vlaf
