// Exact orthographic projection of an axis-aligned box (coherent projection, ref [17] of
// the paper; renderer-notes 2.2): 10 screen points with the chord length ("thickness") of
// the box along the view ray, and 12 triangles over 7 regions in each of which the
// thickness is linear, so Gouraud interpolation of it is exact.
#pragma once

#include <array>
#include <cstdint>

#include "mdtrender/camera.hpp"

namespace mdtrender {

struct BoxTemplate {
  // Per vertex, relative to the box's near corner: screen offset (pixels), thickness
  // (world units) and the ray's entry point (world offset from the near corner); the exit
  // point is entry + thickness * view_dir.
  std::array<std::array<double, 2>, 10> offset{};
  std::array<double, 10> thickness{};
  std::array<Vec3, 10> entry{};
  // Per axis, which side the near corner is on (0 = lo, 1 = hi).
  std::array<int, 3> near_side{};
  double plateau = 0;  // T, the longest chord
  // The constant-box path: at each silhouette vertex (4..9), per axis m, the ray parameters
  // (world length along the view direction, from that vertex) where the ray enters and leaves
  // the box's slab of axis m. Both are affine across the screen, so linear interpolation over
  // the silhouette hexagon is exact, and per pixel the chord is
  // max(0, min_m slab_exit - max_m slab_entry). An axis the view runs (nearly) parallel to
  // bounds nothing: -/+1e30.
  std::array<Vec3, 6> slab_entry{}, slab_exit{};
};

// Vertices: 0 n, 1 x1, 2 f, 3 x2 (plateau, thickness T), 4 hA, 5 hAB, 6 hB, 7 hBC, 8 hC,
// 9 hCA (silhouette, thickness 0). Triangles in a fixed order (determinism).
inline constexpr std::array<uint8_t, 36> kBoxTriangles = {
    0, 1, 2, 0, 2, 3,  // R0 plateau
    1, 4, 5, 1, 5, 2,  // R1
    3, 2, 5, 3, 5, 6,  // R2
    3, 6, 7,           // R3
    0, 3, 7, 0, 7, 8,  // R4
    1, 9, 4,           // R5
    0, 8, 9, 0, 9, 1,  // R6
};

// The silhouette hexagon (vertices 4..9, in order around it) as a fan of 4 triangles, for
// the constant-box path (indices into the 6 silhouette vertices).
inline constexpr std::array<uint8_t, 12> kSilhouetteTriangles = {0, 1, 2, 0, 2, 3, 0, 3, 4, 0, 4, 5};

// Template for a box of world extents `extent` (all > 0) under `camera`'s view.
BoxTemplate make_box_template(const Camera& camera, const Vec3& extent) noexcept;

}  // namespace mdtrender
