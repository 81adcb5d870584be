// Triage's named choices: the scoring method and how layer groups are scored. Names live only in
// the tables here (util/enum_names.h); the CLI and the pipeline file parse them, and everything
// past that boundary holds the values.
#pragma once

#include <array>
#include <utility>

#include "util/enum_names.h"

namespace vlaf::triage {

// What an episode is scored by (triage/scoring_method.h has each one's contract).
enum class Method {
  kGradient,        // the policy's per-example training-loss gradients
  kRepresentation,  // the policy's own features: the inputs of the same layers
  kEmbedding,       // the model-free baseline: the index's visual, instruction and trajectory embeddings
  kCounterfactual,  // how well a swapped instruction explains the episode against its own
};

// How the gradient features of the `--layer` patterns are scored: each pattern's on its own and
// the group that sets the seeds apart most (kBest), or all of them as one row (kJoint).
enum class LayerGroupChoice { kBest, kJoint };

}  // namespace vlaf::triage

namespace vlaf {

template <>
struct EnumNames<triage::Method> {
  static constexpr const char* kWhat = "method";
  static constexpr std::array<std::pair<triage::Method, const char*>, 4> kTable{{
      {triage::Method::kGradient, "gradient"},
      {triage::Method::kRepresentation, "representation"},
      {triage::Method::kEmbedding, "embedding"},
      {triage::Method::kCounterfactual, "counterfactual"},
  }};
};

template <>
struct EnumNames<triage::LayerGroupChoice> {
  static constexpr const char* kWhat = "layer_groups";
  static constexpr std::array<std::pair<triage::LayerGroupChoice, const char*>, 2> kTable{{
      {triage::LayerGroupChoice::kBest, "best"},
      {triage::LayerGroupChoice::kJoint, "joint"},
  }};
};

}  // namespace vlaf
