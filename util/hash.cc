#include "util/hash.h"

#include <fmt/format.h>

#include "util/error.h"
#include "util/mapped_file.h"

namespace vlaf {

Hasher64::Hasher64() : state_(XXH64_createState()) {
  if (state_ == nullptr) Fail("xxhash: out of memory");
  XXH64_reset(state_, 0);
}

Hasher64::~Hasher64() { XXH64_freeState(state_); }

void Hasher64::Update(const void* data, size_t n) { XXH64_update(state_, data, n); }

uint64_t Hasher64::digest() const { return XXH64_digest(state_); }

uint64_t HashFile(const std::filesystem::path& path) {
  MappedFile file(path);
  return Hash64(file.data(), file.size());
}

std::string HexDigest(uint64_t h) { return fmt::format("{:016x}", h); }

}  // namespace vlaf
