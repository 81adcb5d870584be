#include "ingest/decoded_batch.h"

namespace vlaf::ingest {

void AddBatch(DecodedBatch&& batch, uint32_t dataset, store::StoreWriter* writer,
              IngestSummary* summary, Progress* progress) {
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
