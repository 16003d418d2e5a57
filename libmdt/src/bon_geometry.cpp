// BON geometry (paper §4.1, ref [18]) and the model name table.
//
// Along every axis the BON rule is independent of the other axes: at height h the nodes'
// ranges are the aligned blocks [m 2^h, min((m + 1) 2^h, units)), so a level is a regular
// grid of ceil(units / 2^h) nodes per axis. The builder relies on that (tree_builder.cpp).
#include <string>

#include "mdt/tree.hpp"

namespace mdt {

Convention model_convention(Model m) noexcept {
  return m == Model::cell_linear ? Convention::cell : Convention::voxel;
}

int coefficient_count(Model m, int k) noexcept {
  if (m == Model::voxel_mean) return 1;
  return 1 << k;
}

const char* model_name(Model m) noexcept {
  switch (m) {
    case Model::voxel_mean: return "mean";
    case Model::voxel_linear: return "voxel-linear";
    case Model::cell_linear: return "cell-linear";
  }
  return "unknown";
}

std::optional<Model> parse_model(std::string_view s) noexcept {
  if (s == "mean" || s == "voxel-mean") return Model::voxel_mean;
  if (s == "voxel-linear" || s == "linear") return Model::voxel_linear;
  if (s == "cell-linear" || s == "cell") return Model::cell_linear;
  return std::nullopt;
}

namespace {
constexpr int kMaxRootHeight = 32;
}  // namespace

Result<BonGeometry> BonGeometry::create(std::span<const uint64_t> sample_dims, Convention c,
                                        int root_height) {
  const std::size_t k = sample_dims.size();
  if (k < 1 || k > static_cast<std::size_t>(kMaxDims))
    return {Error::invalid_argument, "BON geometry needs 1..8 dimensions, got " + std::to_string(k)};
  if (c != Convention::voxel && c != Convention::cell)
    return {Error::invalid_argument, "unknown convention"};
  BonGeometry g;
  g.k_ = static_cast<int>(k);
  g.conv_ = c;
  uint64_t max_units = 1;
  for (std::size_t j = 0; j < k; ++j) {
    const uint64_t d = sample_dims[j];
    if (d == 0 || d > (uint64_t{1} << 31))
      return {Error::invalid_argument, "extent " + std::to_string(d) + " of axis " + std::to_string(j) +
                                           " is outside 1..2^31"};
    g.samples_[j] = static_cast<uint32_t>(d);
    // Cell convention: d samples span d - 1 cells; a single-sample axis is flat (one unit).
    const uint64_t u = (c == Convention::cell && d > 1) ? d - 1 : d;
    g.units_[j] = static_cast<uint32_t>(u);
    if (u > max_units) max_units = u;
  }
  int h = 1;  // height-1 nodes hold up to 2 units per axis; the root is at least height 1
  while ((uint64_t{1} << h) < max_units) ++h;
  if (root_height != 0) {
    if (root_height < h || root_height > kMaxRootHeight)
      return {Error::invalid_argument, "root height " + std::to_string(root_height) +
                                           " must be in " + std::to_string(h) + ".." +
                                           std::to_string(kMaxRootHeight) + " for this grid"};
    h = root_height;
  }
  g.root_height_ = h;
  return g;
}

NodeBox BonGeometry::root_box() const noexcept {
  NodeBox b;
  for (int j = 0; j < k_; ++j) b.hi[j] = units_[j];
  return b;
}

uint8_t BonGeometry::branch(const NodeBox& box, int height) const noexcept {
  if (height < 1) return 0;
  const uint64_t half = uint64_t{1} << (height - 1);
  unsigned bits = 0;
  for (int j = 0; j < k_; ++j)
    if (uint64_t{box.hi[j]} - box.lo[j] > half) bits |= 1u << j;
  return static_cast<uint8_t>(bits);
}

NodeBox BonGeometry::child(const NodeBox& box, int height, uint8_t branch, unsigned c) const noexcept {
  NodeBox r = box;
  if (height < 1) return r;
  const uint32_t half = static_cast<uint32_t>(uint64_t{1} << (height - 1));
  int b = 0;  // index of the split axis among the split axes
  for (int j = 0; j < k_; ++j) {
    if (!(branch & (1u << j))) continue;
    if (c & (1u << b))
      r.lo[j] = box.lo[j] + half;
    else
      r.hi[j] = box.lo[j] + half;
    ++b;
  }
  return r;
}

uint32_t BonGeometry::sample_hi_inclusive(const NodeBox& b, int j) const noexcept {
  if (conv_ == Convention::voxel) return b.hi[j] - 1;
  return samples_[j] == 1 ? 0 : b.hi[j];  // flat axes hold the single sample 0
}

uint64_t BonGeometry::sample_count(const NodeBox& b) const noexcept {
  uint64_t n = 1;
  for (int j = 0; j < k_; ++j) n *= uint64_t{sample_hi_inclusive(b, j)} - sample_lo(b, j) + 1;
  return n;
}

}  // namespace mdt
