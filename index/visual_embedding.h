// Model-free visual embeddings: per-frame OpenCV descriptors (HSV colour histogram, a small Lab
// thumbnail, HOG), reduced and whitened with PCA (Eigen), L2-normalised; per episode, the
// normalised projection of the mean frame descriptor.
#pragma once

#include <vector>

#include "store/store.h"

namespace vlaf::index {

inline constexpr int kRawVisualDim = 128 + 192 + 324;  // histogram + thumbnail + HOG

// The raw descriptor of one encoded image (kRawVisualDim floats). Throws Error if undecodable.
std::vector<float> VisualDescriptor(std::span<const uint8_t> encoded);

struct VisualEmbeddings {
  int dim = 0;
  std::vector<float> frames;    // num_frames x dim; zero rows for frames without an image
  std::vector<float> episodes;  // num_episodes x dim
};

// Embeds every frame of `store` (its first camera that has an image at that frame) and pools
// per episode. PCA keeps `dim` components, fitted on at most `pca_sample` frames spread evenly
// over the store. Deterministic.
VisualEmbeddings EmbedVisual(const store::Store& store, int dim = 64, size_t pca_sample = 20000);

}  // namespace vlaf::index
