// Small inline kernels shared by the BON tree builder and BonTree (paper §3.2-3.3).
// Basis b_i = product of the node-centred x_j over the set bits j of i; index bit j <-> axis j.
#pragma once

#include <cstdint>

#include "mdt/tree.hpp"

namespace mdt::detail {

// 1-D moments of a node along one axis of width w units: m0 = <1,1> and m2 = <x,x> with x
// node-centred (<x,1> = 0 by symmetry). The basis norms are products of these (§3.2 notes).
//   voxel, grid_sum:  sample points -(w-1)/2 .. (w-1)/2   -> m0 = w, m2 = w (w^2 - 1) / 12
//   voxel, integral:  the box [-w/2, w/2]                 -> m0 = w, m2 = w^3 / 12
//   cell (integral):  as above; a flat axis is a point    -> m0 = 1, m2 = 0
struct AxisMoments {
  double m0 = 1;
  double m2 = 0;
};

inline AxisMoments axis_moments(uint32_t w, bool flat, Convention c, InnerProduct ip) noexcept {
  const double d = static_cast<double>(w);
  if (c == Convention::cell) {
    if (flat) return {1.0, 0.0};
    return {d, d * d * d / 12.0};
  }
  if (ip == InnerProduct::grid_sum) return {d, d * (d * d - 1.0) / 12.0};
  return {d, d * d * d / 12.0};
}

// B[i] = <b_i, b_i> for all 2^k basis functions.
inline void basis_norms(int k, const AxisMoments* m, double* B) noexcept {
  B[0] = 1.0;
  for (int j = 0; j < k; ++j) {
    const int n = 1 << j;
    for (int i = 0; i < n; ++i) {
      B[i + n] = B[i] * m[j].m2;
      B[i] *= m[j].m0;
    }
  }
}

// Unscaled coefficients of a child, expressed for the parent: x_j = x_j^(child) + delta with
// delta = child centre - parent centre, so <g_c, b_i> gains delta * (A_c)_{i - 2^j} for every i
// with bit j (§3.3 Example 3.3; delta = -w_R/2 for the low child and +w_L/2 for the high one).
inline void shift_up(double* A, int nc, int j, double delta) noexcept {
  const int bit = 1 << j;
  for (int i = 0; i < nc; ++i)
    if (i & bit) A[i] += delta * A[i ^ bit];
}

// The inverse direction for functions: parent coefficients F re-expanded in a child's basis.
inline void shift_down(double* F, int nc, int j, double delta) noexcept {
  const int bit = 1 << j;
  for (int i = 0; i < nc; ++i)
    if (!(i & bit)) F[i] += delta * F[i | bit];
}

// f(x) = sum_i a_i prod_{j in i} x_j for nc = 2^k coefficients (nc = 1: the constant).
inline double eval_poly(const double* a, int nc, int k, const double* x) noexcept {
  if (nc == 1) return a[0];
  double t[256];
  for (int i = 0; i < nc; ++i) t[i] = a[i];
  for (int j = k - 1; j >= 0; --j) {
    const int n = 1 << j;
    for (int i = 0; i < n; ++i) t[i] += x[j] * t[i + n];
  }
  return t[0];
}

}  // namespace mdt::detail
