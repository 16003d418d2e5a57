#include "mdtrender/camera.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>

namespace mdtrender {
namespace {
double dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
}  // namespace

mdt::Result<Camera> Camera::orthographic(const ViewSpec& view, const Vec3& lo, const Vec3& hi,
                                         const Vec3& spacing) {
  if (view.width < 1 || view.height < 1) return {mdt::Error::invalid_argument, "image size must be >= 1x1"};
  if (!std::isfinite(view.azimuth_deg) || !std::isfinite(view.elevation_deg) ||
      std::fabs(view.azimuth_deg) > 3600) {
    return {mdt::Error::invalid_argument, "view azimuth must be finite (|az| <= 3600 degrees)"};
  }
  if (!(view.elevation_deg >= -90 && view.elevation_deg <= 90)) {
    return {mdt::Error::invalid_argument, "view elevation must be in [-90, 90] degrees"};
  }
  if (!(view.zoom >= ViewSpec::kMinZoom && view.zoom <= ViewSpec::kMaxZoom)) {
    return {mdt::Error::invalid_argument, "zoom must be in [0.01, 1000]"};
  }
  static constexpr char kAxis[3] = {'x', 'y', 'z'};
  for (int m = 0; m < 3; ++m) {
    if (!(spacing[m] > 0) || !std::isfinite(spacing[m])) return {mdt::Error::invalid_argument, "spacing must be > 0"};
    if (!(hi[m] > lo[m])) return {mdt::Error::invalid_argument, "empty domain box"};
    const auto& f = view.focus[static_cast<std::size_t>(m)];
    if (f && !(*f >= lo[m] && *f <= hi[m])) {
      char msg[160];
      std::snprintf(msg, sizeof msg, "focus %c = %g lies outside the box the view fits, [%g, %g]", kAxis[m], *f, lo[m], hi[m]);
      return {mdt::Error::invalid_argument, msg};
    }
  }
  Camera c;
  c.width_ = view.width;
  c.height_ = view.height;
  c.spacing_ = spacing;
  for (int m = 0; m < 3; ++m) c.centre_[m] = 0.5 * (lo[m] + hi[m]) * spacing[m];
  const double az = view.azimuth_deg * std::numbers::pi / 180.0;
  const double el = view.elevation_deg * std::numbers::pi / 180.0;
  const Vec3 eye{std::cos(el) * std::sin(az), std::sin(el), std::cos(el) * std::cos(az)};
  c.dir_ = {-eye[0], -eye[1], -eye[2]};
  c.right_ = {std::cos(az), 0.0, -std::sin(az)};
  // up = eye x right, so that right x up = eye (right-handed eye space looking down -z).
  c.up_ = {eye[1] * c.right_[2] - eye[2] * c.right_[1], eye[2] * c.right_[0] - eye[0] * c.right_[2],
           eye[0] * c.right_[1] - eye[1] * c.right_[0]};
  // Fit: half-extent of the projected domain corners around the centre.
  double hx = 0, hy = 0;
  for (int corner = 0; corner < 8; ++corner) {
    Vec3 w;
    for (int m = 0; m < 3; ++m) w[m] = ((corner >> m) & 1 ? hi[m] : lo[m]) * spacing[m] - c.centre_[m];
    hx = std::max(hx, std::fabs(dot(w, c.right_)));
    hy = std::max(hy, std::fabs(dot(w, c.up_)));
  }
  const double margin = 1.04;
  c.scale_ = view.zoom * std::min(view.width / (2 * hx * margin), view.height / (2 * hy * margin));
  for (int m = 0; m < 3; ++m) {
    const auto& f = view.focus[static_cast<std::size_t>(m)];
    if (f) c.centre_[m] = *f * spacing[m];
  }
  return c;
}

Vec3 Camera::view_dir_index() const noexcept {
  return {dir_[0] / spacing_[0], dir_[1] / spacing_[1], dir_[2] / spacing_[2]};
}

Vec3 Camera::to_world(const Vec3& p) const noexcept {
  return {p[0] * spacing_[0] - centre_[0], p[1] * spacing_[1] - centre_[1], p[2] * spacing_[2] - centre_[2]};
}

std::array<double, 2> Camera::project_vector(const Vec3& v) const noexcept {
  return {scale_ * dot(v, right_), scale_ * dot(v, up_)};
}

std::array<double, 2> Camera::project_world(const Vec3& w) const noexcept {
  auto s = project_vector(w);
  return {s[0] + 0.5 * width_, s[1] + 0.5 * height_};
}

bool Camera::visible(const Vec3& lo, const Vec3& hi) const noexcept {
  // Screen bounding rectangle of the 8 projected corners, from the centre and half extents
  // (one projection instead of eight: this runs for every visited node).
  double cx = 0, cy = 0, hx = 0, hy = 0;
  for (int m = 0; m < 3; ++m) {
    const double c = 0.5 * (lo[m] + hi[m]) * spacing_[m] - centre_[m];
    const double h = 0.5 * std::fabs(hi[m] - lo[m]) * spacing_[m];
    cx += c * right_[m];
    cy += c * up_[m];
    hx += h * std::fabs(right_[m]);
    hy += h * std::fabs(up_[m]);
  }
  cx = scale_ * cx + 0.5 * width_;
  cy = scale_ * cy + 0.5 * height_;
  hx *= scale_;
  hy *= scale_;
  return cx + hx >= 0 && cy + hy >= 0 && cx - hx <= width_ && cy - hy <= height_;
}

double Camera::projected_pixels(const Vec3& lo, const Vec3& hi) const noexcept {
  const auto a = project_vector({(hi[0] - lo[0]) * spacing_[0], 0, 0});
  const auto b = project_vector({0, (hi[1] - lo[1]) * spacing_[1], 0});
  const auto c = project_vector({0, 0, (hi[2] - lo[2]) * spacing_[2]});
  auto cross = [](const std::array<double, 2>& u, const std::array<double, 2>& v) {
    return std::fabs(u[0] * v[1] - u[1] * v[0]);
  };
  return cross(a, b) + cross(b, c) + cross(c, a);
}

void Camera::ray(double sx, double sy, Vec3& origin, Vec3& dir) const noexcept {
  const double u = (sx - 0.5 * width_) / scale_, v = (sy - 0.5 * height_) / scale_;
  for (int m = 0; m < 3; ++m) origin[m] = u * right_[m] + v * up_[m];
  dir = dir_;
}

}  // namespace mdtrender
