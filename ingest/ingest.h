// Ingest: reads robot demonstrations in their published formats and appends them to a store.
//
// RLDS / TFDS (Open X-Embodiment): TFRecord shards of tf.train.Example episodes, decoded as
// features.json describes, mapped to store fields by a per-dataset YAML in configs/datasets/.
// Images go into the store as the source's encoded bytes; every record's CRC is checked.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "store/store.h"

namespace vlaf::ingest {

struct RldsOptions {
  std::filesystem::path dir;          // TFDS version directory (dataset_info.json, shards)
  std::string split;                  // one split, or "" for every split in dataset_info.json
  std::filesystem::path config;       // dataset YAML; empty: look it up in config_dir by name
  std::filesystem::path config_dir;   // where the configs/datasets/*.yaml live
  bool verify_crc = true;
};

struct IngestSummary {
  std::string dataset;
  std::filesystem::path config;
  uint64_t episodes = 0;
  uint64_t frames = 0;
  uint64_t image_bytes = 0;
  std::vector<std::filesystem::path> files;
};

// Appends every episode of the RLDS dataset at `options.dir` to `writer` as one new dataset.
// Throws Error naming the file, the record (and step) and what was wrong on any bad input;
// the caller then abandons the writer, so no partial store is committed.
IngestSummary IngestRlds(const RldsOptions& options, store::StoreWriter* writer);

// Where vlaf looks for configs/: $VLAF_CONFIG_DIR if set, else the source tree it was built
// from.
std::filesystem::path DefaultConfigDir();

}  // namespace vlaf::ingest
