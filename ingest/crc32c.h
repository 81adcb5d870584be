// CRC-32C (Castagnoli), the checksum TFRecord framing uses.
#pragma once

#include <cstddef>
#include <cstdint>

namespace vlaf::ingest {

// CRC-32C of `n` bytes (init and final xor 0xFFFFFFFF). Uses the SSE4.2 crc32 instruction when
// the CPU has it, a slicing table otherwise; both give the same value.
uint32_t Crc32c(const void* data, size_t n);

// TFRecord's masked form: ((crc >> 15) | (crc << 17)) + 0xa282ead8.
inline uint32_t MaskCrc(uint32_t crc) { return ((crc >> 15) | (crc << 17)) + 0xa282ead8u; }

// True when Crc32c runs on the hardware instruction.
bool Crc32cIsHardware();

}  // namespace vlaf::ingest
