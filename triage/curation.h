// Curation, CUPID's other use of the performance influence: the train split without the k
// demonstrations that most lower the return the rollouts measured, beside the same split without
// k random demonstrations and without the k nearest to the rollouts by embedding, so that
// retraining on each (`vlaf train --exclude-forget`) shows whether the influence ranking finds
// what a retrain would most want gone. Each arm is a splits directory whose train-split forget
// role is exactly the removed demonstrations; every split keeps the input's train / val / test,
// so the arms are tested on the same episodes. Torch-free.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "util/enum_names.h"

namespace vlaf::triage {

enum class CurationArm {
  kNone,     // nothing removed: the recipe's own control
  kHarmful,  // the k with the most negative performance influence
  kRandom,   // k drawn at random (seeded)
  kNearest,  // the k the embedding baseline scores highest against the same rollouts
};

}  // namespace vlaf::triage

namespace vlaf {
template <>
struct EnumNames<triage::CurationArm> {
  static constexpr const char* kWhat = "curation arm";
  static constexpr std::array<std::pair<triage::CurationArm, const char*>, 4> kTable{{
      {triage::CurationArm::kNone, "none"},
      {triage::CurationArm::kHarmful, "harmful"},
      {triage::CurationArm::kRandom, "random"},
      {triage::CurationArm::kNearest, "nearest"},
  }};
};
}  // namespace vlaf

namespace vlaf::triage {

struct CurationOptions {
  std::filesystem::path triage;   // a triage output seeded by rollouts (its per-episode performance)
  std::filesystem::path nearest;  // an embedding triage of the same rollouts; required by the nearest arm
  std::filesystem::path splits;   // the splits the policy was trained on: their train split is curated
  std::filesystem::path request;  // the request file those splits were made from
  std::filesystem::path store;    // empty: the one the splits were made from
  // How many demonstrations each arm removes; empty: the triage's refined slice within the train
  // split (the k the slice size suggests). The none arm ignores it.
  std::vector<size_t> k;
  std::vector<CurationArm> arms = {CurationArm::kNone, CurationArm::kHarmful, CurationArm::kRandom,
                                   CurationArm::kNearest};
  uint64_t seed = 0;  // the random arm's draw
  std::filesystem::path out;
};

// One arm: which demonstrations it removes (ranked: most harmful or nearest first) and where its
// splits are (OUT/NAME, NAME = "none" or ARM_kK). A removal arm's splits hold the removed as the
// train split's forget role, so it is trained with `vlaf train --exclude-forget`; the none arm's
// are a copy of the input splits, trained as the policy was (exclude_forget false).
struct CuratedArm {
  CurationArm arm = CurationArm::kNone;
  size_t k = 0;
  std::string name;
  std::vector<uint64_t> removed;
  size_t removed_in_slice = 0;  // of them, in the triage's refined slice (what the action influence joined)
  bool exclude_forget = true;   // how to train on its splits (policy::TrainOptions::exclude_forget)
};
template <typename Visit>
void Fields(CuratedArm& a, Visit&& v) {
  v("arm", a.arm);
  v("k", a.k);
  v("name", a.name);
  v("removed", a.removed);
  v("removed_in_slice", a.removed_in_slice);
  v("exclude_forget", a.exclude_forget);
}

// OUT/curation.json: the inputs, the train split's size and the arms.
struct CurationReport {
  std::string triage, nearest, splits, rollouts, selection;
  size_t train_episodes = 0;  // the policy's datasets' train-split demonstrations, the arms' pool
  size_t slice_train = 0;     // of them, in the triage's refined slice
  uint64_t seed = 0;
  std::vector<CuratedArm> arms;

  // Reads OUT/curation.json. Throws Error naming the file and field.
  static CurationReport Read(const std::filesystem::path& out);
};
template <typename Visit>
void Fields(CurationReport& r, Visit&& v) {
  v("triage", r.triage);
  v("nearest", r.nearest);
  v("splits", r.splits);
  v("rollouts", r.rollouts);
  v("selection", r.selection);
  v("train_episodes", r.train_episodes);
  v("slice_train", r.slice_train);
  v("seed", r.seed);
  v("arms", r.arms);
}

// Writes OUT (replaced atomically): each arm's splits directory and curation.json; returns the
// report. Throws Error, leaving OUT as it was, when the triage was not seeded by rollouts or has
// no performance influence, the nearest arm is asked for without an embedding triage of the same
// rollout selection, the splits were made from another request or store than the triage scored,
// or a k is 0 or more than the train split holds.
CurationReport Curate(const CurationOptions& options);

}  // namespace vlaf::triage
