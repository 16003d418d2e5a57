#include "mdtrender/grid_source.hpp"

#include <cstdint>

namespace mdtrender {

void model_domain(mdt::Model model, const std::array<uint64_t, 3>& dims, Vec3& lo, Vec3& hi) noexcept {
  const double shrink = model == mdt::Model::cell_linear ? 1.0 : 0.0;
  for (int m = 0; m < 3; ++m) {
    lo[m] = 0;
    hi[m] = static_cast<double>(dims[m]) - shrink;
  }
}

mdt::Status for_each_grid_box(const mdt::Volume& v, mdt::Model model, const Vec3& view_dir,
                              const std::function<void(const mdt::DrawNode&)>& draw) {
  if (v.rank() != 3) return {mdt::Error::invalid_argument, "grid source needs a 3-D volume"};
  const bool cell = model == mdt::Model::cell_linear;
  int64_t n[3];
  for (int m = 0; m < 3; ++m) {
    n[m] = static_cast<int64_t>(v.dim(m)) - (cell ? 1 : 0);
    if (n[m] < 1) return {mdt::Error::invalid_argument, "cell model needs extents >= 2"};
  }
  const int64_t nx = static_cast<int64_t>(v.dim(0)), nxy = nx * static_cast<int64_t>(v.dim(1));
  // Per axis from the far end to the near end (renderer-notes 2.6): descending if d_m > 0.
  auto order = [&](int m, int64_t i) { return view_dir[m] > 0 ? n[m] - 1 - i : i; };
  mdt::DrawNode node;
  node.constant = !cell;
  for (int64_t kz = 0; kz < n[2]; ++kz) {
    const int64_t z = order(2, kz);
    for (int64_t ky = 0; ky < n[1]; ++ky) {
      const int64_t y = order(1, ky);
      for (int64_t kx = 0; kx < n[0]; ++kx) {
        const int64_t x = order(0, kx);
        node.lo = {static_cast<double>(x), static_cast<double>(y), static_cast<double>(z)};
        node.hi = {node.lo[0] + 1, node.lo[1] + 1, node.lo[2] + 1};
        const int64_t base = x + y * nx + z * nxy;
        if (cell) {
          for (int c = 0; c < 8; ++c) {
            const int64_t idx = base + (c & 1) + ((c >> 1) & 1) * nx + ((c >> 2) & 1) * nxy;
            node.corner[static_cast<std::size_t>(c)] = v.get(static_cast<uint64_t>(idx));
          }
        } else {
          node.corner.fill(v.get(static_cast<uint64_t>(base)));
        }
        draw(node);
      }
    }
  }
  return mdt::Status::ok();
}

}  // namespace mdtrender
