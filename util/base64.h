// Base64 (RFC 4648, with padding), for images embedded in self-contained HTML reports.
#pragma once

#include <cstdint>
#include <span>
#include <string>

namespace vlaf {

std::string Base64(std::span<const uint8_t> bytes);

}  // namespace vlaf
