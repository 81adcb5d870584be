#include "ingest/image_codec.h"

#include <fmt/format.h>
#include <turbojpeg.h>

#include <cstdint>
#include <memory>

namespace vlaf::ingest {

namespace {

constexpr std::string_view kPngSignature("\x89PNG\r\n\x1a\n", 8);

uint32_t BigEndian32(const char* p) {
  auto b = [p](int i) { return static_cast<uint32_t>(static_cast<unsigned char>(p[i])); };
  return b(0) << 24 | b(1) << 16 | b(2) << 8 | b(3);
}

std::string JpegProblem(std::string_view bytes, int height, int width) {
  struct Destroy {
    void operator()(void* h) const { tjDestroy(h); }
  };
  thread_local std::unique_ptr<void, Destroy> tj;
  if (!tj) tj.reset(tjInitDecompress());
  int w = 0, h = 0, subsamp = 0, colorspace = 0;
  if (!tj || tjDecompressHeader3(tj.get(), reinterpret_cast<const unsigned char*>(bytes.data()),
                                 static_cast<unsigned long>(bytes.size()), &w, &h, &subsamp, &colorspace) != 0) {
    std::string why = tj ? tjGetErrorStr2(tj.get()) : "no decoder";
    // A handle that failed keeps stale decoder state and rejects the next good image.
    tj.reset();
    return fmt::format("undecodable JPEG header ({})", why);
  }
  if (h != height || w != width) {
    return fmt::format("JPEG is {}x{}, the camera is {}x{}", h, w, height, width);
  }
  // Encoders may pad after EOI; look for it near the end.
  size_t tail = bytes.size() > 64 ? bytes.size() - 64 : 0;
  if (bytes.substr(tail).find("\xff\xd9") == std::string_view::npos) {
    return "JPEG has no end-of-image marker (truncated)";
  }
  return "";
}

std::string PngProblem(std::string_view bytes, int height, int width) {
  if (bytes.size() < 8 + 25 + 12 || bytes.substr(12, 4) != "IHDR") return "PNG has no IHDR chunk";
  const uint32_t w = BigEndian32(bytes.data() + 16), h = BigEndian32(bytes.data() + 20);
  if (static_cast<int64_t>(h) != height || static_cast<int64_t>(w) != width) {
    return fmt::format("PNG is {}x{}, the camera is {}x{}", h, w, height, width);
  }
  if (bytes.substr(bytes.size() - 8, 4) != "IEND") return "PNG has no IEND chunk (truncated)";
  return "";
}

}  // namespace

std::string DetectImageCodec(std::string_view bytes) {
  if (bytes.substr(0, 8) == kPngSignature) return "png";
  if (bytes.size() >= 3 && static_cast<unsigned char>(bytes[0]) == 0xff &&
      static_cast<unsigned char>(bytes[1]) == 0xd8) {
    return "jpeg";
  }
  return "";
}

std::string ImageProblem(std::string_view bytes, const std::string& codec, int height, int width) {
  const std::string got = DetectImageCodec(bytes);
  if (got != codec) {
    return got.empty() ? fmt::format("not a {} image", codec)
                       : fmt::format("a {} image where {} was declared", got, codec);
  }
  return codec == "jpeg" ? JpegProblem(bytes, height, width) : PngProblem(bytes, height, width);
}

}  // namespace vlaf::ingest
