// A progress bar on stderr for steps that take more than a few seconds.
//
// It draws only when stderr is a terminal, so logs captured to a file or a pipe stay clean, and
// it never writes to stdout, which carries only what the user asked for.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>

namespace vlaf {

class Progress {
 public:
  // `total` may be 0 when unknown; then only the count and rate are shown.
  Progress(std::string label, uint64_t total);
  // Finishes the line if anything was drawn.
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  // Adds `n` units of work done; redraws at most ten times a second.
  void Advance(uint64_t n = 1);

 private:
  void Draw(bool final);

  std::string label_;
  uint64_t total_;
  uint64_t done_ = 0;
  bool enabled_;
  bool drawn_ = false;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
};

}  // namespace vlaf
