#include <fmt/format.h>

#include <cstring>
#include <fstream>
#include <algorithm>
#include <chrono>
#include <fmt/ranges.h>
#include <map>
#include <optional>
#include <set>
#include <thread>
#include <tuple>
#include <unordered_map>
#include <nlohmann/json.hpp>

#include "index/embedding_file.h"
#include "index/index.h"
#include "index/instruction_embedding.h"
#include "index/trajectory_embedding.h"
#include "index/vector_index.h"
#include "index/visual_embedding.h"
#include "util/error.h"
#include "util/file_writer.h"
#include "util/hash.h"
#include "util/mpi_world.h"
#include "util/ordered_parallel.h"
#include "util/progress.h"
#include "util/seconds.h"

namespace vlaf::index {

namespace fs = std::filesystem;
using nlohmann::json;

fs::path IndexDirFor(const fs::path& store_dir) {
  fs::path p = store_dir;
  if (p.filename().empty()) p = p.parent_path();
  p += ".index";
  return p;
}

namespace {

// Episodes are embedded in blocks, so that each file gets one write per block.
constexpr uint64_t kEmbedBlock = 4096;

struct EmbedFiles {
  std::unique_ptr<EmbeddingFileWriter> visual, frames, instruction, trajectory;
};

EmbedFiles OpenEmbedFiles(const store::Store& store, const fs::path& dir, int visual_dim, int instruction_dim,
                          bool create) {
  const size_t n = store.num_episodes();
  EmbedFiles f;
  f.visual = std::make_unique<EmbeddingFileWriter>(dir / "visual.emb", "visual", n, visual_dim, create);
  f.frames = std::make_unique<EmbeddingFileWriter>(dir / "visual_frames.emb", "visual_frames", store.num_frames(),
                                                   visual_dim, create);
  f.instruction =
      std::make_unique<EmbeddingFileWriter>(dir / "instruction.emb", "instruction", n, instruction_dim, create);
  f.trajectory =
      std::make_unique<EmbeddingFileWriter>(dir / "trajectory.emb", "trajectory", n, kTrajectoryPoints * 3, create);
  return f;
}

// The raw descriptors of the PCA sample frames in [first, end), concatenated.
std::string SampleDescriptors(const store::Store& store, const std::vector<uint64_t>& sample, uint64_t first,
                              uint64_t end) {
  std::string out;
  for (uint64_t j : sample) {
    if (j < first || j >= end) continue;
    const std::vector<float> d = FrameDescriptor(store, j);
    out.append(reinterpret_cast<const char*>(d.data()), d.size() * sizeof(float));
  }
  return out;
}

// The PCA sample's raw descriptors, gathered from every rank (in frame order), so that no frame
// is described twice: the projection pass takes a sample frame's descriptor from here.
struct SampleDescriptorsOf {
  const std::vector<uint64_t>& frames;  // ascending
  const std::vector<float>& raw;        // frames.size() x kRawVisualDim
  // Frame j's descriptor, or nullptr when j is not in the sample.
  const float* Find(uint64_t j) const {
    auto it = std::lower_bound(frames.begin(), frames.end(), j);
    if (it == frames.end() || *it != j) return nullptr;
    return raw.data() + static_cast<size_t>(it - frames.begin()) * kRawVisualDim;
  }
};

// One block of episodes' rows, embedded off the calling thread.
struct EmbeddedBlock {
  uint64_t first_episode = 0, episodes_in_block = 0, first_frame = 0, frames_in_block = 0;
  std::vector<float> frames, episodes, instr, traj;
};

// Embeds episodes [b, e_end): each frame, each episode's pooled frames, its instruction (once
// per distinct instruction string: a store repeats a few hundred of them across millions of
// episodes) and its path. Reads the store and the fitted models only, so blocks run in parallel.
EmbeddedBlock EmbedBlock(const store::Store& store, uint64_t b, uint64_t e_end, const VisualProjection* visual,
                         const SampleDescriptorsOf& sample, int visual_dim, const InstructionModel& words,
                         int instruction_dim) {
  const size_t vd = static_cast<size_t>(visual_dim);
  EmbeddedBlock out;
  out.first_episode = b;
  out.episodes_in_block = e_end - b;
  out.first_frame = store.episode(b).first_frame;
  out.frames_in_block = store.episode(e_end - 1).first_frame + store.episode(e_end - 1).length - out.first_frame;
  out.frames.assign(out.frames_in_block * vd, 0.0f);
  out.episodes.assign(out.episodes_in_block * vd, 0.0f);
  std::vector<float> pooled(kRawVisualDim);
  std::unordered_map<uint32_t, std::vector<float>> dense_of;
  for (uint64_t e = b; e < e_end; ++e) {
    const store::EpisodeRecord& rec = store.episode(e);
    std::fill(pooled.begin(), pooled.end(), 0.0f);
    int count = 0;
    for (uint64_t j = rec.first_frame; visual != nullptr && j < rec.first_frame + rec.length; ++j) {
      const float* known = sample.Find(j);
      const std::vector<float> computed = known ? std::vector<float>{} : FrameDescriptor(store, j);
      if (!known && computed.empty()) continue;
      const float* d = known ? known : computed.data();
      visual->Project(d, &out.frames[(j - out.first_frame) * vd]);
      for (int c = 0; c < kRawVisualDim; ++c) pooled[static_cast<size_t>(c)] += d[c];
      ++count;
    }
    if (count > 0) {
      for (float& v : pooled) v /= static_cast<float>(count);
      visual->Project(pooled.data(), &out.episodes[(e - b) * vd]);
    }
    auto dense = dense_of.find(rec.instruction);
    if (dense == dense_of.end()) {
      dense = dense_of.emplace(rec.instruction, words.Dense(store.str(rec.instruction), instruction_dim)).first;
    }
    out.instr.insert(out.instr.end(), dense->second.begin(), dense->second.end());
    const std::vector<float> path = ResamplePath(EpisodePath(store, e));
    out.traj.insert(out.traj.end(), path.begin(), path.end());
  }
  return out;
}

// Embeds episodes [begin, end) into `files`, blocks on `threads` threads, each block's rows
// written in order by the calling thread (the files are the same for any thread count).
void EmbedEpisodes(const store::Store& store, uint64_t begin, uint64_t end, const VisualProjection* visual,
                   const SampleDescriptorsOf& sample, int visual_dim, const InstructionModel& words,
                   int instruction_dim, const EmbedFiles& files, int threads) {
  const size_t vd = static_cast<size_t>(visual_dim);
  const store::EpisodeRecord* first = begin < end ? &store.episode(begin) : nullptr;
  Progress progress(
      "embed", first ? store.episode(end - 1).first_frame + store.episode(end - 1).length - first->first_frame : 0);
  const size_t blocks = static_cast<size_t>((end - begin + kEmbedBlock - 1) / kEmbedBlock);
  OrderedParallel<EmbeddedBlock>(
      blocks, threads,
      [&](size_t i) {
        const uint64_t b = begin + i * kEmbedBlock;
        return EmbedBlock(store, b, std::min(end, b + kEmbedBlock), visual, sample, visual_dim, words, instruction_dim);
      },
      [&](size_t, EmbeddedBlock&& block) {
        files.frames->WriteRows(block.first_frame, block.frames.size() / vd, block.frames.data());
        files.visual->WriteRows(block.first_episode, block.episodes_in_block, block.episodes.data());
        files.instruction->WriteRows(block.first_episode, block.episodes_in_block, block.instr.data());
        files.trajectory->WriteRows(block.first_episode, block.episodes_in_block, block.traj.data());
        progress.Advance(block.frames_in_block);
      });
}

}  // namespace

// Under mpirun each rank embeds a run of episodes balanced by frames and writes its rows into
// the shared files; the PCA is fitted on every rank from the same sample descriptors, gathered
// from the ranks that hold the sample frames, so the files are the same as one process writes.
void EmbedStore(const store::Store& store, const fs::path& dir, const EmbedOptions& opt) {
  World& world = World::Get();
  const std::string job = "embed " + store.dir().string();
  const size_t n = store.num_episodes();
  std::vector<uint64_t> lengths(n);
  for (uint64_t e = 0; e < n; ++e) lengths[e] = store.episode(e).length;
  const std::pair<size_t, size_t> range = BalancedRange(lengths, world.rank(), world.size());
  const size_t begin = range.first, end = range.second;
  const uint64_t f_begin = begin < end ? store.episode(begin).first_frame : 0;
  const uint64_t f_end = begin < end ? store.episode(end - 1).first_frame + store.episode(end - 1).length : 0;

  // embed.json goes first and comes back last: a run killed half-way leaves no embed.json, and
  // CheckEmbeddings() refuses the mix of old and new files.
  std::vector<uint64_t> sample;
  std::string own_sample;
  world.RunOnAllRanks(job, [&] {
    if (world.is_root()) {
      fs::create_directories(dir);
      fs::remove(dir / "embed.json");
    }
    sample = PcaSampleFrames(store, 20000);
    own_sample = SampleDescriptors(store, sample, f_begin, f_end);
  });
  std::string all_sample;
  for (const std::string& part : world.AllGather(own_sample)) all_sample += part;
  std::unique_ptr<VisualProjection> visual;
  std::vector<float> x(all_sample.size() / sizeof(float));
  std::memcpy(x.data(), all_sample.data(), x.size() * sizeof(float));
  if (!sample.empty()) visual = std::make_unique<VisualProjection>(x, sample.size(), opt.visual_dim);
  const int visual_dim = visual ? visual->dim() : std::min(opt.visual_dim, kRawVisualDim);

  const InstructionModel words = FitInstructionModel(store);
  EmbedFiles files;
  world.RunOnAllRanks(job, [&] {
    if (world.is_root()) files = OpenEmbedFiles(store, dir, visual_dim, opt.instruction_dim, true);
  });
  world.RunOnAllRanks(job, [&] {
    if (!world.is_root()) files = OpenEmbedFiles(store, dir, visual_dim, opt.instruction_dim, false);
    // Ranks launched together share the machine's cores already; a single process uses them all.
    const int threads = opt.threads > 0    ? opt.threads
                        : world.size() > 1 ? 1
                                           : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
    EmbedEpisodes(store, begin, end, visual.get(), SampleDescriptorsOf{sample, x}, visual_dim, words,
                  opt.instruction_dim, files, threads);
    for (auto* f : {files.visual.get(), files.frames.get(), files.instruction.get(), files.trajectory.get()})
      f->Close();
  });
  world.RunOnAllRanks(job, [&] {
    if (!world.is_root()) return;
    for (auto* f : {files.visual.get(), files.frames.get(), files.instruction.get(), files.trajectory.get()})
      f->Commit();
    json meta = {{"store", store.dir().string()},
                 {"store_content_hash", fmt::format("{:016x}", store.manifest().content_hash)},
                 {"episodes", n},
                 {"frames", store.num_frames()},
                 {"visual_dim", visual_dim},
                 {"instruction_dim", opt.instruction_dim},
                 {"trajectory_dim", kTrajectoryPoints * 3}};
    WriteFileAtomic(dir / "embed.json", meta.dump(2) + "\n");
  });
}

ForeignEmbeddings EmbedAgainst(const store::Store& reference, const store::Store& other, const EmbedOptions& opt) {
  const std::vector<uint64_t> sample = PcaSampleFrames(reference, 20000);
  const std::string raw = SampleDescriptors(reference, sample, 0, reference.num_frames());
  std::vector<float> x(raw.size() / sizeof(float));
  std::memcpy(x.data(), raw.data(), x.size() * sizeof(float));
  std::unique_ptr<VisualProjection> visual;
  if (!sample.empty()) visual = std::make_unique<VisualProjection>(x, sample.size(), opt.visual_dim);
  const int visual_dim = visual ? visual->dim() : std::min(opt.visual_dim, kRawVisualDim);
  const InstructionModel words = FitInstructionModel(reference);
  const std::vector<uint64_t> none;
  const std::vector<float> no_raw;
  ForeignEmbeddings out;
  out.dims = {visual_dim, opt.instruction_dim, kTrajectoryPoints * 3};
  if (other.num_episodes() == 0) {
    out.channels.resize(3);
    return out;
  }
  EmbeddedBlock b = EmbedBlock(other, 0, other.num_episodes(), visual.get(), SampleDescriptorsOf{none, no_raw},
                               visual_dim, words, opt.instruction_dim);
  out.channels = {std::move(b.episodes), std::move(b.instr), std::move(b.traj)};
  return out;
}

namespace {

Metric MetricOf(const std::string& channel) { return channel == "trajectory" ? Metric::kL2 : Metric::kInnerProduct; }

}  // namespace

void CheckEmbeddings(const store::Store& store, const fs::path& dir) {
  std::ifstream in(dir / "embed.json");
  json meta = json::parse(in, nullptr, false);
  const std::string want = fmt::format("{:016x}", store.manifest().content_hash);
  if (!in || meta.is_discarded() || meta.value("store_content_hash", "") != want) {
    Fail(
        "{}: embeddings are missing, incomplete or from another version of {}; run vlaf index "
        "embed",
        dir.string(), store.dir().string());
  }
}

void CheckIndexes(const store::Store& store, const fs::path& dir) {
  CheckEmbeddings(store, dir);
  for (const char* channel : kChannels) {
    EmbeddingMatrix emb(dir / (std::string(channel) + ".emb"));
    const fs::path meta_path = dir / (std::string(channel) + ".faiss.json");
    std::ifstream in(meta_path);
    if (!in || !fs::exists(dir / (std::string(channel) + ".faiss"))) {
      Fail("{}: no {} index; run vlaf index build", dir.string(), channel);
    }
    const json meta = json::parse(in, nullptr, false);
    const size_t rows = meta.is_object() ? meta.value("rows", size_t{0}) : 0;
    const std::string want = HexDigest(Hash64(emb.data(), emb.rows() * static_cast<size_t>(emb.dim()) * sizeof(float)));
    if (rows != emb.rows() || meta.value("rows_xxh64", "") != want) {
      Fail("{}: the {} index is older than the embeddings; run vlaf index build", dir.string(), channel);
    }
  }
}

namespace {

std::string HashOfRows(const EmbeddingMatrix& emb, size_t rows) {
  return HexDigest(Hash64(emb.data(), rows * static_cast<size_t>(emb.dim()) * sizeof(float)));
}

// The index built earlier for this channel, when it can be extended: the same factory, over
// rows that are still the first rows of the embedding file (re-embedding refits PCA and IDF,
// which moves every row, so the meta file keeps a hash of them). Null otherwise.
std::unique_ptr<VectorIndex> Extendable(const fs::path& faiss_path, const fs::path& meta_path,
                                        const EmbeddingMatrix& emb, const std::vector<std::string>& factories,
                                        std::string* factory, size_t* old_rows_out) {
  if (!fs::exists(faiss_path) || !fs::exists(meta_path)) return nullptr;
  std::ifstream in(meta_path);
  const json meta = json::parse(in, nullptr, false);
  if (meta.is_discarded() || !meta.is_object()) return nullptr;
  const size_t old_rows = meta.value("rows", size_t{0});
  *factory = meta.value("factory", "");
  if (std::find(factories.begin(), factories.end(), *factory) == factories.end() || old_rows > emb.rows() ||
      meta.value("rows_xxh64", "") != HashOfRows(emb, old_rows)) {
    return nullptr;
  }
  auto old = std::make_unique<VectorIndex>(faiss_path);
  if (old->dim() != emb.dim() || old->size() != old_rows) return nullptr;
  old->Add(emb.rows() - old_rows, emb.row(old_rows));
  *old_rows_out = old_rows;
  return old;
}

std::string Setting(const Tuning& t) {
  return t.parameter.empty() ? "its only setting" : fmt::format("{} {}", t.parameter, t.value);
}

// Builds and tunes each candidate; keeps the one that answers the tuning sample fastest at the
// target. With `or_exact`, exact search competes too, at the speed TuneForRecall measured for it.
std::unique_ptr<VectorIndex> Choose(const fs::path& dir, const std::string& channel, const EmbeddingMatrix& emb,
                                    const std::vector<std::string>& factories, const TuneOptions& tune, bool or_exact,
                                    BuiltIndex& b) {
  std::unique_ptr<VectorIndex> best;
  std::vector<std::string> missed;
  for (const std::string& factory : factories) {
    const auto t0 = std::chrono::steady_clock::now();
    auto index = std::make_unique<VectorIndex>(factory, MetricOf(channel), emb.rows(), emb.dim(), emb.data());
    const double build_seconds = SecondsSince(t0);
    const Tuning t = index->TuneForRecall(emb.rows(), emb.data(), tune);
    b.candidates.push_back({factory, build_seconds, t});
    if (!t.met) {
      missed.push_back(fmt::format("{} reaches recall@{} {:.3f} at most ({})", factory, tune.k, t.recall, Setting(t)));
      continue;
    }
    if (!best || t.queries_per_second > b.tuning.queries_per_second) {
      best = std::move(index);
      b.factory = factory;
      b.tuning = t;
    }
  }
  if (!best) {
    Fail("{}: the {} index: {}, below the target {}; choose a finer factory or a lower target", dir.string(), channel,
         fmt::join(missed, "; "), tune.target);
  }
  const double exact = b.candidates.front().tuning.exact_queries_per_second;
  if (or_exact && b.factory != "Flat" && exact > b.tuning.queries_per_second) {
    best = std::make_unique<VectorIndex>("Flat", MetricOf(channel), emb.rows(), emb.dim(), emb.data());
    b.candidates.push_back({"Flat", 0, Tuning{}});
    b.candidates.back().tuning.queries_per_second = exact;
    b.factory = "Flat";
    b.tuning = b.candidates.back().tuning;
  }
  return best;
}

json CandidatesJson(const BuiltIndex& b) {
  json out = json::array();
  for (const auto& c : b.candidates) {
    json j = {{"factory", c.factory},
              {"build_seconds", c.build_seconds},
              {"recall", c.tuning.recall},
              {"met", c.tuning.met},
              {"queries_per_second", c.tuning.queries_per_second}};
    if (!c.tuning.parameter.empty()) j[c.tuning.parameter] = c.tuning.value;
    out.push_back(j);
  }
  return out;
}

}  // namespace

std::vector<BuiltIndex> BuildIndexes(const fs::path& dir, const IndexBuildOptions& options) {
  if (!fs::exists(dir / "embed.json")) {
    Fail("{}: no complete embeddings (embed.json missing); run vlaf index embed", dir.string());
  }
  std::vector<BuiltIndex> out;
  for (const char* channel : kChannels) {
    const fs::path emb_path = dir / (std::string(channel) + ".emb");
    if (!fs::exists(emb_path)) Fail("{}: missing; run vlaf index embed first", emb_path.string());
    EmbeddingMatrix emb(emb_path);
    BuiltIndex b;
    b.channel = channel;
    b.rows = emb.rows();
    const std::vector<std::string> factories = options.factory.empty()
                                                   ? CandidateFactories(emb.rows(), emb.dim(), options.tune.target)
                                                   : SplitFactories(options.factory);
    const fs::path faiss_path = dir / (std::string(channel) + ".faiss");
    const fs::path meta_path = dir / (std::string(channel) + ".faiss.json");
    std::string old_factory;
    size_t old_rows = 0;
    std::unique_ptr<VectorIndex> index = Extendable(faiss_path, meta_path, emb, factories, &old_factory, &old_rows);
    if (index) {
      b.added = emb.rows() - old_rows;
      b.factory = old_factory;
      b.tuning = index->TuneForRecall(emb.rows(), emb.data(), options.tune);
      if (!b.tuning.met) index.reset();  // grown past what the old choice can do: choose again
    }
    if (!index) {
      b.added = emb.rows();
      index = Choose(dir, channel, emb, factories, options.tune, options.factory.empty(), b);
    }
    index->Save(faiss_path);
    json tuning = {{"target", options.tune.target},
                   {"k", options.tune.k},
                   {"sample", b.tuning.sample},
                   {"recall", b.tuning.recall},
                   {"queries_per_second", b.tuning.queries_per_second}};
    if (!b.tuning.parameter.empty()) tuning[b.tuning.parameter] = b.tuning.value;
    WriteFileAtomic(meta_path, json{{"factory", b.factory},
                                    {"rows", b.rows},
                                    {"rows_xxh64", HashOfRows(emb, b.rows)},
                                    {"tuning", tuning},
                                    {"candidates", CandidatesJson(b)}}
                                       .dump() +
                                   "\n");
    out.push_back(b);
  }
  return out;
}

std::vector<std::vector<Neighbour>> Neighbours(const fs::path& dir, const std::string& channel,
                                               const std::vector<uint64_t>& episodes, int k,
                                               const std::vector<uint64_t>* among) {
  return NeighbourSearch(dir).Find(channel, episodes, k, among);
}

std::vector<std::vector<uint64_t>> ExactDuplicates(const store::Store& store) {
  std::map<uint64_t, std::vector<uint64_t>> by_hash;
  for (uint64_t e = 0; e < store.num_episodes(); ++e) {
    by_hash[store.episode(e).content_hash].push_back(e);
  }
  std::vector<std::vector<uint64_t>> out;
  for (auto& [h, group] : by_hash) {
    if (group.size() > 1) out.push_back(std::move(group));
  }
  return out;
}

std::vector<Duplicate> FindLeaks(const store::Store& store, const fs::path& dir, const std::vector<uint64_t>& forget,
                                 const std::vector<uint64_t>& retain, float cosine, NeighbourSearch* search) {
  std::set<uint64_t> retain_set(retain.begin(), retain.end());
  std::map<uint64_t, std::vector<uint64_t>> retain_by_hash;
  for (uint64_t r : retain) retain_by_hash[store.episode(r).content_hash].push_back(r);
  std::set<std::pair<uint64_t, uint64_t>> seen;
  std::vector<Duplicate> out;
  for (uint64_t f : forget) {
    auto it = retain_by_hash.find(store.episode(f).content_hash);
    if (it == retain_by_hash.end()) continue;
    for (uint64_t r : it->second) {
      if (seen.insert({f, r}).second) out.push_back({f, r, "same content hash"});
    }
  }
  CheckEmbeddings(store, dir);
  EmbeddingMatrix visual(dir / "visual.emb"), instruction(dir / "instruction.emb");
  auto cos = [](const EmbeddingMatrix& m, uint64_t a, uint64_t b) {
    double s = 0;
    for (int j = 0; j < m.dim(); ++j) s += static_cast<double>(m.row(a)[j]) * m.row(b)[j];
    return s;
  };
  std::optional<NeighbourSearch> own;
  if (search == nullptr) search = &own.emplace(dir);
  // Among the retain side: only retain episodes can be leaks, and the boundary set asks the
  // same search next (NeighbourSearch answers it from this one).
  auto near = search->Find("visual", forget, kLeakNeighbours, &retain);
  for (size_t i = 0; i < forget.size(); ++i) {
    for (const Neighbour& n : near[i]) {
      if (!retain_set.count(n.episode) || n.score < cosine) continue;
      if (cos(instruction, forget[i], n.episode) < cosine) continue;
      if (seen.insert({forget[i], n.episode}).second) {
        out.push_back({forget[i], n.episode, fmt::format("visual and instruction cosine >= {}", cosine)});
      }
    }
  }
  std::sort(out.begin(), out.end(), [](const Duplicate& a, const Duplicate& b) {
    return std::tie(a.forget, a.copy) < std::tie(b.forget, b.copy);
  });
  return out;
}

}  // namespace vlaf::index
