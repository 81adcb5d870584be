#include "util/progress.h"
#include "util/seconds.h"

#include <unistd.h>

#include <cstdio>

namespace vlaf {

Progress::Progress(std::string label, uint64_t total)
    : label_(std::move(label)),
      total_(total),
      enabled_(::isatty(STDERR_FILENO) == 1),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_) {}

Progress::~Progress() {
  if (drawn_) Draw(true);
}

void Progress::Advance(uint64_t n) {
  done_ += n;
  if (!enabled_) return;
  auto now = std::chrono::steady_clock::now();
  // Quiet for the first second so quick steps print nothing.
  if (now - start_ < std::chrono::seconds(1)) return;
  if (now - last_draw_ < std::chrono::milliseconds(100)) return;
  last_draw_ = now;
  Draw(false);
}

void Progress::Draw(bool final) {
  double secs = SecondsSince(start_);
  double rate = secs > 0 ? static_cast<double>(done_) / secs : 0.0;
  if (total_ > 0) {
    constexpr int kWidth = 30;
    double frac = static_cast<double>(done_) / static_cast<double>(total_);
    if (frac > 1) frac = 1;
    int filled = static_cast<int>(frac * kWidth);
    std::fprintf(stderr, "\r%s [%.*s%*s] %llu/%llu %.0f/s", label_.c_str(), filled, "##############################",
                 kWidth - filled, "", static_cast<unsigned long long>(done_), static_cast<unsigned long long>(total_),
                 rate);
  } else {
    std::fprintf(stderr, "\r%s %llu %.0f/s", label_.c_str(), static_cast<unsigned long long>(done_), rate);
  }
  if (final) std::fputc('\n', stderr);
  std::fflush(stderr);
  drawn_ = true;
}

}  // namespace vlaf
