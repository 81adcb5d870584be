// Where vlaf finds its configs/ tree (datasets/, models/, unlearn/, pipelines/, requests/).
#pragma once

#include <filesystem>

namespace vlaf {

// The configs/ root: $VLAF_CONFIG_DIR if set, else the configs/ of the source tree vlaf was
// built from. Thread-safe; reads the environment on every call.
std::filesystem::path DefaultConfigDir();

}  // namespace vlaf
