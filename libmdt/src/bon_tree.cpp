// BonTree: the public face of the BON tree. Construction lives in tree_builder.cpp.
//
// Normalisation of the stored nodal error (§4.3, reading notes): for q = 2 the builder
// stores sqrt(e^2 / <1,1>) with e^2 = ||g - f||^2 from the divide-and-conquer inner products.
//   grid_sum (voxel models): <1,1> = |V|, so this is exactly the §4.3 formula
//                            (1/|V| sum_V |g - f|^2)^(1/2) over the node's samples.
//   integral (voxel models with InnerProduct::integral, and the cell model): <1,1> is the
//                            node's volume, so it is the RMS of g - f over the box, with g
//                            piecewise constant (voxel) or cell-wise k-linear (cell).
// For q != 2 the error is the §4.3 sample formula for every model.
#include <algorithm>

#include "internal/tree_builder.hpp"
#include "internal/tree_math.hpp"

namespace mdt {

Result<BonTree> BonTree::build(const Volume& v, const TreeOptions& opt) {
  return TreeBuilder::build(v, opt);
}

double BonTree::basis_norm(const NodeBox& box, int i) const noexcept {
  double b = 1;
  for (int j = 0; j < geom_.rank(); ++j) {
    const bool flat = geom_.convention() == Convention::cell && geom_.sample_dims()[j] == 1;
    const detail::AxisMoments m = detail::axis_moments(box.hi[j] - box.lo[j], flat, geom_.convention(), ip_);
    b *= (i >> j) & 1 ? m.m2 : m.m0;
  }
  return b;
}

double BonTree::evaluate(std::size_t i, const NodeBox& box, std::span<const uint64_t> p) const noexcept {
  const double* a = coef_.data() + i * static_cast<std::size_t>(ncoef_);
  if (ncoef_ == 1) return a[0];
  const int k = geom_.rank();
  const bool voxel = geom_.convention() == Convention::voxel;
  double x[kMaxDims] = {};
  for (int j = 0; j < k && j < static_cast<int>(p.size()); ++j) {
    if (!voxel && geom_.sample_dims()[j] == 1) continue;  // flat axis: x = 0
    const double pos = static_cast<double>(p[j]) + (voxel ? 0.5 : 0.0);
    x[j] = pos - 0.5 * (static_cast<double>(box.lo[j]) + static_cast<double>(box.hi[j]));
  }
  return detail::eval_poly(a, ncoef_, k, x);
}

std::vector<LevelSummary> BonTree::level_summary() const {
  // Nodes are in level order, so each height is one contiguous run (root first).
  std::vector<LevelSummary> out;
  for (std::size_t i = 0; i < nodes_.size();) {
    LevelSummary s;
    s.height = nodes_[i].height;
    double sum = 0, wsum = 0;
    std::size_t j = i;
    for (; j < nodes_.size() && nodes_[j].height == nodes_[i].height; ++j) {
      const double e = nodes_[j].error;
      const double we = e * (nodes_[j].importance / 255.0);
      s.max_error = std::max(s.max_error, e);
      s.max_weighted_error = std::max(s.max_weighted_error, we);
      sum += e;
      wsum += we;
    }
    s.nodes = j - i;
    s.mean_error = sum / static_cast<double>(s.nodes);
    s.mean_weighted_error = wsum / static_cast<double>(s.nodes);
    out.push_back(s);
    i = j;
  }
  return out;
}

std::size_t BonTree::memory_bytes() const noexcept {
  return sizeof(BonTree) + nodes_.size() * sizeof(TreeNode) + coef_.size() * sizeof(double);
}

}  // namespace mdt
