// Private: k-D iteration helpers over sample ranges.
#pragma once

#include <array>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <type_traits>

#include "internal/format.hpp"

namespace mdt::detail {

using Strides = std::array<uint64_t, kMaxDims>;

// Strides of a dense grid with extents `dims` (x fastest); axes >= k get stride 0.
inline Strides make_strides(const uint64_t* dims, int k) {
  Strides s{};
  uint64_t acc = 1;
  for (int j = 0; j < k; ++j) { s[j] = acc; acc *= dims[j]; }
  return s;
}

// Calls fn(coord, offset) for every coordinate of range r (x fastest), where offset is
// sum_j (coord_j - origin_j) * strides_j.
template <class F>
inline void for_each_in(const OwnedRange& r, int k, const std::array<uint64_t, kMaxDims>& origin,
                        const Strides& strides, F&& fn) {
  if (r.empty()) return;
  std::array<uint64_t, kMaxDims> c{};
  for (int j = 0; j < k; ++j) c[j] = r.lo[j];
  for (;;) {
    uint64_t off = 0;
    for (int j = 1; j < k; ++j) off += (c[j] - origin[j]) * strides[j];
    const uint64_t x0 = r.lo[0], x1 = r.hi[0];
    for (uint64_t x = x0; x < x1; ++x) {
      c[0] = x;
      fn(static_cast<const std::array<uint64_t, kMaxDims>&>(c), off + (x - origin[0]) * strides[0]);
    }
    int j = 1;
    for (; j < k; ++j) {
      if (++c[j] < r.hi[j]) break;
      c[j] = r.lo[j];
    }
    if (j >= k) return;
  }
}

// Evaluates a leaf model (quantized coefficients) at sample coord, rounded to the output type.
struct LeafEvaluator {
  Convention conv;
  int k;
  int ncoef;
  SampleType out_type;
  std::array<bool, kMaxDims> flat{};
  double operator()(const double* coef, const NodeBox& box, const std::array<uint64_t, kMaxDims>& c) const {
    if (ncoef == 1) return quantize_coefficient(out_type, coef[0]);
    double x[kMaxDims];
    for (int j = 0; j < k; ++j) x[j] = centred(conv, box, j, c[j], flat[j]);
    return quantize_coefficient(out_type, eval_klinear(coef, k, x));
  }
};

// Calls fn(coord_of_row_start, offset, length) for every x-run of range r (strides[0] == 1).
template <class F>
inline void for_each_row(const OwnedRange& r, int k, const std::array<uint64_t, kMaxDims>& origin,
                         const Strides& strides, F&& fn) {
  if (r.empty()) return;
  std::array<uint64_t, kMaxDims> c{};
  for (int j = 0; j < k; ++j) c[j] = r.lo[j];
  const uint64_t len = r.hi[0] - r.lo[0];
  for (;;) {
    uint64_t off = (c[0] - origin[0]) * strides[0];
    for (int j = 1; j < k; ++j) off += (c[j] - origin[j]) * strides[j];
    fn(static_cast<const std::array<uint64_t, kMaxDims>&>(c), off, len);
    int j = 1;
    for (; j < k; ++j) {
      if (++c[j] < r.hi[j]) break;
      c[j] = r.lo[j];
    }
    if (j >= k) return;
  }
}

// Calls f.template operator()<T>() with T the C++ type of sample type t.
template <class F>
inline decltype(auto) dispatch_type(SampleType t, F&& f) {
  switch (t) {
    case SampleType::u8: return f.template operator()<uint8_t>();
    case SampleType::i8: return f.template operator()<int8_t>();
    case SampleType::u16: return f.template operator()<uint16_t>();
    case SampleType::i16: return f.template operator()<int16_t>();
    case SampleType::u32: return f.template operator()<uint32_t>();
    case SampleType::i32: return f.template operator()<int32_t>();
    case SampleType::f32: return f.template operator()<float>();
    case SampleType::f64: break;
  }
  return f.template operator()<double>();
}

// Error of decoded values against the original: adds the squared errors and raises the
// largest absolute error. Samples of up to 16 bits are summed exactly in integers across
// calls (most calls are one short row: a long double sum per call cost more than the row),
// moved into the long double total before they could overflow; others in double over at
// most 4096 samples, then in long double.
struct ErrorSum {
  template <class T>
  void add(const T* decoded, const T* original, uint64_t n) {
    block_loop(n, [&](uint64_t i) { return decoded[i]; }, original);
  }
  // n samples decoded as the constant c.
  template <class T>
  void add_constant(T c, const T* original, uint64_t n) {
    block_loop(n, [c](uint64_t) { return c; }, original);
  }
  // Adds another sum (a page's).
  void merge(long double sse, double max_abs) {
    sse_ += sse;
    max_ = std::max(max_, max_abs);
  }
  long double sse() const { return sse_ + static_cast<long double>(isse_); }
  double max_abs() const { return std::max(max_, static_cast<double>(imax_)); }

 private:
  long double sse_ = 0;
  double max_ = 0;
  uint64_t isse_ = 0;      // exact part: under 2^30 + 4096 samples below 2^32 each, so below 2^63
  uint64_t icount_ = 0;    // samples in isse_
  int32_t imax_ = 0;

  // Adds an exact block sum of n samples, moving the total into sse_ before it could overflow.
  void add_exact(uint64_t block, uint64_t n) {
    isse_ += block;
    icount_ += n;
    if (icount_ >= (uint64_t{1} << 30)) {
      sse_ += static_cast<long double>(isse_);
      isse_ = 0;
      icount_ = 0;
    }
  }

  template <class T, class D>
  void block_loop(uint64_t n, D&& decoded, const T* original) {
    for (uint64_t i0 = 0; i0 < n; i0 += 4096) {
      const uint64_t i1 = std::min(n, i0 + 4096);
      if constexpr (std::is_integral_v<T> && sizeof(T) == 1) {
        // 8-bit: |d| <= 255 and d^2 <= 65025 fit 16-bit lanes (SSE2 multiplies and maxima of
        // 16-bit lanes; 32-bit ones need SSE4.1), summed into 32 bits: at most 4096 * 65025.
        uint32_t block = 0;
        int16_t m = 0;
        for (uint64_t i = i0; i < i1; ++i) {
          const int16_t d = static_cast<int16_t>(static_cast<int16_t>(decoded(i)) - static_cast<int16_t>(original[i]));
          const int16_t a = d < 0 ? static_cast<int16_t>(-d) : d;
          block += static_cast<uint16_t>(static_cast<uint16_t>(a) * static_cast<uint16_t>(a));
          m = a > m ? a : m;
        }
        imax_ = std::max<int32_t>(imax_, m);
        add_exact(block, i1 - i0);
      } else if constexpr (std::is_integral_v<T> && sizeof(T) == 2) {
        uint64_t block = 0;
        int32_t m = 0;
        for (uint64_t i = i0; i < i1; ++i) {
          const int32_t d = static_cast<int32_t>(decoded(i)) - static_cast<int32_t>(original[i]);
          const int32_t a = d < 0 ? -d : d;
          block += static_cast<uint64_t>(static_cast<uint32_t>(a)) * static_cast<uint32_t>(a);
          m = a > m ? a : m;
        }
        imax_ = std::max(imax_, m);
        add_exact(block, i1 - i0);
      } else {
        double block = 0, m = 0;
        for (uint64_t i = i0; i < i1; ++i) {
          const double d = static_cast<double>(decoded(i)) - static_cast<double>(original[i]);
          block += d * d;
          const double a = std::fabs(d);
          m = a > m ? a : m;
        }
        // Errors whose squares leave double's range (f64 data near 1e-300, or 1e+300 and
        // beyond, where d itself can overflow) are summed again in long double, whose
        // exponent reaches 2^+-16382: their squares underflowed to 0 or overflowed to inf.
        if (m != 0 && !(m >= 0x1p-450 && m <= 0x1p+450)) {
          long double wide = 0, wm = 0;
          for (uint64_t i = i0; i < i1; ++i) {
            const long double d = static_cast<long double>(decoded(i)) - static_cast<long double>(original[i]);
            wide += d * d;
            wm = std::max(wm, std::fabs(d));
          }
          sse_ += wide;
          max_ = std::max(max_, static_cast<double>(wm));
          continue;
        }
        sse_ += block;
        max_ = std::max(max_, m);
      }
    }
  }
};

// Writes a leaf model's values (rounded to T) into a dense grid over range r.
template <class T>
inline void fill_leaf(T* dst, const OwnedRange& r, int k, const std::array<uint64_t, kMaxDims>& origin,
                      const Strides& strides, const LeafEvaluator& ev, const double* coef, const NodeBox& box) {
  if (ev.ncoef == 1) {
    const T v = static_cast<T>(quantize_coefficient(ev.out_type, coef[0]));
    for_each_row(r, k, origin, strides, [&](const std::array<uint64_t, kMaxDims>&, uint64_t off, uint64_t n) {
      std::fill(dst + off, dst + off + n, v);
    });
    return;
  }
  for_each_row(r, k, origin, strides, [&](const std::array<uint64_t, kMaxDims>& c0, uint64_t off, uint64_t n) {
    std::array<uint64_t, kMaxDims> c = c0;
    for (uint64_t i = 0; i < n; ++i) {
      c[0] = c0[0] + i;
      dst[off + i] = static_cast<T>(ev(coef, box, c));
    }
  });
}

}  // namespace mdt::detail
