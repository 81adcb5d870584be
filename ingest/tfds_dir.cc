#include <algorithm>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <spdlog/spdlog.h>

#include "ingest/ingest.h"
#include "util/error.h"

namespace vlaf::ingest {

namespace fs = std::filesystem;

fs::path ResolveTfdsDir(const fs::path& dir) {
  if (fs::exists(dir / "dataset_info.json")) return dir;
  // As tfds.load(data_dir=...) resolves it: DIR/NAME/VERSION/, or DIR/VERSION/ under a dataset.
  std::vector<fs::path> found;
  std::error_code ec;
  for (const auto& a : fs::directory_iterator(dir, ec)) {
    if (!a.is_directory()) continue;
    if (fs::exists(a.path() / "dataset_info.json")) found.push_back(a.path());
    for (const auto& b : fs::directory_iterator(a.path(), ec)) {
      if (b.is_directory() && fs::exists(b.path() / "dataset_info.json")) found.push_back(b.path());
    }
  }
  if (found.empty()) {
    Fail(
        "{}: cannot open (is {} a TFDS dataset directory? no NAME/VERSION/dataset_info.json "
        "under it either)",
        (dir / "dataset_info.json").string(), dir.string());
  }
  std::sort(found.begin(), found.end());
  if (found.size() > 1) {
    std::vector<std::string> names;
    for (const auto& p : found) names.push_back(p.string());
    Fail("{}: holds {} TFDS dataset versions ({}); name the one to read", dir.string(), found.size(),
         fmt::join(names, ", "));
  }
  spdlog::info("{}: reading the TFDS dataset version {}", dir.string(), found[0].string());
  return found[0];
}

}  // namespace vlaf::ingest
