#include "util/malloc_tuning.h"

#include <fmt/format.h>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace vlaf {

bool TuneMallocForTensors() {
#if defined(__GLIBC__)
  return mallopt(M_MMAP_THRESHOLD, static_cast<int>(kMallocMmapThreshold)) == 1 &&
         mallopt(M_TRIM_THRESHOLD, static_cast<int>(kMallocTrimThreshold)) == 1;
#else
  return false;
#endif
}

std::string MallocTunablesAssignment() {
  return fmt::format("GLIBC_TUNABLES=glibc.malloc.mmap_threshold={}:glibc.malloc.trim_threshold={}",
                     kMallocMmapThreshold, kMallocTrimThreshold);
}

}  // namespace vlaf
