#include "triage/swap_divergence.h"

#include <torch/torch.h>

#include <algorithm>
#include <map>

#include "policy/frame_batches.h"
#include "policy/scoring.h"
#include "triage/episode_means.h"

namespace vlaf::triage {
namespace {

// At most `per_episode` frames of each episode's run in `frames` (which EpisodeFrames groups by
// episode), evenly spaced over it; all of them when per_episode is 0.
std::vector<policy::FrameExample> EvenlySpaced(const std::vector<policy::FrameExample>& frames, size_t per_episode) {
  if (per_episode == 0) return frames;
  std::vector<policy::FrameExample> out;
  for (size_t begin = 0; begin < frames.size();) {
    size_t end = begin;
    while (end < frames.size() && frames[end].episode == frames[begin].episode) ++end;
    const size_t n = end - begin, k = std::min(n, per_episode);
    for (size_t i = 0; i < k; ++i) out.push_back(frames[begin + (2 * i + 1) * n / (2 * k)]);
    begin = end;
  }
  return out;
}

}  // namespace

bool SwapIsVisible(const policy::Checkpoint& ck, const std::string& instruction, const WordSwaps& swaps) {
  const std::string swapped = SwapWords(instruction, swaps);
  if (swapped == instruction) return false;
  const int l = ck.config.max_instruction_tokens;
  return ck.instruction.Encode(instruction, l) != ck.instruction.Encode(swapped, l);
}

std::vector<std::vector<double>> SwapDivergences(policy::Checkpoint& ck, const store::Store& store,
                                                 const std::vector<uint64_t>& episodes,
                                                 const std::vector<WordSwaps>& swaps, int batch_size,
                                                 size_t max_frames) {
  using policy::FrameExample;
  torch::NoGradGuard no_grad;
  policy::VlaModel& model = ck.model;
  const bool was_training = model->is_training();
  model->eval();
  const policy::Encoders enc = policy::EncodersFor(ck, store);
  const std::vector<FrameExample> frames =
      EvenlySpaced(policy::EpisodeFrames(store, episodes, policy::DatasetsOf(ck, store)), max_frames);
  SwapEpisodeMeans means(episodes, swaps.size());
  std::vector<size_t> index(frames.size());
  for (size_t i = 0; i < index.size(); ++i) index[i] = i;
  const int bins = model->config.action_bins, first = model->vocab_size - bins, l = enc.instruction_tokens;
  for (size_t start = 0; start < frames.size(); start += static_cast<size_t>(batch_size)) {
    const size_t n = std::min(frames.size() - start, static_cast<size_t>(batch_size));
    // The images are decoded and the own distribution computed once; each swap changes only the
    // instruction's token ids.
    policy::Batch batch = policy::MakeBatch(store, frames, index.data() + start, n, enc);
    auto log_probs = [&](policy::Batch& b) {
      const policy::BatchTensors t = policy::AsTensors(b, enc, model->config.action_dim);
      return torch::log_softmax(model->forward(t.images, t.instruction, t.actions, t.state).narrow(-1, first, bins),
                                -1);
    };
    const torch::Tensor own = log_probs(batch);
    std::vector<size_t> slots(n);
    for (size_t i = 0; i < n; ++i) slots[i] = means.CountFrame(frames[start + i].episode);
    for (size_t s = 0; s < swaps.size(); ++s) {
      for (size_t i = 0; i < n; ++i) {
        const store::FrameView f = store.frame(frames[start + i].frame);
        const auto ids = enc.instruction->Encode(SwapWords(std::string(store.str(f.instruction())), swaps[s]), l);
        std::copy(ids.begin(), ids.end(), batch.instruction.begin() + static_cast<std::ptrdiff_t>(i * l));
      }
      const torch::Tensor swapped = log_probs(batch);
      // KL per frame, averaged over its action tokens.
      const torch::Tensor kl = (own.exp() * (own - swapped)).sum(-1).mean(-1).to(torch::kFloat64).contiguous();
      const double* k = kl.data_ptr<double>();
      for (size_t i = 0; i < n; ++i) means.Add(s, slots[i], k[i]);
    }
  }
  if (was_training) model->train();
  return std::move(means).Means();
}

std::vector<double> SwapDivergence(policy::Checkpoint& ck, const store::Store& store,
                                   const std::vector<uint64_t>& episodes, const WordSwaps& swaps, int batch_size,
                                   size_t max_frames) {
  return SwapDivergences(ck, store, episodes, {swaps}, batch_size, max_frames)[0];
}

}  // namespace vlaf::triage
