// Parquet's delta encodings (Encodings.md): DELTA_BINARY_PACKED for integers,
// DELTA_LENGTH_BYTE_ARRAY and DELTA_BYTE_ARRAY for byte arrays. arrow-rs writes them by default
// in format 2.0 files without a dictionary.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace vlaf::ingest::parquet {

// Decodes `n` integers; with `int32`, arithmetic wraps at 32 bits as the spec requires. Returns
// the bytes consumed. Throws Error mentioning `what` on malformed or short data.
size_t DecodeDeltaBinaryPacked(std::span<const uint8_t> data, size_t n, bool int32, std::vector<int64_t>* out,
                               const std::string& what);

// Decodes `n` byte arrays (DELTA_LENGTH_BYTE_ARRAY). Returns the bytes consumed.
size_t DecodeDeltaLengthByteArray(std::span<const uint8_t> data, size_t n, std::vector<std::string>* out,
                                  const std::string& what);

// Decodes `n` byte arrays (DELTA_BYTE_ARRAY: shared prefix lengths + suffixes).
void DecodeDeltaByteArray(std::span<const uint8_t> data, size_t n, std::vector<std::string>* out,
                          const std::string& what);

}  // namespace vlaf::ingest::parquet
