#include "ingest/parquet_delta.h"

#include "util/error.h"

namespace vlaf::ingest::parquet {
namespace {

uint64_t Uleb(std::span<const uint8_t> d, size_t* pos, const std::string& what) {
  uint64_t v = 0;
  for (int shift = 0; shift < 64; shift += 7) {
    if (*pos >= d.size()) Fail("{}: delta header is truncated", what);
    uint8_t b = d[(*pos)++];
    v |= static_cast<uint64_t>(b & 0x7f) << shift;
    if ((b & 0x80) == 0) return v;
  }
  Fail("{}: varint is too long", what);
}

int64_t Zigzag(uint64_t v) { return static_cast<int64_t>((v >> 1) ^ (~(v & 1) + 1)); }

}  // namespace

size_t DecodeDeltaBinaryPacked(std::span<const uint8_t> d, size_t n, bool int32, std::vector<int64_t>* out,
                               const std::string& what) {
  size_t pos = 0;
  const uint64_t block = Uleb(d, &pos, what);
  const uint64_t miniblocks = Uleb(d, &pos, what);
  const uint64_t total = Uleb(d, &pos, what);
  uint64_t value = static_cast<uint64_t>(Zigzag(Uleb(d, &pos, what)));
  if (block == 0 || block % 128 != 0 || miniblocks == 0 || block % miniblocks != 0 || (block / miniblocks) % 32 != 0) {
    Fail("{}: bad delta block layout ({} values in {} miniblocks)", what, block, miniblocks);
  }
  if (total < n) Fail("{}: delta stream holds {} values, page needs {}", what, total, n);
  const uint64_t per_mini = block / miniblocks;
  auto emit = [&](uint64_t v) {
    out->push_back(int32 ? static_cast<int64_t>(static_cast<int32_t>(static_cast<uint32_t>(v)))
                         : static_cast<int64_t>(v));
  };
  uint64_t produced = 0;
  if (total > 0) {
    if (produced < n) emit(value);
    ++produced;
  }
  while (produced < total) {
    const uint64_t min_delta = static_cast<uint64_t>(Zigzag(Uleb(d, &pos, what)));
    if (miniblocks > d.size() - pos) Fail("{}: delta bit widths are truncated", what);
    const uint8_t* widths = d.data() + pos;
    pos += miniblocks;
    for (uint64_t m = 0; m < miniblocks && produced < total; ++m) {
      const int w = widths[m];
      if (w > 64) Fail("{}: delta bit width {} > 64", what, w);
      const size_t bytes = static_cast<size_t>(per_mini * static_cast<uint64_t>(w) / 8);
      if (bytes > d.size() - pos) Fail("{}: delta miniblock is truncated", what);
      const uint8_t* p = d.data() + pos;
      for (uint64_t i = 0; i < per_mini && produced < total; ++i) {
        uint64_t delta = 0;
        const uint64_t bit = i * static_cast<uint64_t>(w);
        for (int b = 0; b < w; ++b) {
          const uint64_t at = bit + static_cast<uint64_t>(b);
          delta |= static_cast<uint64_t>((p[at / 8] >> (at % 8)) & 1) << b;
        }
        value += min_delta + delta;
        if (produced < n) emit(value);
        ++produced;
      }
      pos += bytes;
    }
  }
  return pos;
}

size_t DecodeDeltaLengthByteArray(std::span<const uint8_t> d, size_t n, std::vector<std::string>* out,
                                  const std::string& what) {
  std::vector<int64_t> lengths;
  size_t pos = DecodeDeltaBinaryPacked(d, n, true, &lengths, what + ": lengths");
  for (int64_t len : lengths) {
    if (len < 0 || static_cast<uint64_t>(len) > d.size() - pos) {
      Fail("{}: byte array of length {} overruns the page", what, len);
    }
    out->emplace_back(reinterpret_cast<const char*>(d.data() + pos), static_cast<size_t>(len));
    pos += static_cast<size_t>(len);
  }
  return pos;
}

void DecodeDeltaByteArray(std::span<const uint8_t> d, size_t n, std::vector<std::string>* out,
                          const std::string& what) {
  std::vector<int64_t> prefixes;
  size_t pos = DecodeDeltaBinaryPacked(d, n, true, &prefixes, what + ": prefix lengths");
  std::vector<std::string> suffixes;
  DecodeDeltaLengthByteArray(d.subspan(pos), n, &suffixes, what + ": suffixes");
  std::string prev;
  for (size_t i = 0; i < n; ++i) {
    if (prefixes[i] < 0 || static_cast<size_t>(prefixes[i]) > prev.size()) {
      Fail("{}: value {} shares a {}-byte prefix with a {}-byte predecessor", what, i, prefixes[i], prev.size());
    }
    std::string v = prev.substr(0, static_cast<size_t>(prefixes[i])) + suffixes[i];
    out->push_back(v);
    prev = std::move(v);
  }
}

}  // namespace vlaf::ingest::parquet
