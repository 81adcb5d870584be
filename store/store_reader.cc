#include <algorithm>
#include <bit>
#include <cstring>
#include <fstream>
#include <sstream>
#include <tuple>

#include <nlohmann/json.hpp>

#include "store/store.h"
#include "store/store_files.h"
#include "util/error.h"
#include "util/hash.h"
#include "util/mapped_file.h"

static_assert(std::endian::native == std::endian::little, "the store is little-endian and read in place");

namespace vlaf::store {

namespace fs = std::filesystem;

namespace {

template <typename T>
T Load(const uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}

}  // namespace

uint32_t FrameView::episode() const { return Load<uint32_t>(row_ + layout_->episode); }
uint32_t FrameView::step() const { return Load<uint32_t>(row_ + layout_->step); }
uint32_t FrameView::instruction() const { return Load<uint32_t>(row_ + layout_->instruction); }
uint32_t FrameView::flags() const { return Load<uint32_t>(row_ + layout_->flags); }
float FrameView::reward() const { return Load<float>(row_ + layout_->reward); }
const float* FrameView::action() const { return reinterpret_cast<const float*>(row_ + layout_->action); }
const float* FrameView::state() const { return reinterpret_cast<const float*>(row_ + layout_->state); }
uint64_t FrameView::image_offset(int c) const {
  return Load<uint64_t>(row_ + layout_->image_offset + 8 * static_cast<size_t>(c));
}
uint64_t FrameView::image_size(int c) const {
  return Load<uint64_t>(row_ + layout_->image_size + 8 * static_cast<size_t>(c));
}

struct Store::Files {
  MappedFile episodes, frames, strings, strings_idx, meta, meta_idx;
  std::vector<MappedFile> image_parts;
  std::vector<uint64_t> part_start;  // image_parts.size() + 1 offsets into the concatenation
};

Manifest ReadManifest(const fs::path& dir) {
  fs::path path = dir / kManifestFile;
  if (!fs::is_directory(dir)) Fail("{}: not a store directory (does not exist)", dir.string());
  std::ifstream in(path, std::ios::binary);
  if (!in) Fail("{}: cannot read manifest (is this a store?)", path.string());
  std::stringstream buf;
  buf << in.rdbuf();
  std::string text = buf.str();
  fs::path sum_path = dir / kManifestHashFile;
  std::ifstream sum_in(sum_path);
  std::string expected;
  if (!(sum_in >> expected)) Fail("{}: cannot read manifest checksum", sum_path.string());
  std::string actual = HexDigest(Hash64(text.data(), text.size()));
  if (expected != actual) {
    Fail("{}: xxh64 mismatch (manifest.xxh64 says {}, file hashes to {}): the manifest is corrupt", path.string(),
         expected, actual);
  }
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    Fail("{}: invalid JSON: {}", path.string(), e.what());
  }
  return ManifestFromJson(j, path.string());
}

std::unique_ptr<Store> Store::Open(const fs::path& dir) {
  Manifest m = ReadManifest(dir);
  auto files = std::make_unique<Files>(Files{MappedFile(dir / kEpisodesFile),
                                             MappedFile(dir / kFramesFile),
                                             MappedFile(dir / kStringsFile),
                                             MappedFile(dir / kStringsIndexFile),
                                             MappedFile(dir / kMetadataFile),
                                             MappedFile(dir / kMetadataIndexFile),
                                             {},
                                             {0}});
  for (const std::string& name : m.image_parts) {
    files->image_parts.emplace_back(dir / name);  // an absolute name (a referenced file) stays itself
    const MappedFile& part = files->image_parts.back();
    for (const FileEntry& f : m.files) {
      if (f.name == name && f.bytes != part.size()) {
        Fail("{}: image part is {} bytes, the manifest of {} says {}: {}", part.path().string(), part.size(),
             dir.string(), f.bytes,
             fs::path(name).is_absolute() ? "the referenced file has changed" : "truncated or not this store's file");
      }
    }
    files->part_start.push_back(files->part_start.back() + part.size());
  }
  FrameLayout layout(m.schema.action_dim(), m.schema.state_dim(), static_cast<int>(m.schema.cameras.size()));
  auto expect_size = [](const MappedFile& f, uint64_t bytes) {
    if (f.size() != bytes) {
      Fail("{}: size is {} bytes, the manifest implies {}: truncated or not this store's file", f.path().string(),
           f.size(), bytes);
    }
  };
  expect_size(files->episodes, m.num_episodes * sizeof(EpisodeRecord));
  expect_size(files->frames, m.num_frames * layout.stride);
  if (files->part_start.back() != m.image_bytes) {
    Fail("{}: the image parts hold {} bytes, the manifest says {}: truncated or not this store's files", dir.string(),
         files->part_start.back(), m.image_bytes);
  }
  expect_size(files->strings_idx, (m.num_strings + 1ull) * 8);
  expect_size(files->meta_idx, (m.num_episodes + 1ull) * 8);
  for (auto [idx, blob, n] : {std::tuple{&files->strings_idx, &files->strings, uint64_t{m.num_strings}},
                              std::tuple{&files->meta_idx, &files->meta, m.num_episodes}}) {
    auto* offs = reinterpret_cast<const uint64_t*>(idx->data());
    if (offs[n] != blob->size()) {
      Fail("{}: last offset {} does not match {} bytes of {}", idx->path().string(), offs[n], blob->size(),
           blob->path().filename().string());
    }
  }
  return std::unique_ptr<Store>(new Store(dir, std::move(m), std::move(files)));
}

Store::Store(fs::path dir, Manifest manifest, std::unique_ptr<Files> files)
    : dir_(std::move(dir)),
      manifest_(std::move(manifest)),
      layout_(manifest_.schema.action_dim(), manifest_.schema.state_dim(),
              static_cast<int>(manifest_.schema.cameras.size())),
      files_(std::move(files)) {}

Store::~Store() = default;

const EpisodeRecord& Store::episode(uint64_t i) const {
  if (i >= num_episodes()) Fail("{}: episode {} out of range ({} episodes)", dir_.string(), i, num_episodes());
  return reinterpret_cast<const EpisodeRecord*>(files_->episodes.data())[i];
}

FrameView Store::frame(uint64_t j) const {
  if (j >= num_frames()) Fail("{}: frame {} out of range ({} frames)", dir_.string(), j, num_frames());
  return FrameView(files_->frames.data() + j * layout_.stride, &layout_);
}

std::span<const uint8_t> Store::image(uint64_t j, int c) const {
  if (c < 0 || c >= num_cameras()) Fail("{}: camera {} out of range", dir_.string(), c);
  FrameView f = frame(j);
  const uint64_t off = f.image_offset(c), size = f.image_size(c);
  if (size == 0) return {};
  const auto& starts = files_->part_start;
  // The part holding `off`: the last one starting at or before it.
  const size_t k = static_cast<size_t>(std::upper_bound(starts.begin(), starts.end(), off) - starts.begin());
  if (k == 0 || k >= starts.size() || size > starts[k] - off) {
    Fail("{}: frame {} camera {} points past the end of its image part ({} bytes at offset {})", dir_.string(), j, c,
         size, off);
  }
  return files_->image_parts[k - 1].bytes().subspan(off - starts[k - 1], size);
}

std::string_view Store::str(uint32_t id) const {
  if (id >= num_strings()) Fail("{}: string {} out of range", dir_.string(), id);
  auto* offs = reinterpret_cast<const uint64_t*>(files_->strings_idx.data());
  uint64_t begin = offs[id], end = offs[id + 1];
  if (begin > end || end > files_->strings.size()) {
    Fail("{}: string {} has a bad offset", files_->strings_idx.path().string(), id);
  }
  return {reinterpret_cast<const char*>(files_->strings.data()) + begin, end - begin};
}

std::string_view Store::episode_metadata(uint64_t i) const {
  if (i >= num_episodes()) Fail("{}: episode {} out of range", dir_.string(), i);
  auto* offs = reinterpret_cast<const uint64_t*>(files_->meta_idx.data());
  uint64_t begin = offs[i], end = offs[i + 1];
  if (begin > end || end > files_->meta.size()) {
    Fail("{}: episode {} metadata has a bad offset", files_->meta_idx.path().string(), i);
  }
  return {reinterpret_cast<const char*>(files_->meta.data()) + begin, end - begin};
}

void Store::CopyColumn(size_t offset, int dim, uint64_t first, uint64_t n, float* out) const {
  if (first + n > num_frames()) Fail("{}: frames [{}, {}) out of range", dir_.string(), first, first + n);
  const size_t d = static_cast<size_t>(dim);
  for (uint64_t k = 0; k < n; ++k) {
    std::memcpy(out + k * d, files_->frames.data() + (first + k) * layout_.stride + offset, d * sizeof(float));
  }
}

void Store::CopyActions(uint64_t first, uint64_t n, float* out) const {
  CopyColumn(layout_.action, action_dim(), first, n, out);
}

void Store::CopyStates(uint64_t first, uint64_t n, float* out) const {
  CopyColumn(layout_.state, state_dim(), first, n, out);
}

}  // namespace vlaf::store
