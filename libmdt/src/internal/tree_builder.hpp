// The BON tree builder (friend of BonTree). Implementation in tree_builder.cpp.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "mdt/tree.hpp"

namespace mdt {

namespace detail {
// Nodes at height h of the BON (sub)tree over a box of `widths` units per axis, aligned to
// 2^h: prod_j ceil(width_j / 2^h).
inline uint64_t nodes_at_height(const uint32_t* widths, int k, int h) noexcept {
  uint64_t n = 1;
  for (int j = 0; j < k; ++j) n *= (uint64_t{widths[j]} + (uint64_t{1} << h) - 1) >> h;
  return n;
}

// Lattice cells of height h (blocks [m 2^h - pad, (m + 1) 2^h - pad)) meeting [lo, hi), lo < hi.
inline uint64_t cells_at_height(uint32_t lo, uint32_t hi, uint32_t pad, int h) noexcept {
  return ((uint64_t{hi} - 1 + pad) >> h) - ((uint64_t{lo} + pad) >> h) + 1;
}

// Where the tree build, the Lq pass and the pruning split a tree into subtrees for `threads`
// workers: the shallowest depth d <= H - 2 (subtrees of height >= 2) holding at least 8
// nodes per thread. -1: work on one thread (one thread asked, under 2^16 nodes, or no such d).
inline int split_depth(const std::array<uint32_t, kMaxDims>& units, int k, int H, uint64_t nodes,
                       unsigned threads) noexcept {
  if (threads < 2 || nodes < (uint64_t{1} << 16)) return -1;
  for (int d = 1; d <= H - 2; ++d)
    if (nodes_at_height(units.data(), k, H - d) >= 8 * uint64_t{threads}) return d;
  return -1;
}
}  // namespace detail

struct TreeBuilder {
  // Everything BonTree::build does, after option validation.
  static Result<BonTree> build(const Volume& v, const TreeOptions& opt);
  // Test hook: the double-precision e^2 = ||g - f||^2 of every node (level order) as the
  // divide-and-conquer computed it, before it is rounded into TreeNode::error.
  static Result<std::vector<double>> squared_errors(const Volume& v, const TreeOptions& opt);

  static void init(BonTree& t, const BonGeometry& g, const TreeOptions& opt) {
    t.geom_ = g;
    t.model_ = opt.model;
    t.ip_ = model_convention(opt.model) == Convention::cell ? InnerProduct::integral : opt.inner_product;
    t.q_ = opt.norm_q;
    t.ncoef_ = coefficient_count(opt.model, g.rank());
  }
  // Access for the builder's kernels (the tree is under construction, not yet returned).
  using NodeVec = decltype(BonTree::nodes_);
  using CoefVec = decltype(BonTree::coef_);
  static NodeVec& nodes(BonTree& t) noexcept { return t.nodes_; }
  static CoefVec& coefs(BonTree& t) noexcept { return t.coef_; }
};

}  // namespace mdt
