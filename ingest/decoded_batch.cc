#include "ingest/decoded_batch.h"

namespace vlaf::ingest {

void AddBatch(DecodedBatch&& batch, uint32_t dataset, store::StoreWriter* writer, IngestSummary* summary,
              Progress* progress) {
  if (!batch.file.empty()) {
    const uint32_t part = writer->AddExternalImagePart(batch.file, batch.file_bytes, batch.file_xxh64);
    for (store::EpisodeData& e : batch.episodes) {
      for (auto& ref : e.image_refs) ref.first = part;
    }
  }
  for (const store::EpisodeData& e : batch.episodes) {
    for (const auto& img : e.images) summary->image_bytes += img.size();
    summary->frames += e.num_steps();
    summary->episodes += 1;
    writer->AddEpisode(dataset, e);
  }
  for (auto& why : batch.skipped) {
    writer->NoteSkipped(dataset, why);
    summary->skipped.push_back(std::move(why));
  }
  progress->Advance(batch.episodes.size() + batch.skipped.size());
}

}  // namespace vlaf::ingest
