// glibc's malloc, set for tensor work. By default glibc serves a block above its mmap threshold
// (128 KiB at first, raised to the largest mmapped block freed so far, at most 32 MiB) with a
// fresh mmap, and gives the heap's free top back to the kernel above twice that. A training or
// unlearning step allocates and frees activations and gradients of that size every step, so each
// step faults their pages in again: on bench_train (vit_small, 1 thread) 2.8 steps/s with a third
// of the time in the kernel, 5.6 with the thresholds fixed here; eager PyTorch under the same
// setting gains as much (docs/results/2026-12-25-malloc-thresholds.md).
#pragma once

#include <string>

namespace vlaf {

// Blocks up to 32 MiB come from the heap, and up to 256 MiB of free heap top is kept for reuse.
inline constexpr long kMallocMmapThreshold = 32L << 20;
inline constexpr long kMallocTrimThreshold = 256L << 20;

// Fixes glibc's mmap and trim thresholds at the values above for the rest of the process (which
// also stops glibc from moving them). Call once, first thing in main. Returns whether both were
// set: false where the C library is not glibc, or refuses a value.
bool TuneMallocForTensors();

// The same setting for a child process, as a GLIBC_TUNABLES assignment to put before its command
// ("GLIBC_TUNABLES=glibc.malloc.mmap_threshold=...:glibc.malloc.trim_threshold=...").
std::string MallocTunablesAssignment();

}  // namespace vlaf
