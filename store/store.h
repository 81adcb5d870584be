// The store: the compact, memory-mappable binary form of robot demonstrations that every stage
// reads. Ingest writes it; index, splits, triage and unlearn only read it. The on-disk format is
// the contract between stages and is specified in docs/store-format.md.
//
// A store is a directory: manifest.json (schema, datasets, statistics, file hashes), fixed-width
// little-endian tables episodes.bin and frames.bin, an image blob in parts (images.NNNNN.bin, one
// or more per dataset, or source files referenced in place) holding each source image's encoded
// bytes as they were, an interned strings table (strings.bin + strings.idx) and
// per-episode metadata as JSON (episode_meta.bin + episode_meta.idx).
//
// Episode, frame, string and dataset ids are 0-based row indices into their tables.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "store/manifest.h"

namespace vlaf::store {

// One row of episodes.bin, exactly as laid out on disk (56 bytes).
struct EpisodeRecord {
  uint64_t id;             // == row index
  uint32_t dataset;        // index into Manifest::datasets
  uint32_t source_file;    // string id: the source file this episode came from
  uint64_t source_record;  // record (TFRecord) or row (Parquet) index within that file
  uint32_t instruction;    // string id of the instruction at step 0 (0 = none)
  uint32_t task;           // string id of the task name (0 = none)
  uint64_t first_frame;    // frame id of step 0; the episode's frames are contiguous
  uint32_t length;         // number of frames
  uint32_t reserved;       // 0
  uint64_t content_hash;   // xxHash64 of the actions and encoded images, see docs
};
static_assert(sizeof(EpisodeRecord) == 56);

// Flag bits of a frame.
enum FrameFlags : uint32_t { kIsFirst = 1, kIsLast = 2, kIsTerminal = 4 };

// A read-only view of one row of frames.bin. Valid while its Store lives.
class FrameView {
 public:
  FrameView(const uint8_t* row, const FrameLayout* layout) : row_(row), layout_(layout) {}
  uint32_t episode() const;
  uint32_t step() const;
  uint32_t instruction() const;  // string id of this step's instruction
  uint32_t flags() const;
  bool is_first() const { return (flags() & kIsFirst) != 0; }
  bool is_last() const { return (flags() & kIsLast) != 0; }
  bool is_terminal() const { return (flags() & kIsTerminal) != 0; }
  float reward() const;
  // action_dim() / state_dim() floats. Dims a frame's dataset lacks hold 0.
  const float* action() const;
  const float* state() const;
  // Byte offset into the concatenated image parts and size of camera `c`'s image; size 0 means
  // no image.
  uint64_t image_offset(int c) const;
  uint64_t image_size(int c) const;

 private:
  const uint8_t* row_;
  const FrameLayout* layout_;
};

// A store opened for reading. Every table is memory-mapped; nothing is read until touched.
// Thread-safe for concurrent readers.
class Store {
 public:
  // Opens the store directory `dir`: parses and checks manifest.json against manifest.xxh64,
  // maps the tables and checks their sizes against the manifest. Does not hash the tables (see
  // Verify). Throws Error naming the file on any problem.
  static std::unique_ptr<Store> Open(const std::filesystem::path& dir);
  ~Store();

  const std::filesystem::path& dir() const { return dir_; }
  const Manifest& manifest() const { return manifest_; }
  uint64_t num_episodes() const { return manifest_.num_episodes; }
  uint64_t num_frames() const { return manifest_.num_frames; }
  uint32_t num_strings() const { return manifest_.num_strings; }
  int action_dim() const { return manifest_.schema.action_dim(); }
  int state_dim() const { return manifest_.schema.state_dim(); }
  int num_cameras() const { return static_cast<int>(manifest_.schema.cameras.size()); }

  // Requires i < num_episodes(). The reference points into the mapping.
  const EpisodeRecord& episode(uint64_t i) const;
  // Requires j < num_frames().
  FrameView frame(uint64_t j) const;
  // Encoded bytes (JPEG/PNG as in the source) of camera `c` at frame `j`, pointing into the
  // mapping: zero-copy. Empty when that frame has no image for the camera.
  std::span<const uint8_t> image(uint64_t j, int c) const;
  // Requires id < num_strings(). Points into the mapping.
  std::string_view str(uint32_t id) const;
  // The source's episode-level metadata of episode `i` as a JSON object text ("{}" when the
  // source has none): RLDS episode_metadata features, LeRobot episode fields, benchmark labels.
  std::string_view episode_metadata(uint64_t i) const;

  // Batch copies into compact row-major matrices: frames [first, first + n) into
  // out[n * action_dim()] (resp. state_dim()). Requires first + n <= num_frames().
  void CopyActions(uint64_t first, uint64_t n, float* out) const;
  void CopyStates(uint64_t first, uint64_t n, float* out) const;

 private:
  struct Files;
  Store(std::filesystem::path dir, Manifest manifest, std::unique_ptr<Files> files);
  void CopyColumn(size_t offset, int dim, uint64_t first, uint64_t n, float* out) const;

  std::filesystem::path dir_;
  Manifest manifest_;
  FrameLayout layout_;
  std::unique_ptr<Files> files_;
};

// One episode to append, in the dataset's own dimensions (T = number of steps).
struct EpisodeData {
  std::string source_file;
  uint64_t source_record = 0;
  std::string task;                       // may be empty
  std::vector<std::string> instructions;  // T entries (empty strings allowed)
  std::vector<float> actions;             // T x dataset action dim, row-major
  std::vector<float> states;              // T x dataset state dim, row-major
  std::vector<float> rewards;             // T
  std::vector<uint32_t> flags;            // T, FrameFlags bits
  std::vector<std::string> images;        // T x dataset cameras, row-major; "" = no image
  // Optional, parallel to `images`: where each image's bytes already lie in a file outside the
  // store, as (handle from StoreWriter::AddExternalImagePart, byte offset in that file). When
  // set, the store references the bytes in place instead of copying them; `images` still holds
  // them, for the content hash and the checks.
  std::vector<std::pair<uint32_t, uint64_t>> image_refs;
  std::string metadata = "{}";  // episode-level metadata, a JSON object text

  size_t num_steps() const { return rewards.size(); }
};

// Writes a new store. Everything goes to a temporary sibling directory; Commit() computes the
// statistics and hashes, writes the manifest last and renames the directory into place. A writer
// destroyed or killed before Commit() leaves what was at `dir` before (or nothing) untouched.
class StoreWriter {
 public:
  // Starts a store at `dir`. With `base` non-null, the new store begins as a copy of `base`'s
  // datasets and episodes (to add sources to an existing store); `base` may live at `dir`.
  explicit StoreWriter(const std::filesystem::path& dir, const Store* base = nullptr);
  ~StoreWriter();
  StoreWriter(const StoreWriter&) = delete;
  StoreWriter& operator=(const StoreWriter&) = delete;

  // Declares a dataset and returns its index. Its cameras join the store's cameras by name; a
  // camera name already present with another shape or codec is an Error, as is a dataset name
  // already in the store.
  uint32_t AddDataset(const DatasetSpec& spec);

  // Appends one episode of dataset `dataset` and returns its episode id. Throws Error (naming
  // `data.source_file` and record) when the array sizes do not match the dataset's dims.
  uint64_t AddEpisode(uint32_t dataset, const EpisodeData& data);

  // Makes the file at `path` (outside the store, `bytes` long, xxHash64 `xxh64`) the next part
  // of the image blob, after the images added so far, and returns its handle for
  // EpisodeData::image_refs. The store then reads those images from the file in place: the file
  // must stay where it is, unchanged (Store::Open checks its size, Verify its hash). Ingest
  // --images reference uses the source shards so, instead of copying their image bytes.
  uint32_t AddExternalImagePart(const std::filesystem::path& path, uint64_t bytes, uint64_t xxh64);

  // Adds one dataset made of the episodes of `parts`, in order: committed stores that each hold
  // exactly one dataset, all declared alike (the shares of one source that several processes
  // ingested). The store comes out as if one writer had added every part's episodes with
  // AddEpisode (same ids, strings, frames and image offsets). The parts' image files are moved
  // into this store, not copied: the parts must be on its file system (under temp_dir()) and
  // are left without images. Returns the dataset's index. Throws Error naming the part that
  // holds another number of datasets or declares its dataset differently.
  uint32_t AddDatasetFromParts(std::span<const std::filesystem::path> parts);

  // The temporary directory the store is written in until Commit(); removed with the writer
  // unless committed. Parts for AddDatasetFromParts belong below it.
  const std::filesystem::path& temp_dir() const;

  // Records in the manifest that a source episode of `dataset` was left out, and why.
  void NoteSkipped(uint32_t dataset, const std::string& reason);

  // Finishes the store: builds frames.bin in the store's final dimensions, computes statistics,
  // hashes every file, writes the manifest and renames into place. Throws Error on failure.
  void Commit();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Recomputes the xxHash64 of every file listed in the manifest (and of the manifest itself).
// Returns one message per mismatching or missing file, each naming the file; empty when intact.
std::vector<std::string> Verify(const std::filesystem::path& dir);

}  // namespace vlaf::store
