// Independent brute-force references for the BON tree tests, in long double.
//
// A node's least-squares fit is found by assembling the FULL Gram matrix of the basis
// {prod_{j in i} x_j} (orthogonality is not assumed) and solving the normal equations by
// Gaussian elimination with partial pivoting. Inner products:
//   grid_sum: sums over the node's sample points;
//   integral: exact integration, by 2-point Gauss-Legendre quadrature per voxel / cell and
//             axis (exact for the degree <= 2-per-axis integrands g b_i and (g - f)^2) with g
//             piecewise constant (voxel) or the cell-wise k-linear interpolant (cell); the
//             Gram matrix from exact monomial integrals over the box.
// e^2 is then integrated / summed directly as ||g - f||^2 (no <g,g> - sum formula). Samples
// are taken relative to the node's first sample, exactly, so large offsets cost nothing.
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "mdt/tree.hpp"
#include "mdt/volume.hpp"

namespace tree_ref {

using LD = long double;

struct Fit {
  std::vector<LD> a;  // scaled coefficients, a_0 including the offset
  LD e2 = 0;          // ||g - f||^2 in the inner product
  LD norm1 = 0;       // <1,1>
  LD rms() const { return norm1 > 0 ? std::sqrt(e2 / norm1) : 0; }
};

inline LD sample_at(const mdt::Volume& v, const std::vector<uint64_t>& p) {
  return static_cast<LD>(v.get(v.index(p)));
}

struct Point {
  LD x[mdt::kMaxDims];
  LD w;
  LD g;
};

inline LD basis(const LD* x, int i, int k) {
  LD b = 1;
  for (int j = 0; j < k; ++j)
    if ((i >> j) & 1) b *= x[j];
  return b;
}

inline bool is_flat(const mdt::Volume& v, mdt::Convention c, int j) {
  return c == mdt::Convention::cell && v.dim(j) == 1;
}

// Solves G a = r for the basis functions with G_ii != 0 (the others vanish on the node).
inline std::vector<LD> solve(std::vector<LD> G, std::vector<LD> r, int n) {
  std::vector<int> act;
  for (int i = 0; i < n; ++i)
    if (G[static_cast<std::size_t>(i * n + i)] != 0) act.push_back(i);
  const int m = static_cast<int>(act.size());
  std::vector<LD> M(static_cast<std::size_t>(m * (m + 1)));
  auto at = [&](int i, int j) -> LD& { return M[static_cast<std::size_t>(i * (m + 1) + j)]; };
  for (int i = 0; i < m; ++i) {
    for (int j = 0; j < m; ++j) at(i, j) = G[static_cast<std::size_t>(act[i] * n + act[j])];
    at(i, m) = r[static_cast<std::size_t>(act[i])];
  }
  for (int c = 0; c < m; ++c) {
    int piv = c;
    for (int i = c + 1; i < m; ++i)
      if (std::fabs(at(i, c)) > std::fabs(at(piv, c))) piv = i;
    for (int j = 0; j <= m; ++j) std::swap(at(c, j), at(piv, j));
    for (int i = 0; i < m; ++i) {
      if (i == c) continue;
      const LD f = at(i, c) / at(c, c);
      if (f == 0) continue;
      for (int j = c; j <= m; ++j) at(i, j) -= f * at(c, j);
    }
  }
  std::vector<LD> a(static_cast<std::size_t>(n), 0);
  for (int i = 0; i < m; ++i) a[static_cast<std::size_t>(act[i])] = at(i, m) / at(i, i);
  return a;
}

// Quadrature / sample points of a node with g relative to `ref`.
inline std::vector<Point> node_points(const mdt::Volume& v, mdt::Convention conv, mdt::InnerProduct ip,
                                      const mdt::NodeBox& box, LD ref) {
  const int k = v.rank();
  const LD gp = 0.5L / std::sqrt(3.0L);  // Gauss points of [-1/2, 1/2]
  LD centre[mdt::kMaxDims];
  uint64_t lo[mdt::kMaxDims], n[mdt::kMaxDims];
  for (int j = 0; j < k; ++j) {
    centre[j] = (static_cast<LD>(box.lo[j]) + static_cast<LD>(box.hi[j])) / 2;
    lo[j] = box.lo[j];
    n[j] = is_flat(v, conv, j) ? 1 : box.hi[j] - box.lo[j];  // voxels or cells
  }
  std::vector<Point> pts;
  std::vector<uint64_t> idx(static_cast<std::size_t>(k)), q(static_cast<std::size_t>(k));
  std::vector<uint64_t> c(static_cast<std::size_t>(k), 0);
  const bool quad = conv == mdt::Convention::cell || ip == mdt::InnerProduct::integral;
  while (true) {
    if (conv == mdt::Convention::voxel) {
      for (int j = 0; j < k; ++j) idx[static_cast<std::size_t>(j)] = lo[j] + c[static_cast<std::size_t>(j)];
      const LD g = sample_at(v, idx) - ref;
      const int nq = quad ? (1 << k) : 1;
      for (int t = 0; t < nq; ++t) {
        Point p;
        p.g = g;
        p.w = quad ? 1.0L / static_cast<LD>(nq) : 1.0L;
        for (int j = 0; j < k; ++j) {
          const LD off = quad ? ((t >> j) & 1 ? gp : -gp) : 0;
          p.x[j] = static_cast<LD>(lo[j] + c[static_cast<std::size_t>(j)]) + 0.5L + off - centre[j];
        }
        pts.push_back(p);
      }
    } else {
      // Cell c: Gauss points on non-flat axes, g interpolated from the 2^k' corners.
      for (int t = 0; t < (1 << k); ++t) {
        bool skip = false;
        for (int j = 0; j < k; ++j)
          if (((t >> j) & 1) && is_flat(v, conv, j)) skip = true;
        if (skip) continue;
        Point p;
        p.w = 1;
        LD tj[mdt::kMaxDims];
        for (int j = 0; j < k; ++j) {
          if (is_flat(v, conv, j)) {
            tj[j] = 0;
            p.x[j] = 0;
            continue;
          }
          tj[j] = (t >> j) & 1 ? gp : -gp;
          p.x[j] = static_cast<LD>(lo[j] + c[static_cast<std::size_t>(j)]) + 0.5L + tj[j] - centre[j];
          p.w *= 0.5L;
        }
        LD g = 0;
        for (int corner = 0; corner < (1 << k); ++corner) {
          LD wt = 1;
          bool ok = true;
          for (int j = 0; j < k; ++j) {
            const int b = (corner >> j) & 1;
            if (is_flat(v, conv, j)) {
              if (b) ok = false;
              q[static_cast<std::size_t>(j)] = 0;
              continue;
            }
            q[static_cast<std::size_t>(j)] = lo[j] + c[static_cast<std::size_t>(j)] + static_cast<uint64_t>(b);
            wt *= b ? (0.5L + tj[j]) : (0.5L - tj[j]);
          }
          if (!ok) continue;
          g += wt * (sample_at(v, q) - ref);
        }
        p.g = g;
        pts.push_back(p);
      }
    }
    int j = 0;
    for (; j < k; ++j) {
      if (++c[static_cast<std::size_t>(j)] < n[j]) break;
      c[static_cast<std::size_t>(j)] = 0;
    }
    if (j == k) break;
  }
  return pts;
}

inline Fit fit(const mdt::Volume& v, mdt::Model model, mdt::InnerProduct ip, const mdt::NodeBox& box) {
  const mdt::Convention conv = mdt::model_convention(model);
  if (conv == mdt::Convention::cell) ip = mdt::InnerProduct::integral;
  const int k = v.rank();
  const int nb = model == mdt::Model::voxel_mean ? 1 : 1 << k;
  std::vector<uint64_t> lo(static_cast<std::size_t>(k));
  for (int j = 0; j < k; ++j) lo[static_cast<std::size_t>(j)] = box.lo[j];
  const LD ref = sample_at(v, lo);
  const std::vector<Point> pts = node_points(v, conv, ip, box, ref);
  std::vector<LD> G(static_cast<std::size_t>(nb * nb), 0), r(static_cast<std::size_t>(nb), 0);
  Fit out;
  std::vector<LD> b(static_cast<std::size_t>(nb));
  const bool exact_gram = ip == mdt::InnerProduct::integral;
  for (const Point& p : pts) {
    for (int i = 0; i < nb; ++i) b[static_cast<std::size_t>(i)] = basis(p.x, i, k);
    for (int i = 0; i < nb; ++i) {
      r[static_cast<std::size_t>(i)] += p.w * p.g * b[static_cast<std::size_t>(i)];
      if (!exact_gram)
        for (int l = 0; l < nb; ++l)
          G[static_cast<std::size_t>(i * nb + l)] += p.w * b[static_cast<std::size_t>(i)] * b[static_cast<std::size_t>(l)];
    }
    out.norm1 += p.w;
  }
  if (exact_gram) {
    // integral over [-w/2, w/2] of x^e: w, 0, w^3/12 for e = 0, 1, 2; flat axes: 1, 0, 0.
    for (int i = 0; i < nb; ++i)
      for (int l = 0; l < nb; ++l) {
        LD g = 1;
        for (int j = 0; j < k; ++j) {
          const int e = ((i >> j) & 1) + ((l >> j) & 1);
          const LD w = static_cast<LD>(box.hi[j] - box.lo[j]);
          if (is_flat(v, conv, j))
            g *= e == 0 ? 1 : 0;
          else
            g *= e == 0 ? w : e == 1 ? 0 : w * w * w / 12;
        }
        G[static_cast<std::size_t>(i * nb + l)] = g;
      }
  }
  out.a = solve(G, r, nb);
  for (const Point& p : pts) {
    LD f = 0;
    for (int i = 0; i < nb; ++i) f += out.a[static_cast<std::size_t>(i)] * basis(p.x, i, k);
    out.e2 += p.w * (p.g - f) * (p.g - f);
  }
  out.a[0] += ref;
  return out;
}

// §4.3 sample formula with the given coefficients: (mean |g - f|^q)^(1/q), q = inf: max.
inline LD lq_error(const mdt::Volume& v, mdt::Model model, const mdt::NodeBox& box, const std::vector<LD>& a,
                   double q) {
  const mdt::Convention conv = mdt::model_convention(model);
  const int k = v.rank();
  const int nb = static_cast<int>(a.size());
  std::vector<uint64_t> lo(static_cast<std::size_t>(k)), hi(static_cast<std::size_t>(k)), p(static_cast<std::size_t>(k));
  for (int j = 0; j < k; ++j) {
    const std::size_t u = static_cast<std::size_t>(j);
    lo[u] = box.lo[j];
    hi[u] = conv == mdt::Convention::voxel ? box.hi[j] - 1 : (v.dim(j) == 1 ? 0 : box.hi[j]);
    p[u] = lo[u];
  }
  LD sum = 0, mx = 0;
  uint64_t count = 0;
  while (true) {
    LD x[mdt::kMaxDims];
    for (int j = 0; j < k; ++j) {
      const std::size_t u = static_cast<std::size_t>(j);
      const LD centre = (static_cast<LD>(box.lo[j]) + static_cast<LD>(box.hi[j])) / 2;
      x[j] = is_flat(v, conv, j) ? 0 : static_cast<LD>(p[u]) + (conv == mdt::Convention::voxel ? 0.5L : 0) - centre;
    }
    LD f = 0;
    for (int i = 0; i < nb; ++i) f += a[static_cast<std::size_t>(i)] * basis(x, i, k);
    const LD d = std::fabs(sample_at(v, p) - f);
    mx = std::max(mx, d);
    if (std::isfinite(q)) sum += std::pow(d, static_cast<LD>(q));
    ++count;
    int j = 0;
    for (; j < k; ++j) {
      const std::size_t u = static_cast<std::size_t>(j);
      if (++p[u] <= hi[u]) break;
      p[u] = lo[u];
    }
    if (j == k) break;
  }
  if (!std::isfinite(q)) return mx;
  return std::pow(sum / static_cast<LD>(count), 1.0L / static_cast<LD>(q));
}

// Every node's box, by an independent recursion over the BON rule of tree.hpp, in level order.
struct RefNode {
  mdt::NodeBox box;
  int height;
  uint8_t branch;
  uint32_t first_child;
};

inline std::vector<RefNode> reference_structure(const std::vector<uint64_t>& units, int root_height) {
  const int k = static_cast<int>(units.size());
  std::vector<RefNode> level, all;
  RefNode root{};
  for (int j = 0; j < k; ++j) root.box.hi[j] = static_cast<uint32_t>(units[static_cast<std::size_t>(j)]);
  root.height = root_height;
  level.push_back(root);
  while (!level.empty()) {
    std::vector<RefNode> next;
    const std::size_t base = all.size() + level.size();
    for (RefNode& n : level) {
      const uint64_t half = uint64_t{1} << (n.height - 1);
      n.branch = 0;
      std::vector<int> axes;
      for (int j = 0; j < k; ++j)
        if (n.box.hi[j] - n.box.lo[j] > half) {
          n.branch = static_cast<uint8_t>(n.branch | (1u << j));
          axes.push_back(j);
        }
      n.first_child = 0;
      if (n.height > 1) {
        n.first_child = static_cast<uint32_t>(base + next.size());
        for (unsigned c = 0; c < (1u << axes.size()); ++c) {
          RefNode ch{};
          ch.box = n.box;
          ch.height = n.height - 1;
          for (std::size_t b = 0; b < axes.size(); ++b) {
            const int j = axes[b];
            if (c & (1u << b))
              ch.box.lo[j] = n.box.lo[j] + static_cast<uint32_t>(half);
            else
              ch.box.hi[j] = n.box.lo[j] + static_cast<uint32_t>(half);
          }
          next.push_back(ch);
        }
      }
    }
    all.insert(all.end(), level.begin(), level.end());
    level = std::move(next);
  }
  return all;
}

}  // namespace tree_ref
