// The frames an unlearning run forgets (internal to unlearn/): the forget set D_f of the train
// split, as UnlearnConfig::forget_frames says, for the built-in and the TorchScript runs alike.
#pragma once

#include <cstdint>
#include <set>
#include <vector>

#include "policy/frame_batches.h"
#include "splits/splits.h"
#include "store/store.h"
#include "unlearn/unlearn_config.h"

namespace vlaf::unlearn {

// The frames of the train split's forget episodes of `datasets`: all of them, or with
// config.forget_frames "approach" each episode's frames up to and including its first contact
// under the splits' contact rule (SplitsDir::contact_rule). Throws Error naming the splits when
// "approach" is asked of a request without a contact rule, or the approach leaves no frame.
std::vector<policy::FrameExample> ForgetFrames(const splits::SplitsDir& splits, const store::Store& store,
                                               const std::set<uint32_t>& datasets, const UnlearnConfig& config);

}  // namespace vlaf::unlearn
