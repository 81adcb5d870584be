#include "ingest/parquet_rle.h"

#include "util/error.h"

namespace vlaf::ingest::parquet {

int BitWidth(uint32_t max_value) {
  int w = 0;
  while (max_value > 0) {
    ++w;
    max_value >>= 1;
  }
  return w;
}

void DecodeRleHybrid(std::span<const uint8_t> data, int bit_width, size_t n, std::vector<uint32_t>* out,
                     const std::string& what) {
  out->clear();
  out->reserve(n);
  if (bit_width < 0 || bit_width > 32) Fail("{}: bit width {} out of range", what, bit_width);
  if (bit_width == 0) {
    out->assign(n, 0);
    return;
  }
  size_t pos = 0;
  const size_t value_bytes = static_cast<size_t>((bit_width + 7) / 8);
  while (out->size() < n) {
    uint64_t header = 0;
    int shift = 0;
    while (true) {
      if (pos >= data.size()) Fail("{}: RLE data ends after {} of {} values", what, out->size(), n);
      if (shift > 35) Fail("{}: RLE run header is too long", what);
      uint8_t b = data[pos++];
      header |= static_cast<uint64_t>(b & 0x7f) << shift;
      shift += 7;
      if ((b & 0x80) == 0) break;
    }
    if (header & 1) {  // bit-packed: (header >> 1) groups of 8 values
      const uint64_t groups = header >> 1;
      const uint64_t count = groups * 8;
      const size_t bytes = groups * static_cast<size_t>(bit_width);
      if (bytes > data.size() - pos) Fail("{}: bit-packed run is truncated", what);
      const uint8_t* p = data.data() + pos;
      const uint64_t mask = bit_width == 32 ? 0xffffffffull : ((1ull << bit_width) - 1);
      for (uint64_t i = 0; i < count && out->size() < n; ++i) {
        uint64_t bit = i * static_cast<uint64_t>(bit_width);
        uint64_t v = 0;
        for (int k = 0; k < 5 && (bit / 8) + k < bytes; ++k) {
          v |= static_cast<uint64_t>(p[bit / 8 + k]) << (8 * k);
        }
        out->push_back(static_cast<uint32_t>((v >> (bit % 8)) & mask));
      }
      pos += bytes;
    } else {  // run: (header >> 1) copies of one value
      const uint64_t count = header >> 1;
      if (value_bytes > data.size() - pos) Fail("{}: RLE run value is truncated", what);
      uint32_t v = 0;
      for (size_t k = 0; k < value_bytes; ++k) v |= static_cast<uint32_t>(data[pos + k]) << (8 * k);
      pos += value_bytes;
      for (uint64_t i = 0; i < count && out->size() < n; ++i) out->push_back(v);
    }
  }
}

}  // namespace vlaf::ingest::parquet
