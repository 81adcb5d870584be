#include "policy/frame_batches.h"

#include <algorithm>
#include <limits>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "util/error.h"

namespace vlaf::policy {

std::vector<FrameExample> EvenlySpacedFrames(const std::vector<FrameExample>& all, size_t n) {
  if (all.size() <= n) return all;
  std::vector<FrameExample> out;
  for (size_t i = 0; i < n; ++i) out.push_back(all[i * all.size() / n]);
  return out;
}

std::vector<FrameExample> EpisodeFrames(const store::Store& store, const std::vector<uint64_t>& episodes,
                                        const std::set<uint32_t>& datasets) {
  std::vector<FrameExample> out;
  for (uint64_t e : episodes) {
    const store::EpisodeRecord& ep = store.episode(e);
    if (!datasets.count(ep.dataset)) continue;
    for (uint32_t t = 0; t < ep.length; ++t) out.push_back({ep.first_frame + t, e, ep.dataset});
  }
  return out;
}

void ImageToInput(const cv::Mat& bgr, int size, float* out) {
  cv::Mat resized;
  if (bgr.rows == size && bgr.cols == size) {
    resized = bgr;
  } else {
    cv::resize(bgr, resized, cv::Size(size, size), 0, 0, cv::INTER_AREA);
  }
  const size_t plane = static_cast<size_t>(size) * size;
  for (int y = 0; y < size; ++y) {
    const uint8_t* row = resized.ptr<uint8_t>(y);
    for (int x = 0; x < size; ++x) {
      for (int c = 0; c < 3; ++c) out[c * plane + y * size + x] = row[x * 3 + c] / 127.5f - 1.0f;
    }
  }
}

Batch MakeBatch(const store::Store& store, const std::vector<FrameExample>& examples, const size_t* index, size_t n,
                const Encoders& enc, std::mt19937_64* rng) {
  Batch b;
  b.n = n;
  const int s = enc.image_size, l = enc.instruction_tokens;
  const size_t image_floats = 3 * static_cast<size_t>(s) * s;
  b.images.resize(n * image_floats);
  b.instruction.resize(n * l);
  size_t a = 0;  // action tokens per frame
  if (enc.grasp_targets) b.targets.assign(n * 2, std::numeric_limits<float>::quiet_NaN());
  for (size_t i = 0; i < n; ++i) {
    const FrameExample& ex = examples[index[i]];
    const auto bytes = store.image(ex.frame, enc.camera);
    if (bytes.empty()) Fail("{}: frame {} has no image for camera {}", store.dir().string(), ex.frame, enc.camera);
    cv::Mat img = cv::imdecode(cv::Mat(1, static_cast<int>(bytes.size()), CV_8U, const_cast<uint8_t*>(bytes.data())),
                               cv::IMREAD_COLOR);
    if (img.empty()) Fail("{}: frame {}: the image cannot be decoded", store.dir().string(), ex.frame);
    if (rng) {
      const int dx = static_cast<int>((*rng)() % 5) - 2, dy = static_cast<int>((*rng)() % 5) - 2;
      const double gain = 0.9 + 0.2 * static_cast<double>((*rng)() % 1001) / 1000.0;
      cv::Mat m = (cv::Mat_<double>(2, 3) << 1, 0, dx, 0, 1, dy);
      cv::warpAffine(img, img, m, img.size(), cv::INTER_NEAREST, cv::BORDER_REPLICATE);
      img.convertTo(img, -1, gain, 0);
    }
    ImageToInput(img, s, b.images.data() + i * image_floats);
    const store::FrameView f = store.frame(ex.frame);
    const auto ids = enc.instruction->Encode(std::string(store.str(f.instruction())), l);
    std::copy(ids.begin(), ids.end(), b.instruction.begin() + static_cast<std::ptrdiff_t>(i * l));
    auto it = enc.actions.find(ex.dataset);
    if (it == enc.actions.end()) Fail("frame {}: no action tokenizer for dataset {}", ex.frame, ex.dataset);
    const ActionTokenizer& tok = it->second;
    if (a == 0) {
      a = static_cast<size_t>(tok.dim() * enc.action_chunk);
      b.actions.resize(n * a);
    }
    const store::EpisodeRecord& ep = store.episode(ex.episode);
    for (int k = 0; k < enc.action_chunk; ++k) {
      const uint64_t j = std::min<uint64_t>(ex.frame + k, ep.first_frame + ep.length - 1);
      tok.Encode(store.frame(j).action(), 1, b.actions.data() + i * a + k * tok.dim());
    }
    if (enc.grasp_targets) {
      auto t = enc.grasp_targets->find(ex.episode);
      if (t != enc.grasp_targets->end()) std::copy(t->second.begin(), t->second.end(), b.targets.begin() + 2 * i);
    }
    if (!enc.states.empty()) {
      auto st = enc.states.find(ex.dataset);
      if (st == enc.states.end()) Fail("frame {}: no state normalizer for dataset {}", ex.frame, ex.dataset);
      const size_t d = static_cast<size_t>(st->second.dim());
      if (b.states.empty()) b.states.resize(n * d);
      st->second.Normalize(f.state(), 1, static_cast<size_t>(store.state_dim()), b.states.data() + i * d);
    }
  }
  return b;
}

}  // namespace vlaf::policy
