// What one shard or data file decodes to, and how it joins the store: the common tail of
// every ingest path (private to ingest/).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "ingest/ingest.h"
#include "store/store.h"
#include "util/progress.h"

namespace vlaf::ingest {

struct DecodedBatch {
  std::vector<store::EpisodeData> episodes;
  std::vector<std::string> skipped;  // why each left-out episode was left out
  // RLDS --images reference: the shard the episodes' image_refs point into (their handles are
  // set when the batch joins the store), its size and xxHash64.
  std::filesystem::path file;
  uint64_t file_bytes = 0, file_xxh64 = 0;
};

// Appends the batch's episodes to dataset `dataset` of `writer` in order, notes its skipped
// episodes in the manifest, and counts everything into `summary` and `progress`.
void AddBatch(DecodedBatch&& batch, uint32_t dataset, store::StoreWriter* writer, IngestSummary* summary,
              Progress* progress);

}  // namespace vlaf::ingest
