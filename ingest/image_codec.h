// Recognising and checking encoded images without decoding their pixels, so a store never
// holds bytes that its camera's codec and shape do not describe.
#pragma once

#include <string>
#include <string_view>

namespace vlaf::ingest {

// "png", "jpeg", or "" when `bytes` start like neither.
std::string DetectImageCodec(std::string_view bytes);

// Checks that `bytes` are a complete `codec` image of height x width: the header parses (JPEG
// through libjpeg-turbo's header reader, PNG's IHDR) with those dimensions and the stream ends
// with its end marker (JPEG EOI, PNG IEND), which catches truncation. Returns "" when it holds,
// else the reason.
std::string ImageProblem(std::string_view bytes, const std::string& codec, int height, int width);

}  // namespace vlaf::ingest
