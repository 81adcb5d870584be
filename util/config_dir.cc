#include "util/config_dir.h"

#include <cstdlib>

namespace vlaf {

std::filesystem::path DefaultConfigDir() {
  if (const char* env = std::getenv("VLAF_CONFIG_DIR")) return env;
  return std::filesystem::path(VLAF_SOURCE_DIR) / "configs";
}

}  // namespace vlaf
