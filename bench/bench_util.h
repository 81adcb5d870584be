// Helpers shared by the benchmarks: wall-clock timing and a raw sequential-read baseline.
#pragma once

#include <fcntl.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "util/error.h"
#include "util/malloc_tuning.h"
#include "util/seconds.h"

namespace vlaf::bench {

// A benchmark's command line: `--json` and up to `max_positional` positionals. Anything else,
// or a positional that Number() cannot parse, prints `usage` to stderr and exits 2. With --json
// the human-readable lines go to stderr (out()) and one JSON object to stdout (Emit()).
class Args {
 public:
  Args(int argc, char** argv, const char* usage, size_t max_positional) : usage_(usage) {
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (a == "--json")
        json_ = true;
      else if (a.rfind("-", 0) == 0 || positional_.size() == max_positional)
        Usage();
      else
        positional_.push_back(a);
    }
  }
  bool json() const { return json_; }
  std::FILE* out() const { return json_ ? stderr : stdout; }
  // Positional i as a number, or `fallback` when absent.
  double Number(size_t i, double fallback) const {
    if (i >= positional_.size()) return fallback;
    char* end = nullptr;
    const double v = std::strtod(positional_[i].c_str(), &end);
    if (end == positional_[i].c_str() || *end != 0) Usage();
    return v;
  }
  std::string Text(size_t i, const std::string& fallback) const {
    return i < positional_.size() ? positional_[i] : fallback;
  }
  [[noreturn]] void Usage() const {
    std::fprintf(stderr, "usage: %s\n", usage_);
    std::exit(2);
  }
  // Prints `result` on stdout when --json was given.
  void Emit(const nlohmann::json& result) const {
    if (json_) std::printf("%s\n", result.dump(2).c_str());
  }

 private:
  const char* usage_;
  bool json_ = false;
  std::vector<std::string> positional_;
};

template <typename F>
double Seconds(F&& f) {
  auto t0 = std::chrono::steady_clock::now();
  f();
  return SecondsSince(t0);
}

// Best of `reps` runs: the least disturbed by the other work on the machine.
template <typename F>
double BestSeconds(int reps, F&& f) {
  double best = 1e300;
  for (int i = 0; i < reps; ++i) best = std::min(best, Seconds(f));
  return best;
}

// Reads every file sequentially with read(2) into a 1 MiB buffer, touching each page; returns
// the bytes read. The baseline every ingest speed is compared against.
inline uint64_t RawRead(const std::vector<std::filesystem::path>& files, uint64_t* checksum) {
  std::vector<char> buf(1 << 20);
  uint64_t total = 0, sum = 0;
  for (const auto& p : files) {
    int fd = ::open(p.c_str(), O_RDONLY);
    if (fd < 0) continue;
    ssize_t n;
    while ((n = ::read(fd, buf.data(), buf.size())) > 0) {
      for (ssize_t i = 0; i < n; i += 4096) sum += static_cast<unsigned char>(buf[i]);
      total += static_cast<uint64_t>(n);
    }
    ::close(fd);
  }
  *checksum = sum;
  return total;
}

// Drops the files' pages from the page cache (posix_fadvise DONTNEED; no privileges needed), so
// the next read comes from the disk: the cold-cache baseline.
inline void EvictFromPageCache(const std::vector<std::filesystem::path>& files) {
  for (const auto& p : files) {
    int fd = ::open(p.c_str(), O_RDONLY);
    if (fd < 0) continue;
    ::fdatasync(fd);
    ::posix_fadvise(fd, 0, 0, POSIX_FADV_DONTNEED);
    ::close(fd);
  }
}

// Runs a Python reference, `command` (a shell command line whose stdout is one JSON object), and
// returns that object. With same_malloc it runs under the malloc thresholds this process set
// (util/malloc_tuning.h); without, as a user's own python3 runs. Throws Error with the command's
// output when it exits non-zero or prints no JSON.
inline nlohmann::json RunPythonReference(const std::string& command, bool same_malloc) {
  const std::string cmd = same_malloc ? MallocTunablesAssignment() + " " + command : command;
  FILE* pipe = ::popen(cmd.c_str(), "r");
  if (!pipe) Fail("cannot run {}", cmd);
  std::string out;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, pipe)) > 0) out.append(buf, n);
  if (::pclose(pipe) != 0) Fail("the Python reference failed (python3-torch installed?): {}\n{}", cmd, out);
  try {
    return nlohmann::json::parse(out);
  } catch (const nlohmann::json::exception&) {
    Fail("the Python reference printed no JSON: {}\n{}", cmd, out);
  }
}

}  // namespace vlaf::bench
