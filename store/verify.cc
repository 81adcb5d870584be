#include <fmt/format.h>

#include "store/store.h"
#include "store/store_files.h"
#include "util/error.h"
#include "util/hash.h"

namespace vlaf::store {

std::vector<std::string> Verify(const std::filesystem::path& dir) {
  std::vector<std::string> problems;
  Manifest m;
  try {
    m = ReadManifest(dir);
  } catch (const Error& e) {
    problems.push_back(e.what());
    return problems;
  }
  for (const FileEntry& f : m.files) {
    std::filesystem::path p = dir / f.name;
    std::error_code ec;
    uint64_t bytes = std::filesystem::file_size(p, ec);
    if (ec) {
      problems.push_back(fmt::format("{}: missing or unreadable: {}", p.string(), ec.message()));
      continue;
    }
    if (bytes != f.bytes) {
      problems.push_back(fmt::format("{}: size is {} bytes, manifest says {}", p.string(), bytes, f.bytes));
      continue;
    }
    uint64_t h = HashFile(p);
    if (h != f.xxh64) {
      problems.push_back(fmt::format("{}: xxh64 mismatch (manifest says {}, file hashes to {})", p.string(),
                                     HexDigest(f.xxh64), HexDigest(h)));
    }
  }
  return problems;
}

}  // namespace vlaf::store
