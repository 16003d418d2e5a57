// Private: k-D iteration helpers over sample ranges.
#pragma once

#include <array>
#include <cstdint>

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

}  // namespace mdt::detail
