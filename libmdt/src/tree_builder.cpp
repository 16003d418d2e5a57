// One-pass, bottom-up construction of the BON tree (paper §3.3, §4).
//
// Order. One depth-first, post-order recursion over the tree does everything: it assigns
// level-order indices (a DFS meets the nodes of one depth left to right, exactly as level
// order does, so a per-depth counter is each node's index and its children's first index),
// computes height-1 nodes from their samples and every other node from its children in O(1)
// (O(2^k * children)) work. Level sizes are known in closed form (bon_geometry.cpp), so no
// breadth-first pass, box list or per-node allocation is needed. For k = 3, a height-2 node
// with a full 4x4x4 box has its eight height-1 children computed by one typed kernel.
//
// What a node carries while building: its scaled coefficients a_i (in coef_) and its squared
// residual e^2 = ||g - f||^2 (returned up the recursion), not <g,g>. Since
// <g,g> = e^2 + sum_i A_i^2 / <b_i,b_i> the two are equivalent, but carrying e^2 avoids the
// catastrophic difference <g,g> - sum A_i^2/<b_i,b_i> of §3.3. The parent's e^2 is
//   e^2 = sum_c e_c^2 + sum_c ||f_c - f|_c||^2 = sum_c e_c^2 + sum_c sum_n (a_c,n - F_c,n)^2 <b_n,b_n>_c
// (Pythagoras: the children's residuals are orthogonal to every parent basis function, since
// b_i restricted to a child lies in the child's span), where F_c are the parent's coefficients
// re-expanded about the child's centre. Every term is non-negative, so no cancellation occurs
// except in forming the differences a_c - F_c, which are accurate to about eps |a| (and the
// parent's own rounding enters only quadratically, because f is a least-squares optimum).
// In addition every sample is taken relative to one per-volume reference (the mean of an
// evenly strided subsample); a_0 gets it added back. Stated bound and its test: see
// tests/unit/test_tree_numerics.cpp.
#include <algorithm>
#include <atomic>
#include <cfloat>
#include <cmath>
#include <cstring>
#include <new>
#include <type_traits>
#include <string>
#include <vector>

#include "internal/memory.hpp"
#include "internal/threads.hpp"
#include "internal/tree_builder.hpp"
#include "internal/tree_math.hpp"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace mdt {
namespace {

using detail::AxisMoments;
using detail::axis_moments;
using detail::basis_norms;

constexpr int kMaxLevels = 40;

struct Setup {
  int k = 1;
  Convention conv = Convention::voxel;
  InnerProduct ip = InnerProduct::grid_sum;  // cell: integral
  Model model = Model::voxel_mean;
  int nc = 1;  // coefficients per node
  std::array<uint32_t, kMaxDims> units{};
  std::array<uint32_t, kMaxDims> pad{};  // lattice offset (BonGeometry::pads)
  std::array<bool, kMaxDims> flat{};
  std::array<uint64_t, kMaxDims> stride{};  // sample strides, x fastest
  double shift = 0;                         // per-volume reference subtracted from samples
  double* e2_out = nullptr;                 // test hook: every node's e^2
  // Lq nodal errors (q != 2). minmax: voxel mean with q = inf, exact from per-node min/max.
  bool lq = false;
  bool minmax = false;
  double q = 2.0;
  bool q_inf = false;
  int q_int = 0;  // integer q <= 64, else 0 (std::pow)
};

double int_pow(double x, int q) noexcept {
  double r = 1;
  while (q) {
    if (q & 1) r *= x;
    x *= x;
    q >>= 1;
  }
  return r;
}

inline double pow_q(const Setup& s, double r) noexcept {
  return s.q_int ? int_pow(r, s.q_int) : std::pow(r, s.q);
}

// (mean of |r|^q)^(1/q) over n residuals, scaled by the maximum (no overflow); q = inf: max.
inline double lq_of(const Setup& s, const double* r, int n) noexcept {
  double m = 0;
  for (int i = 0; i < n; ++i) m = std::max(m, std::fabs(r[i]));
  if (s.q_inf || m == 0) return m;
  // Where the largest is subnormal (f64 data near 1e-310) its reciprocal overflows, and 0 * inf
  // made the error NaN: divide by it there.
  const double inv = 1.0 / m;
  const bool divide = !std::isfinite(inv);
  double sum = 0;
  for (int i = 0; i < n; ++i) sum += pow_q(s, divide ? std::fabs(r[i]) / m : std::fabs(r[i]) * inv);
  return m * std::pow(sum / n, 1.0 / s.q);
}

// What a node hands its parent while building: e^2, and for the Lq errors the min/max of its
// samples (raw units; voxel mean, q = inf) or its Lq error if already known (else -1).
// Trivial on purpose: build() keeps an uninitialised array of 256 per frame.
struct NodeAcc {
  double e2;
  double mn;
  double mx;
  double lq;
};
constexpr NodeAcc kNoAcc{0, 0, 0, -1};

inline AxisMoments moments(const Setup& s, int j, uint32_t w) noexcept {
  return axis_moments(w, s.flat[j], s.conv, s.ip);
}

// 12^-m: the norm of prod_{j in T} t_j over a unit cell, |T| = m.
constexpr double kInv12PowTable[9] = {1.0,
                                 1.0 / 12,
                                 1.0 / 144,
                                 1.0 / 1728,
                                 1.0 / 20736,
                                 1.0 / 248832,
                                 1.0 / 2985984,
                                 1.0 / 35831808,
                                 1.0 / 429981696};

// popcount without relying on a hardware instruction (the library is built for baseline x86-64).
constexpr int bit_count(unsigned n) noexcept {
  int c = 0;
  for (; n; n &= n - 1) ++c;
  return c;
}

// 12^-|n| for every basis index n < 256.
struct CellWeights {
  double w[256];
  constexpr CellWeights() : w() {
    for (unsigned n = 0; n < 256; ++n) w[n] = kInv12PowTable[bit_count(n)];
  }
};
constexpr CellWeights kCellWeights{};

template <class T, int K>  // K = 3: compile-time rank with the typed fast path; K = 0: runtime
class Builder {
 public:
  Builder(const Setup& s, const T* data, TreeNode* nodes, double* coef, const uint64_t* level_start,
          int levels)
      : s_(s), data_(data), nodes_(nodes), coef_(coef) {
    for (int d = 0; d < levels; ++d) next_[d] = level_start[d];
    const int k = rank();
    if (s_.model != Model::voxel_mean)
      child_norms_.resize(static_cast<std::size_t>(1) << (2 * k));
    if (s_.conv == Convention::cell) {
      std::size_t n = 1;
      for (int j = 0; j < k; ++j) n *= 3;
      gather_.resize(n);
      tmp0_.resize(n);
      tmp1_.resize(n);
    }
    // Basis norms of full height-1 nodes (2 units per axis) for the k = 3 kernels.
    AxisMoments m[kMaxDims], mg[kMaxDims];
    for (int j = 0; j < k; ++j) {
      m[j] = axis_moments(2, false, s_.conv, s_.ip);
      mg[j] = axis_moments(2, false, Convention::voxel, InnerProduct::grid_sum);
    }
    double B[256], Bg[256];
    if (k <= 3) {
      basis_norms(k, m, B);
      basis_norms(k, mg, Bg);
      for (int i = 0; i < (1 << k); ++i) {
        inv_b2_[i] = 1.0 / B[i];
        int_wt2_[i] = i == 0 ? 0.0 : 1.0 / Bg[i] - 1.0 / B[i];
      }
    }
  }

  // Builds the whole tree; returns the root's e^2 (root finalized too).
  double run(int root_height) {
    NodeBox root;
    for (int j = 0; j < rank(); ++j) root.hi[j] = s_.units[j];
    next_[0] = 1;
    const NodeAcc r = build(0, root, root_height, 0);
    finalize_root(root, r);
    return r.e2;
  }

  // Parallel build, step 2: the subtree of node idx (box, height h, at depth `depth`), its
  // descendants at depth d numbered from starts[d] on. Returns the subtree root's
  // accumulator; its parent's combine finalizes it.
  NodeAcc run_subtree(uint32_t idx, const NodeBox& box, int h, int depth, const uint64_t* starts, int levels) {
    for (int d = depth + 1; d < levels; ++d) next_[d] = starts[d];
    return build(idx, box, h, depth);
  }
  // Parallel build, step 3: node idx of height h >= 2 from its built children (first at fc),
  // as build() would do it. The root (idx 0) is finalized here too.
  NodeAcc run_top(uint32_t idx, const NodeBox& box, int h, uint32_t fc, const NodeAcc* e2c) {
    const uint8_t br = start_node(idx, box, h);
    nodes_[idx].first_child = fc;
    const NodeAcc r = combine(idx, box, h, br, fc, e2c);
    if (idx == 0) finalize_root(box, r);
    return r;
  }

  uint8_t branch(const NodeBox& b, int h) const noexcept { return branch_of(b, h); }
  NodeBox child(const NodeBox& b, int h, uint8_t br, unsigned c) const noexcept { return child_box(b, h, br, c); }

  bool error_overflow() const noexcept { return overflow_; }
  bool lq_overflow() const noexcept { return lq_overflow_; }

 private:
  int rank() const noexcept { return K > 0 ? K : s_.k; }

  // BonGeometry::split_at, branch and child, on the builder's copy of the geometry.
  uint32_t split_at(const NodeBox& b, int j, int h) const noexcept {
    return BonGeometry::split_point(b.lo[j], s_.pad[j], h);
  }

  uint8_t branch_of(const NodeBox& b, int h) const noexcept {
    unsigned bits = 0;
    for (int j = 0; j < rank(); ++j) {
      const uint32_t sp = split_at(b, j, h);
      if (b.lo[j] < sp && sp < b.hi[j]) bits |= 1u << j;
    }
    return static_cast<uint8_t>(bits);
  }

  NodeBox child_box(const NodeBox& b, int h, uint8_t br, unsigned c) const noexcept {
    NodeBox r = b;
    int sb = 0;
    for (int j = 0; j < rank(); ++j) {
      if (!(br & (1u << j))) continue;
      if (c & (1u << sb))
        r.lo[j] = split_at(b, j, h);
      else
        r.hi[j] = split_at(b, j, h);
      ++sb;
    }
    return r;
  }

  double* coef(uint64_t idx) noexcept { return coef_ + idx * static_cast<uint64_t>(s_.nc); }

  // Adds the reference back to a_0 and stores the L2 nodal error sqrt(e^2 / <1,1>): the RMS
  // of g - f over the node (§4.3; grid_sum: over the samples, integral: over the box).
  // Lq mode: stores the Lq error instead when known here (min/max, or r.lq >= 0); the
  // remaining nodes get theirs from the sample pass after the build.
  void finalize(uint64_t idx, const NodeAcc& r, double b0) noexcept {
    if constexpr (kSmallInt) {
      if (minmax_only()) {  // e^2 is not kept; the error is max |g - mean|, finite for integers
        const double a0 = coef(idx)[0] += s_.shift;
        nodes_[idx].error = static_cast<float>(std::max(r.mx - a0, a0 - r.mn));
        return;
      }
    }
    const double e2 = r.e2;
    const double a0 = coef(idx)[0] += s_.shift;
    if (s_.e2_out) s_.e2_out[idx] = e2;
    const double e = std::sqrt(std::max(e2, 0.0) / b0);
    if (!(e <= static_cast<double>(FLT_MAX))) {
      overflow_ = true;
      nodes_[idx].error = std::isnan(e) ? NAN : FLT_MAX;
      return;
    }
    nodes_[idx].error = static_cast<float>(e);
    if (!s_.lq) return;
    double l;
    if (s_.minmax)
      l = std::max(r.mx - a0, a0 - r.mn);  // = max |g - mean| over the samples, exactly
    else if (r.lq >= 0)
      l = r.lq;
    else
      return;
    if (!(l <= static_cast<double>(FLT_MAX))) {
      lq_overflow_ = true;
      nodes_[idx].error = FLT_MAX;
      return;
    }
    nodes_[idx].error = static_cast<float>(l);
  }

  // The fields of node idx that do not depend on the data; returns its branch bits.
  uint8_t start_node(uint32_t idx, const NodeBox& box, int h) noexcept {
    TreeNode& n = nodes_[idx];
    const uint8_t br = branch_of(box, h);
    n.branch = br;
    n.height = static_cast<uint8_t>(h);
    n.importance = 255;
    n.reserved = 0;
    return br;
  }

  // The root has no parent to finalize it (combine() finalizes the children).
  void finalize_root(const NodeBox& root, const NodeAcc& r) noexcept {
    double b0 = 1;
    for (int j = 0; j < rank(); ++j) b0 *= moments(s_, j, root.hi[j]).m0;
    finalize(0, r, b0);
  }

  NodeAcc build(uint32_t idx, const NodeBox& box, int h, int depth) {
    TreeNode& n = nodes_[idx];
    const uint8_t br = start_node(idx, box, h);
    if (h == 1) {
      n.first_child = 0;
      return s_.conv == Convention::cell ? bottom_cell(idx, box) : bottom_voxel(idx, box);
    }
    const int nch = 1 << bit_count(br);
    const uint32_t fc = static_cast<uint32_t>(next_[depth + 1]);
    next_[depth + 1] += static_cast<uint64_t>(nch);
    n.first_child = fc;
    NodeAcc e2c[256];
    if (K == 3 && h == 2 && box.hi[0] - box.lo[0] == 4 && box.hi[1] - box.lo[1] == 4 &&
        box.hi[2] - box.lo[2] == 4) {
      if constexpr (kSmallInt) {
        if (minmax_only()) return fast8_mean_minmax(idx, fc, box);
      }
      if (s_.conv == Convention::cell)
        fast8_cell(fc, box, e2c);
      else
        fast8_voxel(fc, box, e2c);
    } else {
      for (int c = 0; c < nch; ++c)
        e2c[c] = build(fc + static_cast<uint32_t>(c), child_box(box, h, br, static_cast<unsigned>(c)),
                       h - 1, depth + 1);
    }
    return combine(idx, box, h, br, fc, e2c);
  }

  // ---- parent from children (§3.3) -------------------------------------------------------

  NodeAcc combine(uint32_t idx, const NodeBox& box, int h, uint8_t br, uint32_t fc, const NodeAcc* e2c) {
    const int k = rank();
    const int nc = s_.nc;
    // Per axis: parent moments; for split axes the low/high child moments and the offsets
    // child centre - parent centre: -w_R/2 (low child) and +w_L/2 (high child).
    AxisMoments mp[kMaxDims], mlo[kMaxDims], mhi[kMaxDims];
    double dlo[kMaxDims], dhi[kMaxDims];
    int split[kMaxDims];
    int ns = 0;
    for (int j = 0; j < k; ++j) {
      const uint32_t w = box.hi[j] - box.lo[j];
      mp[j] = moments(s_, j, w);
      if (br & (1u << j)) {
        const uint32_t wl = split_at(box, j, h) - box.lo[j], wr = w - wl;
        mlo[j] = moments(s_, j, wl);
        mhi[j] = moments(s_, j, wr);
        dlo[j] = -0.5 * static_cast<double>(wr);
        dhi[j] = 0.5 * static_cast<double>(wl);
        split[ns++] = j;
      } else {
        mlo[j] = mhi[j] = mp[j];
        dlo[j] = dhi[j] = 0;
      }
    }
    const int nch = 1 << ns;
    double* a = coef(idx);
    NodeAcc res = kNoAcc;
    double e2 = 0;
    for (int c = 0; c < nch; ++c) e2 += e2c[c].e2;
    if (s_.minmax) {
      res.mn = e2c[0].mn;
      res.mx = e2c[0].mx;
      for (int c = 1; c < nch; ++c) {
        res.mn = std::min(res.mn, e2c[c].mn);
        res.mx = std::max(res.mx, e2c[c].mx);
      }
    }

    if (nc == 1) {  // voxel mean (Example 3.2): a = sum_c <1,1>_c a_c / <1,1>
      double b0c[256];
      double A = 0, b0 = 1;
      for (int j = 0; j < k; ++j) b0 *= mp[j].m0;
      for (int c = 0; c < nch; ++c) {
        double bc = 1;
        int sb = 0;
        for (int j = 0; j < k; ++j) {
          if (sb < ns && split[sb] == j) {
            bc *= (c >> sb) & 1 ? mhi[j].m0 : mlo[j].m0;
            ++sb;
          } else {
            bc *= mp[j].m0;
          }
        }
        b0c[c] = bc;
        A += bc * coef(fc + static_cast<uint32_t>(c))[0];
      }
      const double mean = A / b0;
      a[0] = mean;
      const bool want_e2 = !minmax_only();
      for (int c = 0; c < nch; ++c) {
        const uint64_t ch = fc + static_cast<uint32_t>(c);
        const double d = coef(ch)[0] - mean;
        if (want_e2) e2 += b0c[c] * d * d;
        finalize(ch, e2c[c], b0c[c]);
      }
      res.e2 = e2;
      return res;
    }

    // k-linear: A = sum over children of the basis-shifted unscaled child coefficients,
    // one split axis after another (Example 3.3).
    res.e2 = combine_linear(idx, mp, mlo, mhi, dlo, dhi, split, ns, fc, e2c, e2);
    return res;
  }

  double combine_linear(uint32_t idx, const AxisMoments* mp, const AxisMoments* mlo, const AxisMoments* mhi,
                        const double* dlo, const double* dhi, const int* split, int ns, uint32_t fc,
                        const NodeAcc* e2c, double e2) {
    const int k = rank();
    const int nc = K > 0 ? 1 << K : s_.nc;
    const int nch = 1 << ns;
    double* a = coef(idx);
    double A[256], F[256], Bp[256];
    basis_norms(k, mp, Bp);
    for (int i = 0; i < nc; ++i) A[i] = 0;
    for (int c = 0; c < nch; ++c) {
      AxisMoments mc[kMaxDims];
      for (int j = 0; j < k; ++j) mc[j] = mp[j];
      for (int sb = 0; sb < ns; ++sb) mc[split[sb]] = (c >> sb) & 1 ? mhi[split[sb]] : mlo[split[sb]];
      double* Bc = child_norms_.data() + static_cast<std::size_t>(c) * static_cast<std::size_t>(nc);
      basis_norms(k, mc, Bc);
      const double* ac = coef(fc + static_cast<uint32_t>(c));
      for (int i = 0; i < nc; ++i) F[i] = ac[i] * Bc[i];
      for (int sb = 0; sb < ns; ++sb)
        detail::shift_up(F, nc, split[sb], (c >> sb) & 1 ? dhi[split[sb]] : dlo[split[sb]]);
      for (int i = 0; i < nc; ++i) A[i] += F[i];
    }
    for (int i = 0; i < nc; ++i) a[i] = Bp[i] > 0 ? A[i] / Bp[i] : 0.0;
    for (int c = 0; c < nch; ++c) {
      const uint64_t ch = fc + static_cast<uint32_t>(c);
      const double* Bc = child_norms_.data() + static_cast<std::size_t>(c) * static_cast<std::size_t>(nc);
      for (int i = 0; i < nc; ++i) F[i] = a[i];
      for (int sb = 0; sb < ns; ++sb)
        detail::shift_down(F, nc, split[sb], (c >> sb) & 1 ? dhi[split[sb]] : dlo[split[sb]]);
      const double* ac = coef(ch);
      double extra = 0;
      for (int i = 0; i < nc; ++i) {
        const double d = ac[i] - F[i];
        extra += d * d * Bc[i];
      }
      e2 += extra;
      finalize(ch, e2c[c], Bc[0]);
    }
    return e2;
  }

  // ---- height-1 nodes from samples ------------------------------------------------------

  uint64_t offset_of(const NodeBox& b) const noexcept {
    uint64_t o = 0;
    for (int j = 0; j < rank(); ++j) o += uint64_t{b.lo[j]} * s_.stride[j];
    return o;
  }

  // Voxel convention: 1 or 2 voxels per axis.
  NodeAcc bottom_voxel(uint32_t idx, const NodeBox& box) {
    const int k = rank();
    const int nv = 1 << k;
    const T* base = data_ + offset_of(box);
    double v[256];
    bool present[256];
    int e[kMaxDims];
    for (int j = 0; j < k; ++j) e[j] = static_cast<int>(box.hi[j] - box.lo[j]);
    int count = 0;
    double sum = 0;
    NodeAcc res = kNoAcc;
    res.mn = res.mx = static_cast<double>(base[0]);
    for (int n = 0; n < nv; ++n) {
      bool p = true;
      uint64_t off = 0;
      for (int j = 0; j < k; ++j) {
        if (!((n >> j) & 1)) continue;
        if (e[j] == 1) {
          p = false;
          break;
        }
        off += s_.stride[j];
      }
      present[n] = p;
      v[n] = p ? static_cast<double>(base[off]) - s_.shift : 0.0;
      if (p) {
        ++count;
        sum += v[n];
        const double raw = static_cast<double>(base[off]);
        res.mn = std::min(res.mn, raw);
        res.mx = std::max(res.mx, raw);
      }
    }
    double* a = coef(idx);
    if (s_.nc == 1) {  // mean and e^2 about it, two-pass (exact to rounding, no cancellation)
      const double m = sum / count;
      double e2 = 0;
      for (int n = 0; n < nv; ++n)
        if (present[n]) e2 += (v[n] - m) * (v[n] - m);
      a[0] = m;
      res.e2 = e2;
      return res;
    }
    // Orthogonal transform with the node-centred basis: x_j = -1/2, +1/2 on a 2-voxel axis.
    for (int j = 0; j < k; ++j) {
      if (e[j] != 2) continue;
      const int bit = 1 << j;
      for (int n = 0; n < nv; ++n) {
        if (n & bit) continue;
        const double u = v[n], w = v[n | bit];
        v[n] = u + w;
        v[n | bit] = 0.5 * (w - u);
      }
    }
    AxisMoments m[kMaxDims], mg[kMaxDims];
    for (int j = 0; j < k; ++j) {
      m[j] = moments(s_, j, static_cast<uint32_t>(e[j]));
      mg[j] = axis_moments(static_cast<uint32_t>(e[j]), false, Convention::voxel, InnerProduct::grid_sum);
    }
    double B[256], Bg[256];
    basis_norms(k, m, B);
    for (int i = 0; i < nv; ++i) a[i] = B[i] > 0 ? v[i] / B[i] : 0.0;
    if (s_.ip == InnerProduct::grid_sum) return res;  // as many samples as basis functions: exact
    // Integral form: A_i are the same as for the grid sum (the integral of x over a voxel is
    // its centre), and the grid fit is exact, so e^2 = sum_i A_i^2 (1/<b_i,b_i>_grid - 1/<b_i,b_i>).
    basis_norms(k, mg, Bg);
    double e2 = 0;
    for (int i = 1; i < nv; ++i)
      if (Bg[i] > 0) e2 += v[i] * v[i] * (1.0 / Bg[i] - 1.0 / B[i]);
    res.e2 = e2;
    return res;
  }

  // Cell convention: 1 or 2 cells per axis (flat axes: one sample, zero width).
  NodeAcc bottom_cell(uint32_t idx, const NodeBox& box) {
    const int k = rank();
    const int nc = s_.nc;
    int e[kMaxDims], len[kMaxDims];
    uint64_t gs[kMaxDims];  // strides in the gathered block
    uint64_t total = 1;
    for (int j = 0; j < k; ++j) {
      e[j] = static_cast<int>(box.hi[j] - box.lo[j]);
      len[j] = s_.flat[j] ? 1 : e[j] + 1;
      gs[j] = total;
      total *= static_cast<uint64_t>(len[j]);
    }
    // Gather the (up to 3^k) samples, x fastest.
    const T* base = data_ + offset_of(box);
    {
      int p[kMaxDims] = {};
      for (uint64_t t = 0; t < total; ++t) {
        uint64_t off = 0;
        for (int j = 0; j < k; ++j) off += static_cast<uint64_t>(p[j]) * s_.stride[j];
        gather_[t] = static_cast<double>(base[off]) - s_.shift;
        for (int j = 0; j < k; ++j) {
          if (++p[j] < len[j]) break;
          p[j] = 0;
        }
      }
    }
    // A_i = integral of (interpolant * b_i): separable weights of the hat functions restricted
    // to the node. Per axis: 2 cells -> samples at -1, 0, 1: w0 = (1/2, 1, 1/2),
    // w1 = (-1/3, 0, 1/3); 1 cell -> samples at -1/2, 1/2: w0 = (1/2, 1/2), w1 = (-1/12, 1/12);
    // flat -> w0 = (1), w1 = (0).
    static constexpr double w0_2[3] = {0.5, 1.0, 0.5}, w1_2[3] = {-1.0 / 3, 0.0, 1.0 / 3};
    static constexpr double w0_1[2] = {0.5, 0.5}, w1_1[2] = {-1.0 / 12, 1.0 / 12};
    static constexpr double w0_f[1] = {1.0}, w1_f[1] = {0.0};
    {
      const double* src = gather_.data();
      double* dst = tmp0_.data();
      uint64_t inner = 1;
      for (int j = 0; j < k; ++j) {
        uint64_t outer = 1;
        for (int i = j + 1; i < k; ++i) outer *= static_cast<uint64_t>(len[i]);
        const int L = len[j];
        const double* w0 = L == 3 ? w0_2 : L == 2 ? w0_1 : w0_f;
        const double* w1 = L == 3 ? w1_2 : L == 2 ? w1_1 : w1_f;
        for (uint64_t o = 0; o < outer; ++o)
          for (uint64_t in = 0; in < inner; ++in) {
            double s0 = 0, s1 = 0;
            for (int p = 0; p < L; ++p) {
              const double g = src[(o * static_cast<uint64_t>(L) + static_cast<uint64_t>(p)) * inner + in];
              s0 += w0[p] * g;
              s1 += w1[p] * g;
            }
            dst[(o * 2) * inner + in] = s0;
            dst[(o * 2 + 1) * inner + in] = s1;
          }
        inner *= 2;
        src = dst;
        dst = (dst == tmp0_.data()) ? tmp1_.data() : tmp0_.data();
      }
      AxisMoments m[kMaxDims];
      for (int j = 0; j < k; ++j) m[j] = moments(s_, j, static_cast<uint32_t>(e[j]));
      double B[256];
      basis_norms(k, m, B);
      double* a = coef(idx);
      for (int i = 0; i < nc; ++i) a[i] = B[i] > 0 ? src[i] / B[i] : 0.0;
    }
    // e^2 = integral of (g - f)^2, cell by cell: both are k-linear in a cell, so expand the
    // difference in the cell-centred basis prod t_j (orthogonal, norm 12^-|T|).
    const double* a = coef(idx);
    unsigned flatmask = 0;
    for (int j = 0; j < k; ++j)
      if (s_.flat[j]) flatmask |= 1u << j;
    int ncell[kMaxDims];
    uint64_t cells = 1;
    for (int j = 0; j < k; ++j) {
      ncell[j] = s_.flat[j] ? 1 : e[j];
      cells *= static_cast<uint64_t>(ncell[j]);
    }
    double e2 = 0;
    int cp[kMaxDims] = {};
    double G[256], F[256];
    for (uint64_t t = 0; t < cells; ++t) {
      uint64_t coff = 0;
      for (int j = 0; j < k; ++j) coff += static_cast<uint64_t>(cp[j]) * gs[j];
      for (int n = 0; n < nc; ++n) {
        if (n & static_cast<int>(flatmask)) {
          G[n] = 0;
          continue;
        }
        uint64_t off = coff;
        for (int j = 0; j < k; ++j)
          if ((n >> j) & 1) off += gs[j];
        G[n] = gather_[off];
      }
      for (int j = 0; j < k; ++j) {
        if (s_.flat[j]) continue;
        const int bit = 1 << j;
        for (int n = 0; n < nc; ++n) {
          if (n & bit) continue;
          const double u = G[n], w = G[n | bit];
          G[n] = 0.5 * (u + w);
          G[n | bit] = w - u;
        }
      }
      for (int n = 0; n < nc; ++n) F[n] = a[n];
      for (int j = 0; j < k; ++j)
        if (!s_.flat[j] && e[j] == 2) detail::shift_down(F, nc, j, cp[j] ? 0.5 : -0.5);
      for (int n = 0; n < nc; ++n) {
        if (n & static_cast<int>(flatmask)) continue;
        const double d = G[n] - F[n];
        e2 += d * d * kCellWeights.w[n];
      }
      for (int j = 0; j < k; ++j) {
        if (++cp[j] < ncell[j]) break;
        cp[j] = 0;
      }
    }
    NodeAcc res = kNoAcc;
    res.e2 = e2;
    return res;
  }

  // ---- k = 3 kernels: the eight 2x2x2 children of a full 4x4x4 height-2 node ------------

  void set_leaf(uint32_t i) noexcept {
    TreeNode& n = nodes_[i];
    n.first_child = 0;
    n.branch = 7;
    n.height = 1;
    n.importance = 255;
    n.reserved = 0;
  }

  // Voxel mean with the L-infinity error (min/max) on 8- and 16-bit samples: e^2 is not needed
  // (the node error is max |g - mean| and integers are finite), and sums of 8 samples are exact
  // in integers, so the means are exact too.
  static constexpr bool kSmallInt = std::is_integral_v<T> && sizeof(T) <= 2;
  bool minmax_only() const noexcept { return kSmallInt && s_.nc == 1 && s_.minmax && !s_.e2_out; }

#if defined(__SSE2__)
  // Sums, minima and maxima of the eight 2x2x2 children of the 4x4x4 u8 block at p0 (child
  // c = bx + 2 by + 4 bz, as in the scalar loop). One vector per z holds rows y = 0..3 of
  // four bytes each; z, y and x pairs are folded by shifts, sums in 16 bits (8 * 255 < 2^16).
  static void block8_u8(const uint8_t* p0, uint64_t sy, uint64_t sz, int32_t* sum, double* mn, double* mx) {
    auto row = [](const uint8_t* p) {
      int32_t w;
      std::memcpy(&w, p, 4);
      return w;
    };
    const __m128i zero = _mm_setzero_si128();
    for (int bz = 0; bz < 2; ++bz) {
      const uint8_t* q0 = p0 + static_cast<uint64_t>(2 * bz) * sz;
      const uint8_t* q1 = q0 + sz;
      const __m128i a = _mm_setr_epi32(row(q0), row(q0 + sy), row(q0 + 2 * sy), row(q0 + 3 * sy));
      const __m128i b = _mm_setr_epi32(row(q1), row(q1 + sy), row(q1 + 2 * sy), row(q1 + 3 * sy));
      __m128i lo = _mm_min_epu8(a, b), hi = _mm_max_epu8(a, b);
      lo = _mm_min_epu8(lo, _mm_srli_si128(lo, 4));  // y pairs: bytes 0-3 (y 0, 1), 8-11 (y 2, 3)
      hi = _mm_max_epu8(hi, _mm_srli_si128(hi, 4));
      lo = _mm_min_epu8(lo, _mm_srli_si128(lo, 1));  // x pairs: bytes 0, 2, 8, 10
      hi = _mm_max_epu8(hi, _mm_srli_si128(hi, 1));
      __m128i s01 = _mm_add_epi16(_mm_unpacklo_epi8(a, zero), _mm_unpacklo_epi8(b, zero));  // y 0 | y 1
      __m128i s23 = _mm_add_epi16(_mm_unpackhi_epi8(a, zero), _mm_unpackhi_epi8(b, zero));  // y 2 | y 3
      s01 = _mm_add_epi16(s01, _mm_srli_si128(s01, 8));
      s23 = _mm_add_epi16(s23, _mm_srli_si128(s23, 8));
      s01 = _mm_add_epi16(s01, _mm_srli_si128(s01, 2));  // 16-bit lanes 0 and 2
      s23 = _mm_add_epi16(s23, _mm_srli_si128(s23, 2));
      int32_t* cs = sum + 4 * bz;
      double* cn = mn + 4 * bz;
      double* cx = mx + 4 * bz;
      cs[0] = _mm_extract_epi16(s01, 0);
      cs[1] = _mm_extract_epi16(s01, 2);
      cs[2] = _mm_extract_epi16(s23, 0);
      cs[3] = _mm_extract_epi16(s23, 2);
      cn[0] = _mm_extract_epi16(lo, 0) & 0xff;
      cn[1] = _mm_extract_epi16(lo, 1) & 0xff;
      cn[2] = _mm_extract_epi16(lo, 4) & 0xff;
      cn[3] = _mm_extract_epi16(lo, 5) & 0xff;
      cx[0] = _mm_extract_epi16(hi, 0) & 0xff;
      cx[1] = _mm_extract_epi16(hi, 1) & 0xff;
      cx[2] = _mm_extract_epi16(hi, 4) & 0xff;
      cx[3] = _mm_extract_epi16(hi, 5) & 0xff;
    }
  }
#endif

  // The whole 4x4x4 height-2 node idx and its eight children, with combine()'s arithmetic
  // in its order (so the coefficients are the same doubles) but none of its generic set-up.
  NodeAcc fast8_mean_minmax(uint32_t idx, uint32_t fc, const NodeBox& box)
    requires kSmallInt {
    const uint64_t sy = s_.stride[1], sz = s_.stride[2];
    const T* p0 = data_ + offset_of(box);
    const double sh = s_.shift;
    // <1,1> of a child and of the node: voxel moments m0 are the widths (2 and 4 per axis),
    // so combine()'s products are exactly 8 and 64.
    constexpr double bc = 8, b0 = 64;
    int32_t sum[8];
    double a[8], mn[8], mx[8], A = 0;
#if defined(__SSE2__)
    if constexpr (std::is_same_v<T, uint8_t>) {
      block8_u8(p0, sy, sz, sum, mn, mx);
    } else
#endif
    {
      for (int c = 0; c < 8; ++c) {
        const T* q = p0 + 2 * (c & 1) + ((c >> 1) & 1) * 2 * sy + ((c >> 2) & 1) * 2 * sz;
        const T v0 = q[0], v1 = q[1], v2 = q[sy], v3 = q[sy + 1];
        const T v4 = q[sz], v5 = q[sz + 1], v6 = q[sz + sy], v7 = q[sz + sy + 1];
        sum[c] = (int32_t{v0} + v1 + v2 + v3) + (int32_t{v4} + v5 + v6 + v7);
        mn[c] = std::min(std::min(std::min(v0, v1), std::min(v2, v3)), std::min(std::min(v4, v5), std::min(v6, v7)));
        mx[c] = std::max(std::max(std::max(v0, v1), std::max(v2, v3)), std::max(std::max(v4, v5), std::max(v6, v7)));
      }
    }
    for (int c = 0; c < 8; ++c) {
      a[c] = static_cast<double>(sum[c]) * 0.125 - sh;
      A += bc * a[c];
    }
    coef(idx)[0] = A / b0;
    NodeAcc res{0, mn[0], mx[0], -1};
    for (int c = 0; c < 8; ++c) {
      const uint32_t ch = fc + static_cast<uint32_t>(c);
      set_leaf(ch);
      coef(ch)[0] = a[c];
      finalize(ch, NodeAcc{0, mn[c], mx[c], -1}, bc);
      res.mn = std::min(res.mn, mn[c]);
      res.mx = std::max(res.mx, mx[c]);
    }
    return res;
  }

  void fast8_voxel(uint32_t fc, const NodeBox& box, NodeAcc* e2c) {
    const uint64_t sy = s_.stride[1], sz = s_.stride[2];
    const T* p0 = data_ + offset_of(box);
    const double sh = s_.shift;
    const bool mean = s_.nc == 1;
    const bool grid = s_.ip == InnerProduct::grid_sum;
    for (int c = 0; c < 8; ++c) {
      const T* q = p0 + 2 * (c & 1) + ((c >> 1) & 1) * 2 * sy + ((c >> 2) & 1) * 2 * sz;
      double v[8];
      v[0] = static_cast<double>(q[0]) - sh;
      v[1] = static_cast<double>(q[1]) - sh;
      v[2] = static_cast<double>(q[sy]) - sh;
      v[3] = static_cast<double>(q[sy + 1]) - sh;
      v[4] = static_cast<double>(q[sz]) - sh;
      v[5] = static_cast<double>(q[sz + 1]) - sh;
      v[6] = static_cast<double>(q[sz + sy]) - sh;
      v[7] = static_cast<double>(q[sz + sy + 1]) - sh;
      const uint32_t ch = fc + static_cast<uint32_t>(c);
      set_leaf(ch);
      double* a = coef(ch);
      NodeAcc& r = e2c[c];
      if (mean) {
        const double m = (((v[0] + v[1]) + (v[2] + v[3])) + ((v[4] + v[5]) + (v[6] + v[7]))) * 0.125;
        double e2 = 0;
        for (int i = 0; i < 8; ++i) e2 += (v[i] - m) * (v[i] - m);
        a[0] = m;
        r.e2 = e2;
        r.lq = -1;
        if (s_.minmax) {
          const T m01 = std::min(q[0], q[1]), m23 = std::min(q[sy], q[sy + 1]);
          const T m45 = std::min(q[sz], q[sz + 1]), m67 = std::min(q[sz + sy], q[sz + sy + 1]);
          const T x01 = std::max(q[0], q[1]), x23 = std::max(q[sy], q[sy + 1]);
          const T x45 = std::max(q[sz], q[sz + 1]), x67 = std::max(q[sz + sy], q[sz + sy + 1]);
          r.mn = static_cast<double>(std::min(std::min(m01, m23), std::min(m45, m67)));
          r.mx = static_cast<double>(std::max(std::max(x01, x23), std::max(x45, x67)));
        } else if (s_.lq) {
          double res[8];
          for (int i = 0; i < 8; ++i) res[i] = v[i] - m;
          r.lq = lq_of(s_, res, 8);
        }
        continue;
      }
      double g[8];
      for (int i = 0; i < 8; ++i) g[i] = v[i];
      for (int bit = 1; bit < 8; bit <<= 1)
        for (int n = 0; n < 8; ++n) {
          if (n & bit) continue;
          const double u = v[n], w = v[n | bit];
          v[n] = u + w;
          v[n | bit] = 0.5 * (w - u);
        }
      double e2 = 0;
      for (int i = 0; i < 8; ++i) a[i] = v[i] * inv_b2_[i];
      if (!grid)
        for (int i = 1; i < 8; ++i) e2 += v[i] * v[i] * int_wt2_[i];
      r.e2 = e2;
      r.lq = -1;
      if (s_.lq) {
        // The model at the 8 voxel centres (x_j = -1/2, +1/2), then the residuals.
        double f[8];
        for (int i = 0; i < 8; ++i) f[i] = a[i];
        for (int bit = 1; bit < 8; bit <<= 1)
          for (int n = 0; n < 8; ++n) {
            if (n & bit) continue;
            const double u = f[n], w = 0.5 * f[n | bit];
            f[n] = u - w;
            f[n | bit] = u + w;
          }
        for (int i = 0; i < 8; ++i) f[i] = g[i] - f[i];
        r.lq = lq_of(s_, f, 8);
      }
    }
  }

  // e^2 here is r^T (M x M x M) r with r = g - f at the 27 samples (f is trilinear, so it is
  // its own cell-wise interpolant) and M the 1-D mass matrix of hat functions on two unit
  // cells, [[1/3, 1/6, 0], [1/6, 2/3, 1/6], [0, 1/6, 1/3]]. With M = C C^T (Cholesky) this is
  // ||(C^T x C^T x C^T) r||^2: a sum of squares again, and half the work of cell-by-cell.
  void fast8_cell(uint32_t fc, const NodeBox& box, NodeAcc* e2c) {
    const uint64_t sy = s_.stride[1], sz = s_.stride[2];
    const T* p0 = data_ + offset_of(box);
    const double sh = s_.shift;
    constexpr double third = 1.0 / 3.0;
    // C^T = [[c11, c21, 0], [0, c22, c32], [0, 0, c33]]: sqrt(1/3), sqrt(1/12), sqrt(7/12),
    // sqrt(1/21), sqrt(2/7).
    constexpr double c11 = 0.57735026918962576, c21 = 0.28867513459481288, c22 = 0.76376261582597333,
                     c32 = 0.21821789023599238, c33 = 0.53452248382484876;
    for (int c = 0; c < 8; ++c) {
      const int bx = c & 1, by = (c >> 1) & 1, bz = (c >> 2) & 1;
      const T* q = p0 + 2 * bx + static_cast<uint64_t>(2 * by) * sy + static_cast<uint64_t>(2 * bz) * sz;
      double v[27];
      for (int z = 0; z < 3; ++z)
        for (int y = 0; y < 3; ++y) {
          const T* r = q + static_cast<uint64_t>(y) * sy + static_cast<uint64_t>(z) * sz;
          double* o = v + 3 * y + 9 * z;
          o[0] = static_cast<double>(r[0]) - sh;
          o[1] = static_cast<double>(r[1]) - sh;
          o[2] = static_cast<double>(r[2]) - sh;
        }
      // A: weights (1/2, 1, 1/2) and (-1/3, 0, 1/3) along x, then y, then z.
      double X0[9], X1[9];
      for (int r = 0; r < 9; ++r) {
        X0[r] = 0.5 * v[3 * r] + v[3 * r + 1] + 0.5 * v[3 * r + 2];
        X1[r] = (v[3 * r + 2] - v[3 * r]) * third;
      }
      double Y[2][2][3];  // [xo][yo][z]
      for (int z = 0; z < 3; ++z) {
        const double* s0 = X0 + 3 * z;
        const double* s1 = X1 + 3 * z;
        Y[0][0][z] = 0.5 * s0[0] + s0[1] + 0.5 * s0[2];
        Y[0][1][z] = (s0[2] - s0[0]) * third;
        Y[1][0][z] = 0.5 * s1[0] + s1[1] + 0.5 * s1[2];
        Y[1][1][z] = (s1[2] - s1[0]) * third;
      }
      const uint32_t ch = fc + static_cast<uint32_t>(c);
      set_leaf(ch);
      double* a = coef(ch);
      for (int xo = 0; xo < 2; ++xo)
        for (int yo = 0; yo < 2; ++yo) {
          const double* s = Y[xo][yo];
          a[xo + 2 * yo] = (0.5 * s[0] + s[1] + 0.5 * s[2]) * inv_b2_[xo + 2 * yo];
          a[xo + 2 * yo + 4] = (s[2] - s[0]) * third * inv_b2_[xo + 2 * yo + 4];
        }
      // Residuals at x, y, z in {-1, 0, 1}: fold z, then y, then x.
      double cz[4][3], dy[2][3][3];
      for (int j = 0; j < 4; ++j) {
        cz[j][0] = a[j] - a[j + 4];
        cz[j][1] = a[j];
        cz[j][2] = a[j] + a[j + 4];
      }
      for (int b = 0; b < 2; ++b)
        for (int z = 0; z < 3; ++z) {
          dy[b][0][z] = cz[b][z] - cz[b + 2][z];
          dy[b][1][z] = cz[b][z];
          dy[b][2][z] = cz[b][z] + cz[b + 2][z];
        }
      for (int z = 0; z < 3; ++z)
        for (int y = 0; y < 3; ++y) {
          double* o = v + 3 * y + 9 * z;
          const double f0 = dy[0][y][z], f1 = dy[1][y][z];
          o[0] -= f0 - f1;
          o[1] -= f0;
          o[2] -= f0 + f1;
        }
      e2c[c].lq = s_.lq ? lq_of(s_, v, 27) : -1.0;
      auto chol = [&](double* o, int stride) {
        const double r0 = o[0], r1 = o[stride], r2 = o[2 * stride];
        o[0] = c11 * r0 + c21 * r1;
        o[stride] = c22 * r1 + c32 * r2;
        o[2 * stride] = c33 * r2;
      };
      for (int r = 0; r < 9; ++r) chol(v + 3 * r, 1);
      for (int z = 0; z < 3; ++z)
        for (int x = 0; x < 3; ++x) chol(v + 9 * z + x, 3);
      for (int b = 0; b < 9; ++b) chol(v + b, 9);
      double e2 = 0;
      for (int i = 0; i < 27; ++i) e2 += v[i] * v[i];
      e2c[c].e2 = e2;
    }
  }

  const Setup& s_;
  const T* data_;
  TreeNode* nodes_;
  double* coef_;
  uint64_t next_[kMaxLevels] = {};
  std::vector<double> child_norms_, gather_, tmp0_, tmp1_;
  double inv_b2_[8] = {}, int_wt2_[8] = {};
  bool overflow_ = false;
  bool lq_overflow_ = false;
};

// ---- per-node passes over the samples: Lq errors and importance ----------------------

// max |g - (P + Q x)| over a row of n samples, x = x0, x0 + 1, ... (exact per sample: no
// incremental drift; x0 is a half-integer, so x0 + i is exact).
template <class T>
inline double row_maxabs(const T* r, uint32_t n, double P, double Q, double x0) noexcept {
  uint32_t i = 0;
  double m = 0;
#if defined(__SSE2__)
  if (n >= 4) {
    const __m128d vP = _mm_set1_pd(P), vQ = _mm_set1_pd(Q), four = _mm_set1_pd(4.0);
    const __m128d absmask = _mm_castsi128_pd(_mm_set1_epi64x(0x7fffffffffffffffLL));
    __m128d x01 = _mm_set_pd(x0 + 1, x0), x23 = _mm_set_pd(x0 + 3, x0 + 2);
    __m128d m0 = _mm_setzero_pd(), m1 = _mm_setzero_pd();
    for (; i + 4 <= n; i += 4) {
      __m128d g0, g1;
      if constexpr (std::is_same_v<T, float>) {
        const __m128 f = _mm_loadu_ps(r + i);
        g0 = _mm_cvtps_pd(f);
        g1 = _mm_cvtps_pd(_mm_movehl_ps(f, f));
      } else if constexpr (std::is_same_v<T, double>) {
        g0 = _mm_loadu_pd(r + i);
        g1 = _mm_loadu_pd(r + i + 2);
      } else if constexpr (std::is_same_v<T, uint8_t>) {
        uint32_t w;
        std::memcpy(&w, r + i, 4);
        const __m128i z = _mm_setzero_si128();
        const __m128i w32 = _mm_unpacklo_epi16(_mm_unpacklo_epi8(_mm_cvtsi32_si128(static_cast<int>(w)), z), z);
        g0 = _mm_cvtepi32_pd(w32);
        g1 = _mm_cvtepi32_pd(_mm_shuffle_epi32(w32, _MM_SHUFFLE(3, 2, 3, 2)));
      } else {
        g0 = _mm_set_pd(static_cast<double>(r[i + 1]), static_cast<double>(r[i]));
        g1 = _mm_set_pd(static_cast<double>(r[i + 3]), static_cast<double>(r[i + 2]));
      }
      const __m128d d0 = _mm_sub_pd(g0, _mm_add_pd(vP, _mm_mul_pd(vQ, x01)));
      const __m128d d1 = _mm_sub_pd(g1, _mm_add_pd(vP, _mm_mul_pd(vQ, x23)));
      m0 = _mm_max_pd(m0, _mm_and_pd(d0, absmask));
      m1 = _mm_max_pd(m1, _mm_and_pd(d1, absmask));
      x01 = _mm_add_pd(x01, four);
      x23 = _mm_add_pd(x23, four);
    }
    m0 = _mm_max_pd(m0, m1);
    m = std::max(_mm_cvtsd_f64(m0), _mm_cvtsd_f64(_mm_unpackhi_pd(m0, m0)));
  }
#endif
  for (; i < n; ++i) {
    const double d = std::fabs(static_cast<double>(r[i]) - (P + Q * (x0 + static_cast<double>(i))));
    m = d > m ? d : m;
  }
  return m;
}

// Sum of (|r_i - model_i| / m)^q over a row: by = 1 / m, multiplied (Divide false), or by = m
// itself where its reciprocal is not finite (m subnormal), divided.
template <bool Divide, class T>
inline double row_powsum(const Setup& s, const T* r, uint32_t n, double P, double Q, double x0,
                         double by) noexcept {
  double sum = 0;
  for (uint32_t i = 0; i < n; ++i) {
    const double d = std::fabs(static_cast<double>(r[i]) - (P + Q * (x0 + static_cast<double>(i))));
    sum += pow_q(s, Divide ? d / by : d * by);
  }
  return sum;
}

// Lq nodal errors of every node not already set by the builder: (mean over the node's
// samples of |g - f|^q)^(1/q), q = inf: max |g - f| (§4.3). Scaled by the maximum so
// |g - f|^q cannot overflow. Preorder, so a node's samples are still in cache for its
// children. K = 3: the height-1 children of full 4x4x4 height-2 nodes were done by the
// builder's kernels (same condition as there).
template <class T, int K>
class LqPass {
 public:
  LqPass(const Setup& s, const BonGeometry& geo, const T* data, TreeNode* nodes, const double* coef)
      : s_(s), geo_(geo), data_(data), nodes_(nodes), coef_(coef) {}

  bool run() {
    visit(0, geo_.root_box(), false);
    return !bad_;
  }

  // Subtree-parallel pass: the work in preorder (each node's error depends on it alone). A
  // node above depth `stop` (of height >= 3) is one task of its own; a node at `stop` is the
  // task of its whole subtree (its parent is not a fast node).
  struct Task {
    uint32_t idx;
    NodeBox box;
    bool subtree;
  };
  void list_tasks(uint32_t idx, const NodeBox& box, int depth, int stop, std::vector<Task>& out) const {
    out.push_back({idx, box, depth == stop});
    if (depth == stop) return;
    const TreeNode& n = nodes_[idx];
    const int nch = BonGeometry::child_count(n.branch);
    for (int c = 0; c < nch; ++c)
      list_tasks(n.first_child + static_cast<uint32_t>(c), geo_.child(box, n.height, n.branch, static_cast<unsigned>(c)),
                 depth + 1, stop, out);
  }
  void run_task(const Task& t) {
    if (t.subtree) visit(t.idx, t.box, false);
    else own(t.idx, t.box);
  }
  bool ok() const noexcept { return !bad_; }

 private:
  int rank() const noexcept { return K > 0 ? K : s_.k; }

  void own(uint32_t idx, const NodeBox& box) {
    TreeNode& n = nodes_[idx];
    const double e = node_lq(coef_ + static_cast<std::size_t>(idx) * static_cast<std::size_t>(s_.nc), box);
    if (!(e <= static_cast<double>(FLT_MAX))) {
      bad_ = true;
      n.error = FLT_MAX;
    } else {
      n.error = static_cast<float>(e);
    }
  }

  void visit(uint32_t idx, const NodeBox& box, bool done) {
    TreeNode& n = nodes_[idx];
    if (!done) own(idx, box);
    if (n.height <= 1) return;
    const bool fast = K == 3 && n.height == 2 && box.hi[0] - box.lo[0] == 4 && box.hi[1] - box.lo[1] == 4 &&
                      box.hi[2] - box.lo[2] == 4;
    const int nch = BonGeometry::child_count(n.branch);
    for (int c = 0; c < nch; ++c)
      visit(n.first_child + static_cast<uint32_t>(c), geo_.child(box, n.height, n.branch, static_cast<unsigned>(c)),
            fast);
  }

  // Calls fn(row pointer at x = lo_0, P, Q) for every x-row of the node: f = P + Q x_0.
  template <class F>
  void rows(const double* a, const uint32_t* lo, const uint32_t* hi, const double* x0, F&& fn) const {
    const int k = rank();
    const int nc = s_.nc;
    if constexpr (K == 3) {
      for (uint32_t z = lo[2]; z <= hi[2]; ++z) {
        const double zv = x0[2] + static_cast<double>(z - lo[2]);
        double u0 = a[0], u1 = 0, u2 = 0, u3 = 0;
        if (nc > 1) {
          u0 = a[0] + zv * a[4];
          u1 = a[1] + zv * a[5];
          u2 = a[2] + zv * a[6];
          u3 = a[3] + zv * a[7];
        }
        for (uint32_t y = lo[1]; y <= hi[1]; ++y) {
          const double yv = x0[1] + static_cast<double>(y - lo[1]);
          const T* row = data_ + uint64_t{z} * s_.stride[2] + uint64_t{y} * s_.stride[1] + lo[0];
          fn(row, u0 + yv * u2, u1 + yv * u3);
        }
      }
    } else {
      uint32_t p[kMaxDims];
      for (int j = 0; j < k; ++j) p[j] = lo[j];
      double t[256];
      while (true) {
        for (int i = 0; i < nc; ++i) t[i] = a[i];
        for (int j = k - 1; j >= 1 && nc > 1; --j) {
          const int n = 1 << j;
          const double xj = x0[j] + static_cast<double>(p[j] - lo[j]);
          for (int i = 0; i < n; ++i) t[i] += xj * t[i + n];
        }
        uint64_t off = lo[0];
        for (int j = 1; j < k; ++j) off += uint64_t{p[j]} * s_.stride[j];
        fn(data_ + off, t[0], nc > 1 ? t[1] : 0.0);
        int j = 1;
        for (; j < k; ++j) {
          if (++p[j] <= hi[j]) break;
          p[j] = lo[j];
        }
        if (j >= k) break;
      }
    }
  }

  double node_lq(const double* a, const NodeBox& box) const {
    const int k = rank();
    uint32_t lo[kMaxDims] = {}, hi[kMaxDims] = {};
    double x0[kMaxDims] = {};  // node-centred coordinate of sample lo_j (flat axes: 0)
    const double posoff = s_.conv == Convention::voxel ? 0.5 : 0.0;
    uint64_t count = 1;
    for (int j = 0; j < k; ++j) {
      lo[j] = geo_.sample_lo(box, j);
      hi[j] = geo_.sample_hi_inclusive(box, j);
      x0[j] = s_.flat[j] ? 0.0
                         : static_cast<double>(lo[j]) + posoff -
                               0.5 * (static_cast<double>(box.lo[j]) + static_cast<double>(box.hi[j]));
      count *= uint64_t{hi[j]} - lo[j] + 1;
    }
    const uint32_t n0 = hi[0] - lo[0] + 1;
    const double xs = x0[0];
    double maxabs = 0;
    rows(a, lo, hi, x0, [&](const T* row, double P, double Q) {
      maxabs = std::max(maxabs, row_maxabs<T>(row, n0, P, Q, xs));
    });
    if (s_.q_inf || maxabs == 0) return maxabs;
    const double inv = 1.0 / maxabs;
    double sum = 0;
    if (std::isfinite(inv))
      rows(a, lo, hi, x0, [&](const T* row, double P, double Q) { sum += row_powsum<false, T>(s_, row, n0, P, Q, xs, inv); });
    else
      rows(a, lo, hi, x0, [&](const T* row, double P, double Q) { sum += row_powsum<true, T>(s_, row, n0, P, Q, xs, maxabs); });
    return maxabs * std::pow(sum / static_cast<double>(count), 1.0 / s_.q);
  }

  const Setup& s_;
  const BonGeometry& geo_;
  const T* data_;
  TreeNode* nodes_;
  const double* coef_;
  bool bad_ = false;
};

template <class T>
uint8_t leaf_importance(const Setup& s, const BonGeometry& geo, const T* data, const NodeBox& box,
                        const ImportanceFunction& f, const uint8_t* lut) {
  const int k = s.k;
  uint32_t lo[kMaxDims], hi[kMaxDims], p[kMaxDims];
  for (int j = 0; j < k; ++j) {
    lo[j] = geo.sample_lo(box, j);
    hi[j] = geo.sample_hi_inclusive(box, j);
    p[j] = lo[j];
  }
  uint8_t best = 0;
  double best_f = -1;
  while (true) {
    uint64_t off = 0;
    for (int j = 0; j < k; ++j) off += uint64_t{p[j]} * s.stride[j];
    if (lut) {
      best = std::max(best, lut[static_cast<uint8_t>(data[off])]);
    } else {
      best_f = std::max(best_f, f(static_cast<double>(data[off])));
    }
    int j = 0;
    for (; j < k; ++j) {
      if (++p[j] <= hi[j]) break;
      p[j] = lo[j];
    }
    if (j >= k) break;
  }
  return lut ? best : ImportanceFunction::to_byte(best_f);
}

// The tree built by disjoint subtrees side by side (TreeOptions::threads), then the levels
// above them on the calling thread. Same arithmetic per node as Builder::run, so the same tree.
// The subtrees are the nodes of the shallowest depth D holding at least 8 per thread: in
// level order, the nodes of one depth in D's subtree r come after those of subtrees 0..r-1,
// and their number is geometry alone (prod_j ceil(width_j / 2^h)). Returns false, having
// written nothing, when the tree is too small to be worth it (the caller builds it whole).
template <class T, int K>
bool build_parallel(const Setup& s, const T* data, TreeNode* nodes, double* coef, const uint64_t* level_start,
                    uint64_t total, int H, unsigned threads, double& root_e2, bool& overflow, bool& lq_bad) {
  const int D = detail::split_depth(s.units, s.k, H, total, threads);
  if (D < 0) return false;
  auto level_size = [&](int d) { return (d + 1 < H ? level_start[d + 1] : total) - level_start[d]; };
  Builder<T, K> top(s, data, nodes, coef, level_start, H);
  const int k = s.k;
  // Boxes of depths 0..D in level order.
  std::vector<std::vector<NodeBox>> boxes(static_cast<std::size_t>(D) + 1);
  NodeBox root;
  for (int j = 0; j < k; ++j) root.hi[j] = s.units[j];
  boxes[0].push_back(root);
  for (int d = 0; d < D; ++d) {
    const int h = H - d;
    for (const NodeBox& b : boxes[std::size_t(d)]) {
      const uint8_t br = top.branch(b, h);
      const unsigned nch = 1u << bit_count(br);
      for (unsigned c = 0; c < nch; ++c) boxes[std::size_t(d) + 1].push_back(top.child(b, h, br, c));
    }
  }
  const std::vector<NodeBox>& sub = boxes[std::size_t(D)];
  if (sub.size() != level_size(D)) return false;
  // starts[r * H + d]: the first index subtree r uses at depth d > D.
  const std::size_t nsub = sub.size();
  std::vector<uint64_t> starts(nsub * static_cast<std::size_t>(H));
  std::vector<uint64_t> next(level_start, level_start + H);
  for (std::size_t r = 0; r < nsub; ++r) {
    for (int d = D + 1; d < H; ++d) {
      starts[r * std::size_t(H) + std::size_t(d)] = next[std::size_t(d)];
      uint64_t n = 1;
      for (int j = 0; j < k; ++j) n *= detail::cells_at_height(sub[r].lo[j], sub[r].hi[j], s.pad[j], H - d);
      next[std::size_t(d)] += n;
    }
  }
  for (int d = D + 1; d < H; ++d)
    if (next[std::size_t(d)] != level_start[d] + level_size(d)) return false;
  std::vector<NodeAcc> acc(nsub);
  const unsigned nthreads = static_cast<unsigned>(std::min<std::size_t>(threads, nsub));
  std::vector<char> ovf(nthreads, 0), lqb(nthreads, 0);
  std::atomic<std::size_t> taken{0};
  detail::run_on_threads(nthreads, [&](unsigned t) {
    Builder<T, K> b(s, data, nodes, coef, level_start, H);
    for (std::size_t r; (r = taken.fetch_add(1)) < nsub;)
      acc[r] = b.run_subtree(static_cast<uint32_t>(level_start[D] + r), sub[r], H - D, D,
                             starts.data() + r * std::size_t(H), H);
    ovf[t] = b.error_overflow();
    lqb[t] = b.lq_overflow();
  });
  // Depths D-1 .. 0, each node from its children's accumulators.
  for (int d = D - 1; d >= 0; --d) {
    const int h = H - d;
    std::vector<NodeAcc> up(boxes[std::size_t(d)].size());
    uint64_t fc = level_start[d + 1];
    for (std::size_t r = 0; r < up.size(); ++r) {
      const NodeBox& b = boxes[std::size_t(d)][r];
      const uint64_t nch = uint64_t{1} << bit_count(top.branch(b, h));
      up[r] = top.run_top(static_cast<uint32_t>(level_start[d] + r), b, h, static_cast<uint32_t>(fc),
                          acc.data() + (fc - level_start[d + 1]));
      fc += nch;
    }
    acc = std::move(up);
  }
  root_e2 = acc[0].e2;
  overflow = top.error_overflow();
  lq_bad = top.lq_overflow();
  for (unsigned t = 0; t < nthreads; ++t) {
    overflow = overflow || ovf[t];
    lq_bad = lq_bad || lqb[t];
  }
  return true;
}

// The Lq errors from the samples (LqPass), by subtrees side by side as in build_parallel.
template <class T, int K>
bool lq_pass(const Setup& s, const BonGeometry& geo, const T* data, TreeNode* nodes, const double* coef,
             uint64_t total, int H, unsigned threads) {
  const int D = detail::split_depth(s.units, s.k, H, total, threads);
  if (D < 0) return LqPass<T, K>(s, geo, data, nodes, coef).run();
  // Every node above D costs a pass over its samples, the root one over all of them: those are
  // tasks too, taken first (preorder puts the root first), so no thread waits on them alone.
  std::vector<typename LqPass<T, K>::Task> tasks;
  LqPass<T, K>(s, geo, data, nodes, coef).list_tasks(0, geo.root_box(), 0, D, tasks);
  const unsigned n = static_cast<unsigned>(std::min<std::size_t>(threads, tasks.size()));
  std::vector<char> ok(n, 1);
  std::atomic<std::size_t> taken{0};
  detail::run_on_threads(n, [&](unsigned t) {
    LqPass<T, K> p(s, geo, data, nodes, coef);
    for (std::size_t r; (r = taken.fetch_add(1)) < tasks.size();) p.run_task(tasks[r]);
    ok[t] = p.ok();
  });
  bool all = true;
  for (char o : ok) all = all && o;
  return all;
}

template <class T, int K>
void build_tree(const Setup& s, const T* data, TreeNode* nodes, double* coef, const uint64_t* level_start,
                uint64_t total, int H, unsigned threads, double& root_e2, bool& overflow, bool& lq_bad) {
  if (build_parallel<T, K>(s, data, nodes, coef, level_start, total, H, threads, root_e2, overflow, lq_bad)) return;
  Builder<T, K> b(s, data, nodes, coef, level_start, H);
  root_e2 = b.run(H);
  overflow = b.error_overflow();
  lq_bad = b.lq_overflow();
}

// The builder and the sample passes for one sample type.
template <class T>
Status run_typed(BonTree& t, const Volume& v, const TreeOptions& opt, const Setup& s,
                 const uint64_t* level_start, int levels) {
  TreeBuilder::NodeVec& nodes = TreeBuilder::nodes(t);
  TreeBuilder::CoefVec& coef = TreeBuilder::coefs(t);
  const T* data = v.as<T>();
  double root_e2;
  bool overflow, lq_bad;
  const unsigned threads = detail::worker_threads(opt.threads);
  if (s.k == 3)
    build_tree<T, 3>(s, data, nodes.data(), coef.data(), level_start, nodes.size(), levels, threads, root_e2,
                     overflow, lq_bad);
  else
    build_tree<T, 0>(s, data, nodes.data(), coef.data(), level_start, nodes.size(), levels, threads, root_e2,
                     overflow, lq_bad);
  bool finite = std::isfinite(root_e2);
  for (int i = 0; i < s.nc; ++i) finite = finite && std::isfinite(coef[static_cast<std::size_t>(i)]);
  if (!finite || overflow) {
    Status st = check_finite(v);
    if (!st.is_ok()) return st;
    return {Error::unsupported,
            "a coefficient or nodal error overflows (float32 coefficients and errors: sample "
            "magnitudes near 1e38; double sums: near 1e150); rescale the volume"};
  }
  const BonGeometry& geo = t.geometry();
  if (s.lq && !s.minmax) {
    const bool ok = s.k == 3 ? lq_pass<T, 3>(s, geo, data, nodes.data(), coef.data(), nodes.size(), levels, threads)
                             : lq_pass<T, 0>(s, geo, data, nodes.data(), coef.data(), nodes.size(), levels, threads);
    lq_bad = lq_bad || !ok;
  }
  if (lq_bad)
    return {Error::unsupported, "a nodal error is not finite or exceeds the float32 range it is stored in "
                                "(samples spanning more than about 3.4e38, or k-linear models of samples near "
                                "double's least, 1e-300); rescale the volume"};
  if (opt.importance && !opt.importance->empty()) {
    const ImportanceFunction& f = *opt.importance;
    uint8_t table[256];
    const uint8_t* lut = nullptr;
    if constexpr (sizeof(T) == 1) {
      for (int b = 0; b < 256; ++b)
        table[b] = ImportanceFunction::to_byte(f(static_cast<double>(static_cast<T>(static_cast<uint8_t>(b)))));
      lut = table;
    }
    t.walk([&](std::size_t i, const NodeBox& box, int) {
      if (nodes[i].height > 1) return true;
      nodes[i].importance = leaf_importance<T>(s, geo, data, box, f, lut);
      return false;
    });
    // Children follow their parent in level order: a reverse sweep sees them final.
    for (std::size_t i = nodes.size(); i-- > 0;) {
      TreeNode& n = nodes[i];
      if (n.height <= 1) continue;
      uint8_t m = 0;
      const int nch = BonGeometry::child_count(n.branch);
      for (int c = 0; c < nch; ++c) m = std::max(m, nodes[n.first_child + static_cast<std::size_t>(c)].importance);
      n.importance = m;
    }
  }
  return Status::ok();
}

// Large node and coefficient arrays are touched once, everywhere: ask for transparent huge
// pages before the first touch (4 KiB page faults cost more than the build on some systems).
template <class V>
void reserve_huge(V& vec, std::size_t n) {
  vec.reserve(n);
  detail::advise_huge_pages(vec.data(), n * sizeof(typename V::value_type));
}

// Per-volume reference: the mean of up to 4096 evenly strided samples (running mean: no
// overflow). Any value near the data does; it only conditions the arithmetic. For integer
// samples, the integer nearest it: every sample minus it is then an exact integer, so a node
// of equal samples has exactly their value as its mean and error 0 (a fractional reference
// left them an ulp off, 3.6e-15 for 21, and threshold 0 drew such a node as its samples).
double reference_value(const Volume& v) {
  const uint64_t n = v.sample_count();
  const uint64_t m = std::min<uint64_t>(n, 4096);
  double mean = 0;
  for (uint64_t i = 0; i < m; ++i) {
    const double x = v.get(i * n / m);
    mean += (x - mean) / static_cast<double>(i + 1);
  }
  return is_float(v.type()) ? mean : std::nearbyint(mean);
}

}  // namespace

namespace {
Result<BonTree> build_impl(const Volume& v, const TreeOptions& opt, std::vector<double>* e2_out);
}

Result<BonTree> TreeBuilder::build(const Volume& v, const TreeOptions& opt) {
  return build_impl(v, opt, nullptr);
}

Result<std::vector<double>> TreeBuilder::squared_errors(const Volume& v, const TreeOptions& opt) {
  std::vector<double> e2;
  Result<BonTree> t = build_impl(v, opt, &e2);
  if (!t) return t.status();
  return e2;
}

namespace {
Result<BonTree> build_impl(const Volume& v, const TreeOptions& opt, std::vector<double>* e2_out) {
  const int k = v.rank();
  if (k < 1 || k > kMaxDims || v.sample_count() == 0)
    return {Error::invalid_argument, "BonTree::build needs a volume of rank 1..8 with samples"};
  if (opt.model != Model::voxel_mean && opt.model != Model::voxel_linear && opt.model != Model::cell_linear)
    return {Error::invalid_argument, "unknown model"};
  if (opt.inner_product != InnerProduct::grid_sum && opt.inner_product != InnerProduct::integral)
    return {Error::invalid_argument, "unknown inner product"};
  if (!(opt.norm_q >= 1.0))
    return {Error::invalid_argument, "norm_q must be >= 1 or infinity, got " + std::to_string(opt.norm_q)};
  const Convention conv = model_convention(opt.model);
  Result<BonGeometry> geo = BonGeometry::create(v.dims(), conv, opt.root_height,
                                                std::span<const uint32_t>(opt.pads.data(), v.dims().size()));
  if (!geo) return geo.status();

  BonTree t;
  TreeBuilder::init(t, geo.value(), opt);

  Setup s;
  s.k = k;
  s.conv = conv;
  s.ip = t.inner_product();
  s.model = opt.model;
  s.nc = t.coefficients_per_node();
  s.q = opt.norm_q;
  s.lq = opt.norm_q != 2.0;
  s.q_inf = std::isinf(opt.norm_q);
  s.minmax = s.lq && s.q_inf && opt.model == Model::voxel_mean;
  s.q_int = !s.q_inf && opt.norm_q == std::floor(opt.norm_q) && opt.norm_q <= 64 ? static_cast<int>(opt.norm_q) : 0;
  uint64_t stride = 1;
  for (int j = 0; j < k; ++j) {
    s.units[j] = t.geometry().units()[j];
    s.pad[j] = t.geometry().pads()[j];
    s.flat[j] = conv == Convention::cell && v.dim(j) == 1;
    s.stride[j] = stride;
    stride *= v.dim(j);
  }

  // Level sizes: depth d holds prod_j (lattice cells of height h = root_height - d meeting
  // [0, units_j)) nodes: ceil(units_j / 2^h) when pad is 0.
  const int H = t.geometry().root_height();
  uint64_t level_start[kMaxLevels] = {};
  uint64_t total = 0;
  for (int d = 0; d < H; ++d) {
    const int h = H - d;
    uint64_t cnt = 1;
    for (int j = 0; j < k; ++j) {
      cnt *= detail::cells_at_height(0, s.units[j], s.pad[j], h);
      if (cnt > UINT32_MAX) break;
    }
    level_start[d] = total;
    total += cnt;
    if (total > UINT32_MAX)
      return {Error::limit_exceeded, "the tree would have more than 2^32 - 1 nodes"};
  }
  try {
    const std::size_t ncoef = total * static_cast<uint64_t>(t.coefficients_per_node());
    reserve_huge(TreeBuilder::nodes(t), total);
    reserve_huge(TreeBuilder::coefs(t), ncoef);
    TreeBuilder::nodes(t).resize(total);
    TreeBuilder::coefs(t).resize(ncoef);
    if (e2_out) {
      e2_out->assign(total, 0.0);
      s.e2_out = e2_out->data();
    }
  } catch (const std::bad_alloc&) {
    return {Error::limit_exceeded, "not enough memory for " + std::to_string(total) + " tree nodes"};
  }
  s.shift = reference_value(v);

  Status st;
  switch (v.type()) {
    case SampleType::u8: st = run_typed<uint8_t>(t, v, opt, s, level_start, H); break;
    case SampleType::i8: st = run_typed<int8_t>(t, v, opt, s, level_start, H); break;
    case SampleType::u16: st = run_typed<uint16_t>(t, v, opt, s, level_start, H); break;
    case SampleType::i16: st = run_typed<int16_t>(t, v, opt, s, level_start, H); break;
    case SampleType::u32: st = run_typed<uint32_t>(t, v, opt, s, level_start, H); break;
    case SampleType::i32: st = run_typed<int32_t>(t, v, opt, s, level_start, H); break;
    case SampleType::f32: st = run_typed<float>(t, v, opt, s, level_start, H); break;
    case SampleType::f64: st = run_typed<double>(t, v, opt, s, level_start, H); break;
    default: return {Error::invalid_argument, "unknown sample type"};
  }
  if (!st.is_ok()) return st;
  return t;
}
}  // namespace

}  // namespace mdt
