// Orthographic camera around a volume (renderer-notes 2.1).
//
// Coordinates: "index" = sample-index coordinates of the three imaged axes (what
// mdt::DrawNode carries); "world" = index * spacing, per axis. The view is given by
// azimuth and elevation in degrees: at (0, 0) the eye looks down the -z axis from +z, with
// +x to the right and +y up on screen; azimuth turns the eye about the y axis towards +x,
// elevation raises it towards +y (90 = looking straight down -y). The domain box is centred
// in the image and scaled so that its projection fits inside the image with a 4 % margin;
// a zoom then magnifies that fit about a focus point (default: the domain centre), which is
// drawn at the image centre. Nodes whose projection misses the image are clipped (the
// traversal skips them, and the pages below them are never decoded).
// Screen coordinates are pixels with (0, 0) at the bottom-left corner of the image (GL
// order); pixel (x, y) has its centre at (x + 0.5, y + 0.5).
#pragma once

#include <array>
#include <optional>

#include "mdt/error.hpp"

namespace mdtrender {

using Vec3 = std::array<double, 3>;

struct ViewSpec {
  int width = 512, height = 512;
  double azimuth_deg = 30, elevation_deg = 20;
  // Magnification of the fitted view, in [kMinZoom, kMaxZoom]: 2 shows half the width.
  double zoom = 1;
  // The index point drawn at the image centre, per axis (must lie in the domain box);
  // an axis left empty takes the domain centre.
  std::array<std::optional<double>, 3> focus{};
  static constexpr double kMinZoom = 0.01, kMaxZoom = 1000;
};

class Camera {
 public:
  Camera() = default;
  // domain_lo/hi: the box to fit, in index coordinates; spacing > 0 per imaged axis.
  // Errors: invalid_argument (size < 1, non-finite angles, elevation outside [-90, 90],
  // zoom outside [kMinZoom, kMaxZoom], a focus outside the domain box, empty domain,
  // non-positive spacing).
  static mdt::Result<Camera> orthographic(const ViewSpec& view, const Vec3& domain_lo,
                                          const Vec3& domain_hi, const Vec3& spacing);

  int width() const noexcept { return width_; }
  int height() const noexcept { return height_; }
  const Vec3& spacing() const noexcept { return spacing_; }
  // Unit direction from the eye into the scene, in world and in index coordinates (the
  // latter is what mdt::TraversalOptions::view_dir wants; same signs as the world one).
  const Vec3& view_dir_world() const noexcept { return dir_; }
  Vec3 view_dir_index() const noexcept;
  // Screen axes in world coordinates (unit vectors) and pixels per world unit.
  const Vec3& right() const noexcept { return right_; }
  const Vec3& up() const noexcept { return up_; }
  double pixels_per_unit() const noexcept { return scale_; }

  // Index point -> world point (origin at the focus: by default the domain centre).
  Vec3 to_world(const Vec3& index_point) const noexcept;
  // World point -> screen (x, y) in pixels, and world vector -> screen vector.
  std::array<double, 2> project_world(const Vec3& w) const noexcept;
  std::array<double, 2> project_vector(const Vec3& v) const noexcept;
  std::array<double, 2> project_index(const Vec3& p) const noexcept {
    return project_world(to_world(p));
  }

  // Screen-space bounding rectangle of an index box against the image: false when the
  // box's projection misses the image entirely (the clipping test of paper §5 item 8).
  bool visible(const Vec3& lo, const Vec3& hi) const noexcept;
  // Exact projected area in pixels of an index box (the hexagon |a x b| + |b x c| + |c x a|).
  double projected_pixels(const Vec3& lo, const Vec3& hi) const noexcept;
  // World-space ray through screen point (sx, sy): origin on the plane through the domain
  // centre, direction view_dir_world(). For reference ray casters.
  void ray(double sx, double sy, Vec3& origin, Vec3& dir) const noexcept;

 private:
  int width_ = 0, height_ = 0;
  Vec3 centre_{};   // world position of the focus (drawn at the image centre)
  Vec3 spacing_{1, 1, 1};
  Vec3 dir_{0, 0, -1}, right_{1, 0, 0}, up_{0, 1, 0};
  double scale_ = 1;
};

}  // namespace mdtrender
