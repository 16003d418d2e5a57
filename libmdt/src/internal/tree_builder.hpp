// The BON tree builder (friend of BonTree). Implementation in tree_builder.cpp.
#pragma once

#include <vector>

#include "mdt/tree.hpp"

namespace mdt {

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
