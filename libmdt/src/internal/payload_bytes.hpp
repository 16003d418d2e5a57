// Private: the byte-level primitives the sample codecs' payloads share (predictive-codec.md
// §1; the context codec, mdt-format.md §7.4): LEB128 varints of at most 10 bytes (the 10th
// byte 0 or 1; unlike the file's own varints, mdt-format.md §1, a longer spelling of a value
// is allowed) and the zigzag map of signed integers to unsigned ones.
#pragma once

#include <cstdint>
#include <vector>

namespace mdt::detail {

inline void put_varint(std::vector<uint8_t>& out, uint64_t v) {
  while (v >= 0x80) {
    out.push_back(static_cast<uint8_t>(v | 0x80));
    v >>= 7;
  }
  out.push_back(static_cast<uint8_t>(v));
}

// Reads one varint at p (advanced past it); false when the bytes end first or the value
// does not fit 64 bits.
inline bool get_varint(const uint8_t*& p, const uint8_t* end, uint64_t& v) {
  v = 0;
  for (int i = 0; i < 10; ++i) {
    if (p >= end) return false;
    const uint8_t b = *p++;
    if (i == 9 && b > 1) return false;
    v |= static_cast<uint64_t>(b & 0x7f) << (7 * i);
    if (!(b & 0x80)) return true;
  }
  return false;
}

inline uint64_t zigzag(int64_t q) {
  return (static_cast<uint64_t>(q) << 1) ^ static_cast<uint64_t>(q >> 63);
}
inline int64_t unzigzag(uint64_t u) {
  return static_cast<int64_t>(u >> 1) ^ -static_cast<int64_t>(u & 1);
}

}  // namespace mdt::detail
