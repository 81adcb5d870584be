#include <algorithm>
#include <cstring>
#include <optional>
#include <span>
#include <tuple>
#include <unordered_map>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "store/stats.h"
#include "store/store.h"
#include "store/store_files.h"
#include "util/atomic_dir.h"
#include "util/error.h"
#include "util/file_writer.h"
#include "util/hash.h"
#include "util/mapped_file.h"

namespace vlaf::store {

namespace fs = std::filesystem;

namespace {

struct Dataset {
  DatasetInfo info;
  FrameLayout local;              // staging rows in the dataset's own dims
  std::vector<int> camera_index;  // dataset camera k -> store camera
  std::unique_ptr<FileWriter> staging;
  fs::path staging_path;
};

}  // namespace

// Frames are staged per dataset in the dataset's own dims, because the store's row width (the
// widest action, state and camera set of all datasets) is known only when the last dataset is in.
struct StoreWriter::Impl {
  AtomicDir out;
  Schema schema;
  std::vector<Dataset> datasets;
  std::unordered_map<std::string, uint32_t> string_ids;
  std::unique_ptr<FileWriter> strings, episodes, meta;
  std::vector<uint64_t> string_offsets, meta_offsets{0};
  // Each dataset starts a new image part, so that a dataset merged from the parts of several
  // writers (AddDatasetFromParts) lays its images out exactly as one writer would.
  std::unique_ptr<FileWriter> images;  // the part being written; null between datasets
  fs::path images_path;
  // Finished, non-empty parts, in order: files of the store (hashed at Commit) and files
  // referenced in place (absolute paths, with the hash they came with).
  struct Part {
    std::string name;
    uint64_t bytes = 0;
    std::optional<uint64_t> xxh64;  // set for referenced files
  };
  std::vector<Part> image_parts;
  struct External {
    uint64_t base, bytes;  // where the file starts in the blob, and its size
  };
  std::vector<External> externals;  // by AddExternalImagePart handle
  uint64_t image_base = 0;          // bytes in the finished parts
  uint64_t num_episodes = 0, num_frames = 0;
  bool committed = false;

  explicit Impl(const fs::path& dir) : out(dir) {
    strings = std::make_unique<FileWriter>(out.path() / kStringsFile);
    episodes = std::make_unique<FileWriter>(out.path() / kEpisodesFile);
    meta = std::make_unique<FileWriter>(out.path() / kMetadataFile);
    string_offsets.push_back(0);
    Intern("");
  }

  uint32_t Intern(std::string_view s) {
    auto it = string_ids.find(std::string(s));
    if (it != string_ids.end()) return it->second;
    uint32_t id = static_cast<uint32_t>(string_offsets.size() - 1);
    strings->Append(s);
    string_offsets.push_back(strings->size());
    string_ids.emplace(std::string(s), id);
    return id;
  }

  void StageRow(Dataset& d, uint32_t episode, uint32_t step, uint32_t instruction, uint32_t flags, float reward,
                const float* action, const float* state, const uint64_t* img_off, const uint64_t* img_size) {
    std::vector<uint8_t> row(d.local.stride, 0);
    std::memcpy(&row[d.local.episode], &episode, 4);
    std::memcpy(&row[d.local.step], &step, 4);
    std::memcpy(&row[d.local.instruction], &instruction, 4);
    std::memcpy(&row[d.local.flags], &flags, 4);
    std::memcpy(&row[d.local.reward], &reward, 4);
    std::memcpy(&row[d.local.action], action, 4 * static_cast<size_t>(d.local.action_dim));
    std::memcpy(&row[d.local.state], state, 4 * static_cast<size_t>(d.local.state_dim));
    std::memcpy(&row[d.local.image_offset], img_off, 8 * static_cast<size_t>(d.local.num_cameras));
    std::memcpy(&row[d.local.image_size], img_size, 8 * static_cast<size_t>(d.local.num_cameras));
    d.staging->Append(row.data(), row.size());
  }

  std::string NextPartName() const { return fmt::format("images.{:05d}.bin", image_parts.size()); }

  // Closes the part being written, keeping it only if it holds bytes.
  void FinishImagePart() {
    if (!images) return;
    images->Close();
    const uint64_t bytes = images->size();
    images.reset();
    if (bytes == 0) {
      fs::remove(images_path);
      return;
    }
    image_parts.push_back({images_path.filename().string(), bytes, std::nullopt});
    image_base += bytes;
  }

  uint32_t AddExternal(const fs::path& path, uint64_t bytes, uint64_t xxh64) {
    if (!path.is_absolute()) Fail("{}: an image part referenced in place needs an absolute path", path.string());
    FinishImagePart();
    externals.push_back({image_base, bytes});
    if (bytes > 0) image_parts.push_back({path.string(), bytes, xxh64});
    image_base += bytes;
    return static_cast<uint32_t>(externals.size() - 1);
  }

  // The blob offset of an image of `size` bytes at `offset` in external part `handle`.
  uint64_t ExternalOffset(uint32_t handle, uint64_t offset, uint64_t size, const EpisodeData& e) const {
    if (handle >= externals.size() || offset > externals[handle].bytes || size > externals[handle].bytes - offset) {
      Fail("{} record {}: an image reference ({} bytes at {} of part {}) lies outside its file", e.source_file,
           e.source_record, size, offset, handle);
    }
    return externals[handle].base + offset;
  }

  // Appends one image to the current part; returns its offset in the concatenation of parts.
  uint64_t AppendImage(std::span<const uint8_t> bytes) {
    if (!images) {
      images_path = out.path() / NextPartName();
      images = std::make_unique<FileWriter>(images_path);
    }
    const uint64_t at = image_base + images->size();
    images->Append(bytes);
    return at;
  }

  uint64_t image_end() const { return image_base + (images ? images->size() : 0); }

  // Moves `part`'s image parts into this store after the ones written so far; returns where
  // `part`'s offset 0 now lies.
  uint64_t AdoptImages(const Store& part) {
    FinishImagePart();
    const uint64_t base = image_base;
    for (const std::string& name : part.manifest().image_parts) {
      if (fs::path(name).is_absolute()) {  // referenced in place: it stays where it is
        auto entry = std::find_if(part.manifest().files.begin(), part.manifest().files.end(),
                                  [&](const FileEntry& f) { return f.name == name; });
        if (entry == part.manifest().files.end())
          Fail("{}: image part {} is not among its files", part.dir().string(), name);
        image_parts.push_back({name, entry->bytes, entry->xxh64});
        image_base += entry->bytes;
        continue;
      }
      const fs::path from = part.dir() / name, to = out.path() / NextPartName();
      const uint64_t bytes = fs::file_size(from);
      if (bytes == 0) continue;
      std::error_code ec;
      fs::rename(from, to, ec);
      if (ec) {
        Fail("{}: cannot move {} into the new store {}: {} (parts must be on the store's file system)",
             part.dir().string(), name, out.path().string(), ec.message());
      }
      image_parts.push_back({to.filename().string(), bytes, std::nullopt});
      image_base += bytes;
    }
    return base;
  }

  uint32_t AddDataset(const DatasetSpec& spec);
  uint32_t AddDatasetFromParts(std::span<const fs::path> parts);
  uint64_t AddEpisode(uint32_t dataset, const EpisodeData& e);
  void CopyBase(const Store& base);
  void BuildFrames();
  void ComputeStats(Manifest* m);
};

StoreWriter::StoreWriter(const fs::path& dir, const Store* base) : impl_(std::make_unique<Impl>(dir)) {
  if (base != nullptr) impl_->CopyBase(*base);
}

StoreWriter::~StoreWriter() = default;

uint32_t StoreWriter::AddDataset(const DatasetSpec& spec) { return impl_->AddDataset(spec); }

uint64_t StoreWriter::AddEpisode(uint32_t dataset, const EpisodeData& e) { return impl_->AddEpisode(dataset, e); }

uint32_t StoreWriter::Impl::AddDataset(const DatasetSpec& spec) {
  Impl& w = *this;
  if (w.committed) Fail("{}: AddDataset after Commit", w.out.final_path().string());
  for (const auto& d : w.datasets) {
    if (d.info.spec.name == spec.name) {
      Fail("{}: dataset \"{}\" is already in the store", w.out.final_path().string(), spec.name);
    }
  }
  Dataset d;
  d.info.spec = spec;
  d.local = FrameLayout(static_cast<int>(spec.action_names.size()), static_cast<int>(spec.state_names.size()),
                        static_cast<int>(spec.cameras.size()));
  for (size_t i = w.schema.action_names.size(); i < spec.action_names.size(); ++i) {
    w.schema.action_names.push_back(spec.action_names[i]);
  }
  for (size_t i = w.schema.state_names.size(); i < spec.state_names.size(); ++i) {
    w.schema.state_names.push_back(spec.state_names[i]);
  }
  for (const auto& cam : spec.cameras) {
    if (cam.codec != "jpeg" && cam.codec != "png") {
      Fail("dataset \"{}\": camera \"{}\" has codec \"{}\"; the store keeps jpeg or png bytes", spec.name, cam.name,
           cam.codec);
    }
    int index = -1;
    for (size_t c = 0; c < w.schema.cameras.size(); ++c) {
      const CameraSpec& have = w.schema.cameras[c];
      if (have.name != cam.name) continue;
      if (have.height != cam.height || have.width != cam.width || have.channels != cam.channels ||
          have.codec != cam.codec) {
        Fail(
            "dataset \"{}\": camera \"{}\" is {}x{}x{} {} but the store already has it as "
            "{}x{}x{} {}",
            spec.name, cam.name, cam.height, cam.width, cam.channels, cam.codec, have.height, have.width, have.channels,
            have.codec);
      }
      index = static_cast<int>(c);
    }
    if (index < 0) {
      index = static_cast<int>(w.schema.cameras.size());
      w.schema.cameras.push_back(cam);
    }
    d.camera_index.push_back(index);
  }
  w.FinishImagePart();
  uint32_t id = static_cast<uint32_t>(w.datasets.size());
  d.staging_path = w.out.path() / ("frames." + std::to_string(id) + ".staging");
  d.staging = std::make_unique<FileWriter>(d.staging_path);
  w.datasets.push_back(std::move(d));
  return id;
}

uint64_t StoreWriter::Impl::AddEpisode(uint32_t dataset, const EpisodeData& e) {
  Impl& w = *this;
  if (w.committed) Fail("{}: AddEpisode after Commit", w.out.final_path().string());
  if (dataset >= w.datasets.size()) Fail("AddEpisode: no dataset {}", dataset);
  Dataset& d = w.datasets[dataset];
  const size_t t = e.num_steps();
  const size_t a = static_cast<size_t>(d.local.action_dim);
  const size_t s = static_cast<size_t>(d.local.state_dim);
  const size_t c = static_cast<size_t>(d.local.num_cameras);
  auto check = [&](const char* what, size_t have, size_t want) {
    if (have != want) {
      Fail("{} record {}: {} has {} values, expected {} ({} steps)", e.source_file, e.source_record, what, have, want,
           t);
    }
  };
  check("instructions", e.instructions.size(), t);
  check("actions", e.actions.size(), t * a);
  check("states", e.states.size(), t * s);
  check("flags", e.flags.size(), t);
  check("images", e.images.size(), t * c);
  if (!e.image_refs.empty()) check("image references", e.image_refs.size(), t * c);
  if (e.metadata.empty() || e.metadata.front() != '{' || e.metadata.back() != '}') {
    Fail("{} record {}: episode metadata is not a JSON object", e.source_file, e.source_record);
  }
  if (t == 0) Fail("{} record {}: episode has no steps", e.source_file, e.source_record);
  if (t > UINT32_MAX) Fail("{} record {}: episode too long", e.source_file, e.source_record);

  Hasher64 content;
  content.Update(e.actions.data(), e.actions.size() * sizeof(float));
  EpisodeRecord rec{};
  rec.id = w.num_episodes;
  rec.dataset = dataset;
  rec.source_file = w.Intern(e.source_file);
  rec.source_record = e.source_record;
  rec.instruction = w.Intern(e.instructions[0]);
  rec.task = w.Intern(e.task);
  rec.first_frame = w.num_frames;
  rec.length = static_cast<uint32_t>(t);
  std::vector<uint64_t> off(c), size(c);
  for (size_t i = 0; i < t; ++i) {
    for (size_t k = 0; k < c; ++k) {
      const std::string& img = e.images[i * c + k];
      if (img.empty()) {
        off[k] = w.image_end();
      } else if (!e.image_refs.empty()) {
        const auto [handle, at] = e.image_refs[i * c + k];
        off[k] = w.ExternalOffset(handle, at, img.size(), e);
      } else {
        off[k] = w.AppendImage({reinterpret_cast<const uint8_t*>(img.data()), img.size()});
      }
      size[k] = img.size();
      content.Update(img.data(), img.size());
    }
    w.StageRow(d, static_cast<uint32_t>(rec.id), static_cast<uint32_t>(i), w.Intern(e.instructions[i]), e.flags[i],
               e.rewards[i], e.actions.data() + i * a, e.states.data() + i * s, off.data(), size.data());
  }
  rec.content_hash = content.digest();
  w.episodes->AppendPod(rec);
  w.meta->Append(e.metadata);
  w.meta_offsets.push_back(w.meta->size());
  d.info.episodes += 1;
  d.info.frames += t;
  w.num_frames += t;
  return w.num_episodes++;
}

namespace {

bool SameSpec(const DatasetSpec& a, const DatasetSpec& b) {
  auto cams = [](const DatasetSpec& s) {
    std::vector<std::tuple<std::string, int, int, int, std::string>> out;
    for (const auto& c : s.cameras) out.emplace_back(c.name, c.height, c.width, c.channels, c.codec);
    return out;
  };
  return a.name == b.name && a.source_format == b.source_format && a.source_version == b.source_version &&
         a.source_path == b.source_path && a.fps == b.fps && a.action_names == b.action_names &&
         a.state_names == b.state_names && cams(a) == cams(b);
}

}  // namespace

uint32_t StoreWriter::Impl::AddDatasetFromParts(std::span<const fs::path> parts) {
  if (parts.empty()) Fail("{}: AddDatasetFromParts needs at least one part", out.final_path().string());
  std::vector<std::unique_ptr<Store>> stores;
  for (const fs::path& p : parts) {
    stores.push_back(Store::Open(p));
    const Manifest& m = stores.back()->manifest();
    if (m.datasets.size() != 1) Fail("{}: a part holds one dataset, this one {}", p.string(), m.datasets.size());
    if (!SameSpec(m.datasets[0].spec, stores[0]->manifest().datasets[0].spec)) {
      Fail("{}: dataset \"{}\" is not declared as in the first part {}", p.string(), m.datasets[0].spec.name,
           parts[0].string());
    }
  }
  const uint32_t id = AddDataset(stores[0]->manifest().datasets[0].spec);
  for (const auto& part : stores) {
    const uint64_t base = AdoptImages(*part);
    Dataset& d = datasets[id];
    const size_t c = static_cast<size_t>(d.local.num_cameras);
    std::vector<uint64_t> off(c), size(c);
    // Strings are interned in the order AddEpisode interns them, so the ids come out the same as
    // when one writer adds every episode.
    for (uint64_t ep = 0; ep < part->num_episodes(); ++ep) {
      EpisodeRecord rec = part->episode(ep);
      const uint64_t part_first = rec.first_frame;
      rec.id = num_episodes;
      rec.dataset = id;
      rec.source_file = Intern(part->str(rec.source_file));
      rec.instruction = Intern(part->str(rec.instruction));
      rec.task = Intern(part->str(rec.task));
      rec.first_frame = num_frames;
      for (uint32_t i = 0; i < rec.length; ++i) {
        FrameView f = part->frame(part_first + i);
        for (size_t k = 0; k < c; ++k) {
          off[k] = base + f.image_offset(static_cast<int>(k));
          size[k] = f.image_size(static_cast<int>(k));
        }
        StageRow(d, static_cast<uint32_t>(rec.id), f.step(), Intern(part->str(f.instruction())), f.flags(), f.reward(),
                 f.action(), f.state(), off.data(), size.data());
      }
      episodes->AppendPod(rec);
      meta->Append(part->episode_metadata(ep));
      meta_offsets.push_back(meta->size());
      d.info.episodes += 1;
      d.info.frames += rec.length;
      num_frames += rec.length;
      ++num_episodes;
    }
    const auto& skipped = part->manifest().datasets[0].skipped;
    d.info.skipped.insert(d.info.skipped.end(), skipped.begin(), skipped.end());
  }
  return id;
}

uint32_t StoreWriter::AddDatasetFromParts(std::span<const fs::path> parts) {
  if (impl_->committed) Fail("{}: AddDatasetFromParts after Commit", impl_->out.final_path().string());
  return impl_->AddDatasetFromParts(parts);
}

const fs::path& StoreWriter::temp_dir() const { return impl_->out.path(); }

uint32_t StoreWriter::AddExternalImagePart(const fs::path& path, uint64_t bytes, uint64_t xxh64) {
  if (impl_->committed) Fail("{}: AddExternalImagePart after Commit", impl_->out.final_path().string());
  return impl_->AddExternal(path, bytes, xxh64);
}

void StoreWriter::NoteSkipped(uint32_t dataset, const std::string& reason) {
  if (dataset >= impl_->datasets.size()) Fail("NoteSkipped: no dataset {}", dataset);
  impl_->datasets[dataset].info.skipped.push_back(reason);
}

void StoreWriter::Impl::CopyBase(const Store& base) {
  const Manifest& bm = base.manifest();
  for (uint32_t i = 0; i < base.num_strings(); ++i) {
    if (Intern(base.str(i)) != i) Fail("{}: duplicate string {} in base", base.dir().string(), i);
  }
  // Datasets go in in the base's order, so the camera union comes out in the base's order too
  // and a dataset's camera_index addresses the base's cameras as well.
  for (const auto& info : bm.datasets) {
    datasets[AddDataset(info.spec)].info.skipped = info.skipped;
  }
  // The base's image parts carry over whole, so its frames keep their image offsets: its own
  // parts as hard links (stores are never modified in place, so sharing the bytes is safe; a
  // copy when the new store is on another file system), referenced files still referenced.
  for (const std::string& name : bm.image_parts) {
    if (fs::path(name).is_absolute()) {
      auto entry = std::find_if(bm.files.begin(), bm.files.end(), [&](const FileEntry& f) { return f.name == name; });
      if (entry == bm.files.end()) Fail("{}: image part {} is not among its files", base.dir().string(), name);
      image_parts.push_back({name, entry->bytes, entry->xxh64});
      image_base += entry->bytes;
      continue;
    }
    const fs::path from = base.dir() / name, to = out.path() / NextPartName();
    std::error_code ec;
    fs::create_hard_link(from, to, ec);
    if (ec) fs::copy_file(from, to);
    const uint64_t bytes = fs::file_size(to);
    image_parts.push_back({to.filename().string(), bytes, std::nullopt});
    image_base += bytes;
  }
  for (uint64_t ep = 0; ep < base.num_episodes(); ++ep) {
    EpisodeRecord rec = base.episode(ep);
    const uint64_t base_first = rec.first_frame;
    Dataset& d = datasets[rec.dataset];
    rec.first_frame = num_frames;
    const size_t c = static_cast<size_t>(d.local.num_cameras);
    std::vector<uint64_t> off(c), size(c);
    for (uint32_t i = 0; i < rec.length; ++i) {
      FrameView f = base.frame(base_first + i);
      for (size_t k = 0; k < c; ++k) {
        off[k] = f.image_offset(d.camera_index[k]);
        size[k] = f.image_size(d.camera_index[k]);
      }
      StageRow(d, static_cast<uint32_t>(ep), f.step(), f.instruction(), f.flags(), f.reward(), f.action(), f.state(),
               off.data(), size.data());
    }
    episodes->AppendPod(rec);
    meta->Append(base.episode_metadata(ep));
    meta_offsets.push_back(meta->size());
    d.info.episodes += 1;
    d.info.frames += rec.length;
    num_frames += rec.length;
    ++num_episodes;
  }
}

void StoreWriter::Impl::BuildFrames() {
  FrameLayout g(schema.action_dim(), schema.state_dim(), static_cast<int>(schema.cameras.size()));
  std::vector<MappedFile> staged;
  for (auto& d : datasets) staged.emplace_back(d.staging_path);
  std::vector<uint64_t> cursor(datasets.size(), 0);
  MappedFile eps(out.path() / kEpisodesFile);
  auto* recs = reinterpret_cast<const EpisodeRecord*>(eps.data());
  FileWriter frames(out.path() / kFramesFile);
  std::vector<uint8_t> row(g.stride);
  for (uint64_t ep = 0; ep < num_episodes; ++ep) {
    const Dataset& d = datasets[recs[ep].dataset];
    const FrameLayout& l = d.local;
    for (uint32_t i = 0; i < recs[ep].length; ++i) {
      const uint8_t* src = staged[recs[ep].dataset].data() + cursor[recs[ep].dataset]++ * l.stride;
      std::fill(row.begin(), row.end(), 0);
      std::memcpy(&row[0], src, l.action);  // episode, step, instruction, flags, reward
      std::memcpy(&row[g.action], src + l.action, 4 * static_cast<size_t>(l.action_dim));
      std::memcpy(&row[g.state], src + l.state, 4 * static_cast<size_t>(l.state_dim));
      for (int k = 0; k < l.num_cameras; ++k) {
        size_t to = static_cast<size_t>(d.camera_index[static_cast<size_t>(k)]);
        std::memcpy(&row[g.image_offset + 8 * to], src + l.image_offset + 8 * k, 8);
        std::memcpy(&row[g.image_size + 8 * to], src + l.image_size + 8 * k, 8);
      }
      frames.Append(row.data(), row.size());
    }
  }
  frames.Close();
  staged.clear();
  for (auto& d : datasets) fs::remove(d.staging_path);
}

void StoreWriter::Impl::ComputeStats(Manifest* m) {
  FrameLayout g(schema.action_dim(), schema.state_dim(), static_cast<int>(schema.cameras.size()));
  MappedFile frames(out.path() / kFramesFile);
  MappedFile eps(out.path() / kEpisodesFile);
  auto* recs = reinterpret_cast<const EpisodeRecord*>(eps.data());
  // One dimension at a time keeps memory at one column of floats.
  auto column = [&](size_t field, int dim, DimStats DatasetInfo::*which, DimStats* total, auto dataset_dims) {
    std::vector<std::vector<float>> per(datasets.size());
    for (uint64_t ep = 0; ep < num_episodes; ++ep) {
      uint32_t ds = recs[ep].dataset;
      if (dim >= dataset_dims(datasets[ds])) continue;
      for (uint64_t f = recs[ep].first_frame; f < recs[ep].first_frame + recs[ep].length; ++f) {
        float v;
        std::memcpy(&v, frames.data() + f * g.stride + field + 4 * static_cast<size_t>(dim), 4);
        per[ds].push_back(v);
      }
    }
    std::vector<float> all;
    for (size_t ds = 0; ds < datasets.size(); ++ds) {
      all.insert(all.end(), per[ds].begin(), per[ds].end());
      if (dim < dataset_dims(datasets[ds])) AppendDimStats(per[ds], &(datasets[ds].info.*which));
    }
    AppendDimStats(all, total);
  };
  for (int i = 0; i < g.action_dim; ++i) {
    column(g.action, i, &DatasetInfo::action_stats, &m->action_stats,
           [](const Dataset& d) { return d.local.action_dim; });
  }
  for (int i = 0; i < g.state_dim; ++i) {
    column(g.state, i, &DatasetInfo::state_stats, &m->state_stats, [](const Dataset& d) { return d.local.state_dim; });
  }
}

void StoreWriter::Commit() {
  Impl& w = *impl_;
  if (w.committed) Fail("{}: Commit called twice", w.out.final_path().string());
  for (auto& d : w.datasets) d.staging->Close();
  w.strings->Close();
  w.FinishImagePart();
  w.episodes->Close();
  w.meta->Close();
  for (auto [name, offsets] :
       {std::pair{kStringsIndexFile, &w.string_offsets}, std::pair{kMetadataIndexFile, &w.meta_offsets}}) {
    FileWriter idx(w.out.path() / name);
    idx.Append(offsets->data(), offsets->size() * sizeof(uint64_t));
    idx.Close();
  }
  w.BuildFrames();

  Manifest m;
  m.schema = w.schema;
  m.num_episodes = w.num_episodes;
  m.num_frames = w.num_frames;
  m.num_strings = static_cast<uint32_t>(w.string_offsets.size() - 1);
  m.image_bytes = w.image_base;
  for (const auto& part : w.image_parts) m.image_parts.push_back(part.name);
  w.ComputeStats(&m);
  for (auto& d : w.datasets) m.datasets.push_back(d.info);
  Hasher64 content;
  for (const char* name :
       {kEpisodesFile, kFramesFile, kStringsFile, kStringsIndexFile, kMetadataFile, kMetadataIndexFile}) {
    fs::path p = w.out.path() / name;
    FileEntry e{name, fs::file_size(p), HashFile(p)};
    content.Update(&e.xxh64, sizeof(e.xxh64));
    m.files.push_back(e);
  }
  for (const auto& part : w.image_parts) {
    const fs::path p = w.out.path() / part.name;  // an absolute name stays itself
    m.files.push_back(FileEntry{part.name, part.bytes, part.xxh64 ? *part.xxh64 : HashFile(p)});
  }
  m.content_hash = content.digest();
  std::string text = ToJson(m).dump(1) + "\n";
  {
    FileWriter f(w.out.path() / kManifestFile);
    f.Append(text);
    f.Close();
  }
  {
    FileWriter f(w.out.path() / kManifestHashFile);
    f.Append(HexDigest(Hash64(text.data(), text.size())) + "\n");
    f.Close();
  }
  w.out.Commit();
  w.committed = true;
}

}  // namespace vlaf::store
