// Ingest: reads robot demonstrations in their published formats and appends them to a store.
//
// RLDS / TFDS (Open X-Embodiment): TFRecord shards of tf.train.Example episodes, decoded as
// features.json describes, mapped to store fields by a per-dataset YAML in configs/datasets/.
// Images go into the store as the source's encoded bytes; every record's CRC is checked.
//
// LeRobot (codebase v2.0, v2.1, v3.0): info.json, episodes and tasks metadata, Parquet data
// files read by the project's own Parquet reader, image features from the Parquet (bytes kept),
// video features decoded from mp4 at each frame's timestamp and stored as PNG or JPEG.
//
// Zarr (Diffusion Policy replay buffers, e.g. PushT's pusht_cchi_v7_replay.zarr): Zarr v2 arrays
// with one row per frame and meta/episode_ends, blosc chunks, mapped by a format: zarr dataset
// config; image arrays (pixel values 0..255 in any numeric dtype) are stored as PNG.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "store/store.h"

namespace vlaf::ingest {

// The part of one source a process reads when several ingest it together (the ranks of an
// mpirun or srun job): the byte-balanced contiguous run `part` of `parts` of its files (RLDS
// shards, LeRobot data files; for Zarr, groups of episodes balanced by frames). Concatenating the
// parts' episodes in part order gives the source's episodes in order. {0, 1}: all of it.
struct Share {
  int part = 0;
  int parts = 1;
};

struct RldsOptions {
  std::filesystem::path dir;         // TFDS version directory (dataset_info.json, shards), or a
                                     // directory holding exactly one (ResolveTfdsDir)
  std::string split;                 // one split, or "" for every split in dataset_info.json
  std::filesystem::path config;      // dataset YAML; empty: look it up in config_dir by name
  std::filesystem::path config_dir;  // the configs/ root (empty: DefaultConfigDir()): dataset
                                     // YAMLs are config_dir/datasets/*.yaml
  bool infer_config = true;          // no config found: infer the mapping from features.json
                                     // (logged); false: refuse such a dataset
  bool verify_crc = true;
  bool skip_bad_episodes = false;  // --on-error=skip: skip, count and list a bad episode
  int threads = 1;                 // shards decoded at once (memory: ~threads + 1 shards)
  Share share;
  // --images reference: the store reads each image in place from its shard (the JPEG bytes of a
  // tf.Example are stored verbatim) instead of holding a copy. Ingest then writes only the
  // tables; the shards must stay where they are, unchanged (`vlaf store verify` checks them).
  bool reference_images = false;
};

struct LerobotOptions {
  std::filesystem::path dir;         // the dataset root (meta/, data/, videos/)
  std::string name;                  // dataset name in the store; empty: the directory name
  std::vector<std::string> cameras;  // empty: every camera; {"none"}: the tables alone
  std::string instruction;           // non-empty: every step's instruction (as the paper
                                     // injects one for PushT); else the LeRobot task text
  std::string video_codec = "png";   // how decoded video frames are stored: "png" or "jpeg"
  int jpeg_quality = 95;
  bool skip_bad_episodes = false;
  int threads = 1;  // data files decoded at once
  Share share;
};

struct ZarrOptions {
  std::filesystem::path dir;         // the Zarr group (holding .zgroup, data/, meta/)
  std::string name;                  // dataset name in the store; empty: the directory stem
  std::filesystem::path config;      // format: zarr dataset YAML; empty: the config in
                                     // config_dir/datasets/ naming the directory stem
  std::filesystem::path config_dir;  // the configs/ root (empty: DefaultConfigDir())
  std::string instruction;           // non-empty: every step's instruction; else the config's
                                     // task_text
  bool skip_bad_episodes = false;
  int threads = 1;  // groups of episodes decoded (PNG-encoded) at once
  Share share;
};

struct IngestSummary {
  std::string dataset;
  std::filesystem::path config;
  uint64_t episodes = 0;
  uint64_t frames = 0;
  uint64_t image_bytes = 0;
  std::vector<std::filesystem::path> files;
  std::vector<std::string> skipped;  // one message per skipped episode (skip_bad_episodes)
};

// The TFDS version directory `dir` names: `dir` itself when it holds dataset_info.json, else its
// one NAME/VERSION/ or VERSION/ subdirectory that does (a TFDS data_dir or dataset directory, as
// `vlaf synth tabletop --out` writes). Throws Error naming the candidates when there are several,
// or `dir` when there is none.
std::filesystem::path ResolveTfdsDir(const std::filesystem::path& dir);

// Appends every episode of the RLDS dataset at `options.dir` to `writer` as one new dataset.
// Throws Error naming the file, the record (and step) and what was wrong on any bad input;
// the caller then abandons the writer, so no partial store is committed.
IngestSummary IngestRlds(const RldsOptions& options, store::StoreWriter* writer);

// What a reader of labels needs from one RLDS episode, decoded as IngestRlds decodes it.
struct RldsEpisodeLabels {
  std::string metadata;     // the store's episode metadata JSON (the episode-level features)
  std::string instruction;  // the first step's
  std::string origin;       // "SHARD record N", for messages
};

// Every episode of `options.dir`'s split(s), in store order, without frames (`vlaf sim eval`
// resets scenes from labels alone). An empty config_dir means DefaultConfigDir(). Errors as
// IngestRlds; skip_bad_episodes and threads are not used.
std::vector<RldsEpisodeLabels> ReadRldsLabels(const RldsOptions& options);

// Appends every episode of the LeRobot dataset at `options.dir` as one new dataset. Errors as
// IngestRlds: file, row and reason.
IngestSummary IngestLerobot(const LerobotOptions& options, store::StoreWriter* writer);

// Appends every episode of the Zarr replay buffer at `options.dir` as one new dataset: actions,
// states (the config's columns), images as PNG, the config's episode_fields' first rows as
// episode metadata, reward 0. Errors as IngestRlds: array file, chunk or row, and reason.
IngestSummary IngestZarr(const ZarrOptions& options, store::StoreWriter* writer);

// One dataset directory to read: its format and that format's options. `threads`,
// `skip_bad_episodes` and an empty `config_dir` are set by IngestSources from the job.
struct Source {
  enum class Format { kRlds, kLerobot, kZarr };
  Format format = Format::kRlds;
  RldsOptions rlds;        // read when format is kRlds
  LerobotOptions lerobot;  // read when format is kLerobot
  ZarrOptions zarr;        // read when format is kZarr
};

struct IngestJob {
  std::vector<Source> sources;
  std::filesystem::path out;       // the store directory, replaced atomically on commit
  bool append = false;             // keep the datasets already in `out` and add these
  bool skip_bad_episodes = false;  // --on-error=skip for every source
  int threads = 0;                 // files decoded at once per process; 0: this machine's
                                   // cores over the processes running on it
};

// The one way sources become a store (`vlaf ingest` and `vlaf run` both call it): each source
// in order as one new dataset, RLDS dataset configs looked up under DefaultConfigDir() unless a
// source names its own, one commit once every source succeeded. Returns one summary per
// source. Throws Error as IngestRlds / IngestLerobot do; then nothing is committed and `out`
// keeps what it held.
//
// Under mpirun (World::Get().size() > 1) every rank must call it with the same job. Each rank
// ingests its Share of every source into a part store below the new store's temporary
// directory (so `out` must be on a file system every rank sees); rank 0 then merges the parts,
// moving their image files rather than copying them, and commits. The store is the one a
// single process makes from the same job: same episodes, frames, strings, statistics and
// content hash; only the image blob is cut into more parts. A rank that fails fails the job on
// every rank with its message, and nothing is committed. Every rank returns the summaries.
std::vector<IngestSummary> IngestSources(const IngestJob& job);

}  // namespace vlaf::ingest
