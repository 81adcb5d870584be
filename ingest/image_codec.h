// Recognising encoded images by their magic bytes, so a store never holds bytes that its
// camera's codec does not describe.
#pragma once

#include <string>
#include <string_view>

namespace vlaf::ingest {

// "png", "jpeg", or "" when `bytes` start like neither.
inline std::string DetectImageCodec(std::string_view bytes) {
  if (bytes.size() >= 8 && bytes.substr(0, 8) == std::string_view("\x89PNG\r\n\x1a\n", 8)) {
    return "png";
  }
  if (bytes.size() >= 3 && static_cast<unsigned char>(bytes[0]) == 0xff &&
      static_cast<unsigned char>(bytes[1]) == 0xd8) {
    return "jpeg";
  }
  return "";
}

}  // namespace vlaf::ingest
