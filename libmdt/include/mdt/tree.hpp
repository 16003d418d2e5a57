// The k-D branch-on-need (BON) tree of Wilhelms & Van Gelder 1994, §3-4: geometry, data
// models, nodal errors and importance, built bottom-up by divide-and-conquer in one pass.
//
// Coordinates. Everything is in index units (one sample spacing = 1); physical spacing does
// not change a least-squares fit, only the scale of its coefficients, so it is ignored here.
// Voxel convention: a node covers the half-open voxel range [lo, hi) per axis; sample p sits
// at the voxel centre p + 1/2. Cell convention: a node covers cells [lo, hi), i.e. the
// samples lo..hi inclusive, with sample p at coordinate p; neighbours share boundary samples.
// Model coefficients are in node-centred coordinates: x_j = position_j - (lo_j + hi_j) / 2.
//
// Inner product (stated as the brief asks). Voxel models offer both:
//   grid_sum  (default): <f, g> = sum over the node's sample points of f(p) g(p). Then
//             e^2 / <1,1> is exactly the mean squared error over the samples, i.e. the L2
//             nodal error of §4.3, and height-1 voxel-linear nodes reproduce their samples.
//   integral: <f, g> = integral over the node box, g piecewise constant on voxels (the
//             paper's §3.2 choice). Height-1 voxel-linear nodes are then NOT exact.
// The cell model always uses the integral of the cell-wise k-linear interpolant of the
// samples (continuous g), the only form in which children's inner products add exactly.
#pragma once

#include <array>
#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <optional>
#include <span>
#include <string_view>
#include <utility>
#include <vector>

#include "mdt/error.hpp"
#include "mdt/importance.hpp"
#include "mdt/volume.hpp"

namespace mdt {

// Numeric values are stored in .mdt headers and never change.
enum class Model : uint8_t { voxel_mean = 0, voxel_linear = 1, cell_linear = 2 };
enum class Convention : uint8_t { voxel = 0, cell = 1 };
enum class InnerProduct : uint8_t { grid_sum = 0, integral = 1 };

Convention model_convention(Model m) noexcept;
// 1 for voxel_mean, 2^k for the k-linear models; 0 for a value that names no model or a rank k
// outside 1..kMaxDims.
int coefficient_count(Model m, int k) noexcept;
const char* model_name(Model m) noexcept;        // "mean", "voxel-linear", "cell-linear"
std::optional<Model> parse_model(std::string_view s) noexcept;

// A node's region: half-open unit ranges per axis (units = voxels or cells, see above).
struct NodeBox {
  std::array<uint32_t, kMaxDims> lo{};
  std::array<uint32_t, kMaxDims> hi{};
};

// BON structure of a grid, independent of its data (paper §4.1, ref [18]).
// Rule: a node of height h splits axis j iff its extent along j exceeds 2^(h-1); the low
// child takes the power-of-two part [lo, lo + 2^(h-1)), the high child the rest. Children
// are numbered by the split axes in increasing order: bit b of child number c is 1 when the
// child is the high half along the b-th split axis (so x varies fastest among siblings).
// Height-1 nodes have the samples (voxel) or single cells (cell) as children.
class BonGeometry {
 public:
  BonGeometry() = default;
  // sample_dims: sample extents. Cell convention: units are cells (extent - 1); an axis with
  // a single sample is "flat" and counts as one unit of zero width. root_height 0 picks the
  // smallest height whose 2^h covers every axis; a larger value is allowed (page subtrees).
  // pads (optional, one per axis): the lattice offset, in units: at height h the nodes of axis
  // j are the blocks [m 2^h - pads[j], (m + 1) 2^h - pads[j]) clipped to [0, units) (format-spec
  // §3.1). Empty: all zero, the paper's BON tree. The root's lattice cell must cover the grid.
  static Result<BonGeometry> create(std::span<const uint64_t> sample_dims, Convention c,
                                    int root_height = 0, std::span<const uint32_t> pads = {});
  // The centred lattice: pad = 2^ceil(log2(ceil(u/2))) - floor(u/2) on an axis of u >= 2 units
  // (0 for u = 1), so that the highest node splitting an axis spans it and splits it at
  // floor(u/2), and each 1/8 region [0, u/2) or [u/2, u) per axis is a union of whole
  // subtrees. It never needs a taller root: pad + u <= 2 * 2^ceil(log2(ceil(u/2))) <= 2^ceil(log2 u).
  static std::array<uint32_t, kMaxDims> centred_pads(std::span<const uint64_t> sample_dims, Convention c) noexcept;

  int rank() const noexcept { return k_; }
  Convention convention() const noexcept { return conv_; }
  int root_height() const noexcept { return root_height_; }
  const std::array<uint32_t, kMaxDims>& units() const noexcept { return units_; }
  const std::array<uint32_t, kMaxDims>& sample_dims() const noexcept { return samples_; }
  NodeBox root_box() const noexcept;

  uint8_t branch(const NodeBox& box, int height) const noexcept;
  static int child_count(uint8_t branch) noexcept { return 1 << std::popcount(branch); }
  NodeBox child(const NodeBox& box, int height, uint8_t branch, unsigned c) const noexcept;
  // Sample index range covered along axis j: voxel [lo, hi), cell [lo, hi] (flat: [0, 0]).
  uint32_t sample_lo(const NodeBox& b, int j) const noexcept { return b.lo[static_cast<std::size_t>(j)]; }
  uint32_t sample_hi_inclusive(const NodeBox& b, int j) const noexcept;
  uint64_t sample_count(const NodeBox& b) const noexcept;
  // Units of lattice before the grid on each axis (all zero for the paper's tree).
  const std::array<uint32_t, kMaxDims>& pads() const noexcept { return pad_; }
  // Where a node of height h >= 1 with box b splits along axis j (its children's common face;
  // the axis is split when that lies strictly inside the box).
  uint32_t split_at(const NodeBox& b, int j, int h) const noexcept {
    const auto u = static_cast<std::size_t>(j);
    return split_point(b.lo[u], pad_[u], h);
  }
  // The same from a box's low end on one axis and that axis' offset (the tree builder's copy).
  static uint32_t split_point(uint32_t lo, uint32_t pad, int h) noexcept {
    const uint64_t cell = ((uint64_t{lo} + pad) >> h) << h;
    return static_cast<uint32_t>(cell + (uint64_t{1} << (h - 1)) - pad);
  }

 private:
  int k_ = 0;
  std::array<uint32_t, kMaxDims> pad_{};
  Convention conv_ = Convention::voxel;
  int root_height_ = 0;
  std::array<uint32_t, kMaxDims> units_{};
  std::array<uint32_t, kMaxDims> samples_{};
};

struct TreeOptions {
  Model model = Model::voxel_mean;
  InnerProduct inner_product = InnerProduct::grid_sum;  // voxel models; ignored for cell_linear
  // Nodal error exponent q of §4.3: q >= 1, or infinity for the maximum absolute error.
  // q = 2 comes from the divide-and-conquer inner products; other q from the samples.
  double norm_q = 2.0;
  // Importance transfer function; null means importance 1 (byte 255) everywhere. Copied.
  const ImportanceFunction* importance = nullptr;
  int root_height = 0;  // see BonGeometry::create
  std::array<uint32_t, kMaxDims> pads{};  // lattice offset per axis: see BonGeometry::create
  // Threads for the build: 0 = one per hardware thread. Disjoint subtrees are built side by
  // side, with the same arithmetic as one thread, so the tree is the same for any count.
  unsigned threads = 1;
};

// One node. 12 bytes; coefficients live in a parallel array.
struct TreeNode {
  uint32_t first_child = 0;  // index of the first child; 0 for height-1 nodes (children are data)
  uint8_t branch = 0;        // split axes (bit j = axis j)
  uint8_t height = 0;        // >= 1; all nodes at one depth share one height
  uint8_t importance = 255;  // ceil(255 * max importance over the node's samples)
  uint8_t reserved = 0;
  float error = 0;           // nodal error in the tree's norm, in data units (see nodal_error)
};

// Per-height summary, for the demo and reports.
struct LevelSummary {
  int height = 0;
  uint64_t nodes = 0;
  double max_error = 0;   // max nodal error over the level
  double mean_error = 0;  // mean nodal error over the level
  // The same of error x importance / 255, what importance-weighted pruning compares with the
  // bound (equal to the above for a tree built without an importance function).
  double max_weighted_error = 0;
  double mean_weighted_error = 0;
};

namespace detail {
// Allocator whose value-initialisation is a no-op: the builder writes every element of the
// big node/coefficient arrays, so resize() must not zero-fill them first (fresh pages are
// zeroed by the kernel anyway). Only for trivially copyable element types.
template <class T>
struct UninitAllocator : std::allocator<T> {
  using value_type = T;
  template <class U> struct rebind { using other = UninitAllocator<U>; };
  UninitAllocator() noexcept = default;
  template <class U> UninitAllocator(const UninitAllocator<U>&) noexcept {}
  template <class U, class... A> void construct(U* p, A&&... a) {
    if constexpr (sizeof...(A) != 0) ::new (static_cast<void*>(p)) U(std::forward<A>(a)...);
  }
};
}  // namespace detail

class BonTree {
 public:
  BonTree() = default;

  // Builds the whole tree in one pass over the data: coefficients A_i and <g,g> bottom-up by
  // the basis-shift formula (O(1) per node for q = 2), then nodal errors and importance.
  // Errors: invalid_argument (bad options, e.g. q < 1), non_finite_sample.
  static Result<BonTree> build(const Volume& v, const TreeOptions& opt);

  const BonGeometry& geometry() const noexcept { return geom_; }
  Model model() const noexcept { return model_; }
  InnerProduct inner_product() const noexcept { return ip_; }
  double norm_q() const noexcept { return q_; }
  int coefficients_per_node() const noexcept { return ncoef_; }

  std::size_t node_count() const noexcept { return nodes_.size(); }
  // Nodes in level order (root first, coarse to fine); siblings are contiguous.
  const TreeNode& node(std::size_t i) const noexcept { return nodes_[i]; }
  std::span<const TreeNode> nodes() const noexcept { return nodes_; }
  // Scaled coefficients a_i of node i: f(x) = sum_i a_i b_i(x), with b_i the product of the
  // node-centred x_j for the set bits j of i (§3.3, Example 3.3). For voxel_mean: {mean}.
  std::span<const double> coefficients(std::size_t i) const noexcept {
    return {coef_.data() + i * static_cast<std::size_t>(ncoef_), static_cast<std::size_t>(ncoef_)};
  }
  // Evaluates node i's model at global sample coordinate p (box = that node's box).
  double evaluate(std::size_t i, const NodeBox& box, std::span<const uint64_t> p) const noexcept;
  // <b_i, b_i> over `box` in this tree's inner product (closed form: a product of per-axis
  // moments, §3.2). Relates the stored scaled a_i to the paper's unscaled A_i = <g, b_i>:
  // A_i = a_i <b_i, b_i>. i = 0 gives <1,1>, the normaliser of the L2 nodal error. A basis
  // function that vanishes on the node (grid_sum, one sample along a factor's axis; cell
  // model, a flat axis) has norm 0 and coefficient 0.
  double basis_norm(const NodeBox& box, int i) const noexcept;

  // Preorder walk from the root: fn(index, box, depth) returns true to descend.
  template <class F> void walk(F&& fn) const;

  std::vector<LevelSummary> level_summary() const;
  std::size_t memory_bytes() const noexcept;

 private:
  BonGeometry geom_;
  Model model_ = Model::voxel_mean;
  InnerProduct ip_ = InnerProduct::grid_sum;
  double q_ = 2.0;
  int ncoef_ = 1;
  std::vector<TreeNode, detail::UninitAllocator<TreeNode>> nodes_;
  std::vector<double, detail::UninitAllocator<double>> coef_;
  friend struct TreeBuilder;
};

template <class F> void BonTree::walk(F&& fn) const {
  if (nodes_.empty()) return;
  struct Item { std::size_t index; NodeBox box; int depth; };
  std::vector<Item> stack;
  stack.push_back({0, geom_.root_box(), 0});
  while (!stack.empty()) {
    Item it = stack.back();
    stack.pop_back();
    const TreeNode& n = nodes_[it.index];
    if (!fn(it.index, static_cast<const NodeBox&>(it.box), it.depth) || n.height <= 1) continue;
    const int nc = BonGeometry::child_count(n.branch);
    for (int c = nc - 1; c >= 0; --c)
      stack.push_back({n.first_child + static_cast<std::size_t>(c),
                       geom_.child(it.box, n.height, n.branch, static_cast<unsigned>(c)), it.depth + 1});
  }
}

}  // namespace mdt
