// Counterfactual instructions: how far the policy's actions move when word swaps
// (triage/word_swaps.h) are applied to an episode's instruction. Where the policy acts on the
// shortcut the swap names, it acts the same under either word, so its action distribution barely
// moves; where it grounds the word, the swap sends it elsewhere. Gradients and layer features
// cannot tell these episodes apart once the shortcut is learnt
// (docs/results/2026-12-20-triage-spurious-features.md); the swap asks the policy directly.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "policy/checkpoint.h"
#include "store/store.h"
#include "triage/word_swaps.h"

namespace vlaf::triage {

// Whether the swaps change `instruction` as `checkpoint`'s policy reads it: its token ids within the
// policy's instruction window (max_instruction_tokens). A swapped word past the window, or one that
// tokenises as the original does, changes nothing the policy sees, and an episode scored on it
// would look exactly like the shortcut. Thread safety: a pure function of its arguments.
bool SwapIsVisible(const policy::Checkpoint& checkpoint, const std::string& instruction, const WordSwaps& swaps);

// For each of `episodes` (all of datasets the checkpoint knows): the mean over its frames and
// action tokens of KL(p(a | o, instruction) || p(a | o, swapped instruction)), the action tokens'
// distributions over the action bins, teacher-forced on the demonstration as training sees it.
// A frame whose instruction no swap changes adds 0 (callers pick the episodes with SwapIsVisible).
// max_frames > 0: only that many of each episode's frames, evenly spaced (the swap proposal's
// screening, triage/swap_proposal.h); 0: every frame. Forward passes only; the model is in eval mode during the call
// and restored after. Throws Error naming the frame on an unreadable image. Requires batch_size > 0. Thread safety: one
// call per checkpoint at a time (it sets the model's mode).
std::vector<double> SwapDivergence(policy::Checkpoint& checkpoint, const store::Store& store,
                                   const std::vector<uint64_t>& episodes, const WordSwaps& swaps, int batch_size,
                                   size_t max_frames = 0);

// SwapDivergence for each of `swaps` over the same episodes: result[s][i] is swaps[s]'s for
// episodes[i]. Each frame's image is decoded and its own distribution computed once for all the
// swaps. Same requirements and thread safety.
std::vector<std::vector<double>> SwapDivergences(policy::Checkpoint& checkpoint, const store::Store& store,
                                                 const std::vector<uint64_t>& episodes,
                                                 const std::vector<WordSwaps>& swaps, int batch_size,
                                                 size_t max_frames = 0);

}  // namespace vlaf::triage
