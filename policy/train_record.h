// What a training run did: TrainPolicy's result and the checkpoint's record of its training
// (policy.json's "train"), one schema for both (util/json_fields.h). Torch-free.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace vlaf::policy {

struct TrainRecord {
  std::string config;                 // the model config's name
  std::vector<std::string> datasets;  // the store datasets trained on
  size_t train_frames = 0, val_frames = 0;
  int64_t steps = 0;
  int best_epoch = -1;  // the epoch kept, from 1
  double best_val_token_acc = 0, best_val_ce = 0;
  std::string selected_by;                          // "val_tsr" (closed-loop selection) or "val_token_acc"
  double train_seconds = 0;                         // in the epochs' training passes
  double seconds = 0;                               // the epochs, validation and selection included
  std::optional<double> best_val_tsr;               // with closed-loop selection only
  nlohmann::json history;                           // per epoch: epoch, steps, train_ce, val_ce, ... (docs/policy.md)
  std::string splits;                               // canonical path
  std::string store_content_hash, train_data_hash;  // policy::TrainingDataHash
  int threads = 0;
  bool exclude_forget = false;  // the retrain-from-scratch reference's recipe
};
template <typename Visit>
void Fields(TrainRecord& r, Visit&& v) {
  v("config", r.config);
  v("datasets", r.datasets);
  v("train_frames", r.train_frames);
  v("val_frames", r.val_frames);
  v("steps", r.steps);
  v("best_epoch", r.best_epoch);
  v("best_val_token_acc", r.best_val_token_acc);
  v("best_val_ce", r.best_val_ce);
  v("selected_by", r.selected_by);
  v("train_seconds", r.train_seconds);
  v("seconds", r.seconds);
  v("best_val_tsr", r.best_val_tsr);
  v("history", r.history);
  v("splits", r.splits);
  v("store_content_hash", r.store_content_hash);
  v("train_data_hash", r.train_data_hash);
  v("threads", r.threads);
  v("exclude_forget", r.exclude_forget);
}

}  // namespace vlaf::policy
