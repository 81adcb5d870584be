// Parquet's RLE / bit-packing hybrid, the encoding of repetition and definition levels,
// dictionary indices and RLE booleans.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace vlaf::ingest::parquet {

// Decodes exactly `n` values of `bit_width` bits (0..32) from `data` into `out` (cleared
// first). Throws Error mentioning `what` when the data runs out or is malformed.
void DecodeRleHybrid(std::span<const uint8_t> data, int bit_width, size_t n, std::vector<uint32_t>* out,
                     const std::string& what);

// Bits needed to store values 0..max_value.
int BitWidth(uint32_t max_value);

}  // namespace vlaf::ingest::parquet
