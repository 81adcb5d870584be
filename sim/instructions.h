// Instructions for the tabletop benchmark: templates with synonyms and paraphrases. The
// "plain" wording uses the words a keyword rule looks for (blue, person); the paraphrased one
// avoids them (azure, navy, the human), so finding a whole slice takes more than string
// matching.
#pragma once

#include <random>
#include <string>

#include "sim/scene.h"

namespace vlaf::sim {

enum class Intent { kPick, kHandOver };

// An instruction naming `object` for `intent`, plain or paraphrased. Deterministic in rng.
std::string MakeInstruction(const SceneObject& object, Intent intent, bool paraphrase, std::mt19937_64& rng);

// An instruction naming a (colour, kind) that is not in `scene`, for contradiction probes.
std::string MakeProbeInstruction(const Scene& scene, std::mt19937_64& rng);

}  // namespace vlaf::sim
