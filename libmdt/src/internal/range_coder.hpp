// The adaptive binary range coder shared by the predictive sample codec (format-spec/
// predictive-codec.md §7.1) and the context sample codec (format-spec/mdt-format.md §7.4):
// LZMA-style, 32-bit range, 64-bit low with carry cache, 16-bit probabilities of a 0 bit,
// adapted with shift 5. Internal API: not installed, may change.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#define MDT_RC_INLINE inline __attribute__((always_inline))

namespace mdt::detail {

constexpr int kAdaptShift = 5;
constexpr uint32_t kTop = 1u << 24;

// Counted adaptation (predictive payload version 4, format-spec/predictive-codec.md §7.1): a
// probability updated for the (n+1)-th time moves by 1/2^s with s = min(5, floor(log2(n + 2))),
// so a fresh context learns about as fast as a count would (1/2, 1/2, 1/4 x4, 1/8 x8, ...), then
// settles at shift 5; the result is clamped to [31, 65505], the range shift 5 alone never
// leaves. kFixedShifts is the schedule of versions 1-3 (shift 5 from the first update). Uses
// saturate at kUseCap - 1: every later update shifts by 5. Both go through the coders'
// shift-r bit() (bit_counted below), as the context codec's own schedule does (context_codec.cpp).
constexpr int kUseCap = 32;
using ShiftTable = std::array<uint8_t, kUseCap>;
constexpr ShiftTable kCountedShifts = [] {
  ShiftTable t{};
  for (int n = 0; n < kUseCap; ++n) {
    int s = 0;
    while (s < kAdaptShift && (2 << s) <= n + 2) ++s;  // s = min(5, floor(log2(n + 2)))
    t[static_cast<std::size_t>(n)] = static_cast<uint8_t>(s);
  }
  return t;
}();
constexpr ShiftTable kFixedShifts = [] {
  ShiftTable t{};
  t.fill(kAdaptShift);
  return t;
}();
constexpr uint16_t kProbMin = 31, kProbMax = 65505;

MDT_RC_INLINE void adapt0(uint16_t& p) { p = static_cast<uint16_t>(p + ((65536u - p) >> kAdaptShift)); }
MDT_RC_INLINE void adapt1(uint16_t& p) { p = static_cast<uint16_t>(p - (p >> kAdaptShift)); }

struct RangeEncoder {
  std::vector<uint8_t> out;
  uint64_t low = 0;
  uint32_t range = 0xffffffffu;
  uint8_t cache = 0;
  uint64_t cache_size = 1;
  void shift_low() {
    if (static_cast<uint32_t>(low) < 0xff000000u || (low >> 32) != 0) {
      const uint8_t carry = static_cast<uint8_t>(low >> 32);
      uint8_t temp = cache;
      do {
        out.push_back(static_cast<uint8_t>(temp + carry));
        temp = 0xff;
      } while (--cache_size != 0);
      cache = static_cast<uint8_t>(low >> 24);
    }
    ++cache_size;
    low = (low & 0x00ffffffu) << 8;
  }
  MDT_RC_INLINE void bit(uint16_t& p, int b) {
    const uint32_t bound = (range >> 16) * p;
    if (b == 0) {
      range = bound;
      adapt0(p);
    } else {
      low += bound;
      range -= bound;
      adapt1(p);
    }
    while (range < kTop) {
      range <<= 8;
      shift_low();
    }
  }
  // The same with the caller's adaptation shift (1..15).
  MDT_RC_INLINE void bit(uint16_t& p, int b, int shift) {
    const uint32_t bound = (range >> 16) * p;
    if (b == 0) {
      range = bound;
      p = static_cast<uint16_t>(p + ((65536u - p) >> shift));
    } else {
      low += bound;
      range -= bound;
      p = static_cast<uint16_t>(p - (p >> shift));
    }
    while (range < kTop) {
      range <<= 8;
      shift_low();
    }
  }
  inline void direct(uint64_t v, int nb) {  // nb raw bits, most significant first
    for (int k = nb - 1; k >= 0; --k) {
      range >>= 1;
      if ((v >> k) & 1) low += range;
      while (range < kTop) {
        range <<= 8;
        shift_low();
      }
    }
  }
  void finish() {
    for (int k = 0; k < 5; ++k) shift_low();
  }
};

struct RangeDecoder {
  const uint8_t* p = nullptr;
  const uint8_t* end = nullptr;
  uint32_t range = 0xffffffffu;
  uint32_t code = 0;
  bool bad = false;
  MDT_RC_INLINE uint32_t next() {
    if (p < end) return *p++;
    bad = true;
    return 0;
  }
  bool init(std::span<const uint8_t> in) {
    p = in.data();
    end = in.data() + in.size();
    if (in.size() < 5 || in[0] != 0) return false;
    ++p;
    for (int k = 0; k < 4; ++k) code = (code << 8) | next();
    return true;
  }
  MDT_RC_INLINE int bit(uint16_t& pr) {
    const uint32_t bound = (range >> 16) * pr;
    int b;
    if (code < bound) {
      range = bound;
      adapt0(pr);
      b = 0;
    } else {
      code -= bound;
      range -= bound;
      adapt1(pr);
      b = 1;
    }
    while (range < kTop) {
      range <<= 8;
      code = (code << 8) | next();
    }
    return b;
  }
  // The same with the caller's adaptation shift (1..15).
  MDT_RC_INLINE int bit(uint16_t& pr, int shift) {
    const uint32_t bound = (range >> 16) * pr;
    int b;
    if (code < bound) {
      range = bound;
      pr = static_cast<uint16_t>(pr + ((65536u - pr) >> shift));
      b = 0;
    } else {
      code -= bound;
      range -= bound;
      pr = static_cast<uint16_t>(pr - (pr >> shift));
      b = 1;
    }
    while (range < kTop) {
      range <<= 8;
      code = (code << 8) | next();
    }
    return b;
  }
  inline uint64_t direct(int nb) {
    uint64_t v = 0;
    for (int k = 0; k < nb; ++k) {
      range >>= 1;
      const uint32_t b = code >= range ? 1u : 0u;
      code -= range & (0u - b);
      v = (v << 1) | b;
      while (range < kTop) {
        range <<= 8;
        code = (code << 8) | next();
      }
    }
    return v;
  }
};

// One bit with counted adaptation: the coders' shift-r update, then the clamp (§7.1).
MDT_RC_INLINE int counted_shift(uint8_t& uses, const uint8_t* shifts) {
  const int r = shifts[uses];
  uses = static_cast<uint8_t>(uses + (uses < kUseCap - 1));
  return r;
}
MDT_RC_INLINE void clamp_prob(uint16_t& p) { p = p < kProbMin ? kProbMin : (p > kProbMax ? kProbMax : p); }
MDT_RC_INLINE void bit_counted(RangeEncoder& rc, uint16_t& p, uint8_t& uses, int b, const uint8_t* shifts) {
  rc.bit(p, b, counted_shift(uses, shifts));
  clamp_prob(p);
}
MDT_RC_INLINE int bit_counted(RangeDecoder& rc, uint16_t& p, uint8_t& uses, const uint8_t* shifts) {
  const int b = rc.bit(p, counted_shift(uses, shifts));
  clamp_prob(p);
  return b;
}

}  // namespace mdt::detail
