// BON geometry (paper §4.1, ref [18]) and the model name table.
//
// Along every axis the BON rule is independent of the other axes: at height h the nodes'
// ranges are the aligned blocks [m 2^h - pad, (m + 1) 2^h - pad) clipped to [0, units), so a
// level is a regular grid of nodes per axis (pad = 0 unless the lattice is centred). The
// builder relies on that (tree_builder.cpp).
#include <algorithm>
#include <string>

#include "mdt/tree.hpp"

namespace mdt {

Convention model_convention(Model m) noexcept {
  return m == Model::cell_linear ? Convention::cell : Convention::voxel;
}

int coefficient_count(Model m, int k) noexcept {
  if (k < 1 || k > kMaxDims) return 0;
  switch (m) {
    case Model::voxel_mean: return 1;
    case Model::voxel_linear:
    case Model::cell_linear: return 1 << k;
  }
  return 0;  // no such model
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

std::array<uint32_t, kMaxDims> BonGeometry::centred_pads(std::span<const uint64_t> sample_dims,
                                                        Convention c) noexcept {
  std::array<uint32_t, kMaxDims> pads{};
  for (std::size_t j = 0; j < sample_dims.size() && j < static_cast<std::size_t>(kMaxDims); ++j) {
    const uint64_t d = sample_dims[j];
    const uint64_t u = (c == Convention::cell && d > 1) ? d - 1 : d;
    const uint64_t half = u / 2, upper = u - half;  // floor(u/2), ceil(u/2)
    uint64_t p2 = 1;
    while (p2 < upper) p2 <<= 1;
    pads[j] = half > 0 && u <= (uint64_t{1} << 31) ? static_cast<uint32_t>(p2 - half) : 0;
  }
  return pads;
}

Result<BonGeometry> BonGeometry::create(std::span<const uint64_t> sample_dims, Convention c,
                                        int root_height, std::span<const uint32_t> pads) {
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
  if (!pads.empty() && pads.size() != k)
    return {Error::invalid_argument, "BON geometry needs one lattice offset per axis"};
  uint64_t max_span = max_units;  // units plus offset: what the root's lattice cell must cover
  for (std::size_t j = 0; j < pads.size(); ++j) {
    g.pad_[j] = pads[j];
    max_span = std::max(max_span, uint64_t{g.units_[j]} + pads[j]);
  }
  int h = 1;  // height-1 nodes hold up to 2 units per axis; the root is at least height 1
  while ((uint64_t{1} << h) < max_span) ++h;
  // Large offsets ask for a root above every height the format holds.
  if (h > kMaxRootHeight)
    return {Error::invalid_argument, "lattice offsets need a root of height " + std::to_string(h) +
                                         ", above the limit " + std::to_string(kMaxRootHeight)};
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
  unsigned bits = 0;
  for (int j = 0; j < k_; ++j) {
    const uint32_t s = split_at(box, j, height);
    if (box.lo[j] < s && s < box.hi[j]) bits |= 1u << j;
  }
  return static_cast<uint8_t>(bits);
}

NodeBox BonGeometry::child(const NodeBox& box, int height, uint8_t branch, unsigned c) const noexcept {
  NodeBox r = box;
  if (height < 1) return r;
  int b = 0;  // index of the split axis among the split axes
  for (int j = 0; j < k_; ++j) {
    if (!(branch & (1u << j))) continue;
    if (c & (1u << b))
      r.lo[j] = split_at(box, j, height);
    else
      r.hi[j] = split_at(box, j, height);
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
