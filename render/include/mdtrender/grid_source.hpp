// Draw nodes straight from a dense 3-D volume, without a tree: the paper's "No Tree"
// coherent projection (Table 3), and the renderer's test source while no file is involved.
#pragma once

#include <functional>

#include "mdt/traversal.hpp"
#include "mdt/tree.hpp"
#include "mdt/volume.hpp"
#include "mdtrender/camera.hpp"

namespace mdtrender {

// Voxel models: one constant unit box [p, p+1] per sample. Cell model: one trilinear box
// [p, p+1] per cell between samples p and p+1 (corner values = the 8 samples).
// Back to front for view_dir (index coordinates, renderer-notes 2.6: per axis, from the far
// end to the near end). Errors: invalid_argument (rank != 3, cell model with an extent < 2).
mdt::Status for_each_grid_box(const mdt::Volume& volume, mdt::Model model, const Vec3& view_dir,
                              const std::function<void(const mdt::DrawNode&)>& draw);

// The domain box a model's draw nodes span, in index coordinates: [0, dims] for voxel
// models, [0, dims - 1] for the cell model.
void model_domain(mdt::Model model, const std::array<uint64_t, 3>& dims, Vec3& lo, Vec3& hi) noexcept;

}  // namespace mdtrender
