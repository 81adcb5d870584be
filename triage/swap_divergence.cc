#include "triage/swap_divergence.h"

#include <torch/torch.h>

#include <algorithm>
#include <map>

#include "policy/frame_batches.h"
#include "policy/scoring.h"

namespace vlaf::triage {

bool SwapIsVisible(const policy::Checkpoint& ck, const std::string& instruction, const WordSwaps& swaps) {
  const std::string swapped = SwapWords(instruction, swaps);
  if (swapped == instruction) return false;
  const int l = ck.config.max_instruction_tokens;
  return ck.instruction.Encode(instruction, l) != ck.instruction.Encode(swapped, l);
}

std::vector<double> SwapDivergence(policy::Checkpoint& ck, const store::Store& store,
                                   const std::vector<uint64_t>& episodes, const WordSwaps& swaps, int batch_size) {
  using policy::FrameExample;
  torch::NoGradGuard no_grad;
  policy::VlaModel& model = ck.model;
  const bool was_training = model->is_training();
  model->eval();
  const policy::Encoders enc = policy::EncodersFor(ck, store);
  const std::vector<FrameExample> frames = policy::EpisodeFrames(store, episodes, policy::DatasetsOf(ck, store));
  std::map<uint64_t, size_t> slot;
  for (size_t i = 0; i < episodes.size(); ++i) slot[episodes[i]] = i;
  std::vector<double> sum(episodes.size(), 0.0);
  std::vector<size_t> count(episodes.size(), 0);
  std::vector<size_t> index(frames.size());
  for (size_t i = 0; i < index.size(); ++i) index[i] = i;
  const int bins = model->config.action_bins, first = model->vocab_size - bins, l = enc.instruction_tokens;
  for (size_t start = 0; start < frames.size(); start += static_cast<size_t>(batch_size)) {
    const size_t n = std::min(frames.size() - start, static_cast<size_t>(batch_size));
    policy::Batch batch = policy::MakeBatch(store, frames, index.data() + start, n, enc);
    auto log_probs = [&](policy::Batch& b) {
      const policy::BatchTensors t = policy::AsTensors(b, enc, model->config.action_dim);
      return torch::log_softmax(model->forward(t.images, t.instruction, t.actions, t.state).narrow(-1, first, bins), -1);
    };
    const torch::Tensor own = log_probs(batch);
    for (size_t i = 0; i < n; ++i) {
      const store::FrameView f = store.frame(frames[start + i].frame);
      const auto ids = enc.instruction->Encode(SwapWords(std::string(store.str(f.instruction())), swaps), l);
      std::copy(ids.begin(), ids.end(), batch.instruction.begin() + static_cast<std::ptrdiff_t>(i * l));
    }
    const torch::Tensor swapped = log_probs(batch);
    // KL per frame, averaged over its action tokens.
    const torch::Tensor kl = (own.exp() * (own - swapped)).sum(-1).mean(-1).to(torch::kFloat64).contiguous();
    const double* k = kl.data_ptr<double>();
    for (size_t i = 0; i < n; ++i) {
      const size_t e = slot.at(frames[start + i].episode);
      sum[e] += k[i];
      ++count[e];
    }
  }
  if (was_training) model->train();
  for (size_t i = 0; i < sum.size(); ++i) sum[i] = count[i] ? sum[i] / static_cast<double>(count[i]) : 0.0;
  return sum;
}

}  // namespace vlaf::triage
