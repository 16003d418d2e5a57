// Camera closed forms and the exactness of the box template (renderer-notes 2.2), on the CPU.
#include <gtest/gtest.h>

#include <cmath>
#include <optional>
#include <random>

#include "mdtrender/box_projection.hpp"
#include "mdtrender/camera.hpp"
#include "render_reference.hpp"

using namespace mdtrender;

namespace {
Camera make(double az, double el, Vec3 hi = {4, 2, 3}, Vec3 sp = {1, 1, 1}, int w = 64, int h = 64) {
  auto c = Camera::orthographic({w, h, az, el}, {0, 0, 0}, hi, sp);
  EXPECT_TRUE(c.is_ok()) << c.status().to_string();
  return c.value();
}
}  // namespace

TEST(Camera, FrontViewClosedForm) {
  const Camera c = make(0, 0);
  // Domain 4 x 2 (x, y) seen along -z; the fit is limited by x: 64 / (4 * 1.04) px per unit.
  const double s = 64 / (4 * 1.04);
  EXPECT_DOUBLE_EQ(c.pixels_per_unit(), s);
  EXPECT_NEAR(c.view_dir_world()[2], -1, 1e-15);
  auto p = c.project_index({0, 0, 0});
  EXPECT_NEAR(p[0], 32 - 2 * s, 1e-9);
  EXPECT_NEAR(p[1], 32 - 1 * s, 1e-9);
  p = c.project_index({4, 2, 1.7});  // depth does not move the point
  EXPECT_NEAR(p[0], 32 + 2 * s, 1e-9);
  EXPECT_NEAR(p[1], 32 + 1 * s, 1e-9);
  EXPECT_NEAR(c.projected_pixels({0, 0, 0}, {1, 2, 5}), 2 * s * s, 1e-9);
}

TEST(Camera, SideAndTopViews) {
  const Camera side = make(90, 0);  // eye on +x: screen right is -z
  EXPECT_NEAR(side.view_dir_world()[0], -1, 1e-12);
  auto a = side.project_index({2, 1, 0}), b = side.project_index({2, 1, 3});
  EXPECT_GT(a[0], b[0]);
  EXPECT_NEAR(a[1], b[1], 1e-9);
  const Camera top = make(0, 90);  // eye on +y looking down; screen up is -z
  EXPECT_NEAR(top.view_dir_world()[1], -1, 1e-12);
  a = top.project_index({2, 1, 0});
  b = top.project_index({2, 1, 3});
  EXPECT_GT(a[1], b[1]);
  EXPECT_NEAR(a[0], b[0], 1e-9);
}

TEST(Camera, SpacingAndIndexDirection) {
  const Camera c = make(30, 20, {4, 4, 4}, {2, 1, 0.5});
  const Vec3 d = c.view_dir_world(), di = c.view_dir_index();
  for (int m = 0; m < 3; ++m) EXPECT_NEAR(di[m], d[m] / c.spacing()[m], 1e-15);
  // Index point (1, 0, 0) is 2 world units from the origin.
  auto w = c.to_world({1, 0, 0});
  auto o = c.to_world({0, 0, 0});
  EXPECT_NEAR(w[0] - o[0], 2, 1e-15);
}

TEST(Camera, VisibilityAndErrors) {
  const Camera c = make(0, 0);
  EXPECT_TRUE(c.visible({0, 0, 0}, {1, 1, 1}));
  EXPECT_FALSE(c.visible({100, 0, 0}, {101, 1, 1}));
  EXPECT_EQ(Camera::orthographic({64, 64, 0, 91}, {0, 0, 0}, {1, 1, 1}, {1, 1, 1}).code(),
            mdt::Error::invalid_argument);
  EXPECT_EQ(Camera::orthographic({0, 64, 0, 0}, {0, 0, 0}, {1, 1, 1}, {1, 1, 1}).code(),
            mdt::Error::invalid_argument);
  EXPECT_EQ(Camera::orthographic({64, 64, 0, 0}, {0, 0, 0}, {1, 0, 1}, {1, 1, 1}).code(),
            mdt::Error::invalid_argument);
  EXPECT_EQ(Camera::orthographic({64, 64, 0, 0}, {0, 0, 0}, {1, 1, 1}, {1, -1, 1}).code(),
            mdt::Error::invalid_argument);
}

// Zoom magnifies the fitted scale about the focus, which lands on the image centre; the
// clipping test follows the magnified view.
TEST(Camera, ZoomAndFocusClosedForm) {
  const double s = 64 / (4 * 1.04);  // the zoom-1 fit of the 4 x 2 x 3 domain (front view)
  ViewSpec v{64, 64, 0, 0};
  v.zoom = 2.5;
  v.focus = {1.0, 0.5, 2.0};
  auto c = Camera::orthographic(v, {0, 0, 0}, {4, 2, 3}, {1, 1, 1});
  ASSERT_TRUE(c.is_ok()) << c.status().to_string();
  EXPECT_DOUBLE_EQ(c->pixels_per_unit(), 2.5 * s);
  auto p = c->project_index({1, 0.5, 2});
  EXPECT_NEAR(p[0], 32, 1e-9);
  EXPECT_NEAR(p[1], 32, 1e-9);
  p = c->project_index({0, 0, 0});
  EXPECT_NEAR(p[0], 32 - 1 * 2.5 * s, 1e-9);
  EXPECT_NEAR(p[1], 32 - 0.5 * 2.5 * s, 1e-9);
  EXPECT_NEAR(c->projected_pixels({0, 0, 0}, {1, 2, 5}), 2 * 6.25 * s * s, 1e-9);
  // At 2.5x about (1, 0.5) the image spans x in [1 -/+ 32 / (2.5 s)] = [0.17, 1.83].
  EXPECT_TRUE(c->visible({1.5, 0, 0}, {2, 1, 1}));
  EXPECT_FALSE(c->visible({2, 0, 0}, {2.5, 1, 1}));
  EXPECT_FALSE(c->visible({0, 0, 0}, {0.1, 1, 1}));
  EXPECT_TRUE(make(0, 0).visible({2, 0, 0}, {2.5, 1, 1}));
  // One focus axis given: the others keep the domain centre; spacing applies to the focus.
  ViewSpec w{64, 64, 0, 0};
  w.focus[0] = 3.0;
  c = Camera::orthographic(w, {0, 0, 0}, {4, 4, 4}, {2, 1, 0.5});
  ASSERT_TRUE(c.is_ok());
  p = c->project_index({3, 2, 0});
  EXPECT_NEAR(p[0], 32, 1e-9);
  EXPECT_NEAR(p[1], 32, 1e-9);
  // Zoom 1 with the focus at the domain centre is the default camera.
  ViewSpec d{64, 64, 30, 20};
  d.focus = {2.0, 1.0, 1.5};
  c = Camera::orthographic(d, {0, 0, 0}, {4, 2, 3}, {1, 1, 1});
  ASSERT_TRUE(c.is_ok());
  const Camera ref = make(30, 20);
  for (const Vec3 q : {Vec3{0, 0, 0}, Vec3{4, 2, 3}, Vec3{1, 2, 0.5}}) {
    EXPECT_NEAR(c->project_index(q)[0], ref.project_index(q)[0], 1e-12);
    EXPECT_NEAR(c->project_index(q)[1], ref.project_index(q)[1], 1e-12);
  }
}

TEST(Camera, ZoomAndFocusErrors) {
  using Focus = std::array<std::optional<double>, 3>;
  auto code = [](double zoom, Focus focus) {
    ViewSpec v{64, 64, 30, 20};
    v.zoom = zoom;
    v.focus = focus;
    return Camera::orthographic(v, {0, 0, 0}, {4, 2, 3}, {1, 1, 1}).code();
  };
  const double nan = std::nan("");
  EXPECT_EQ(code(1, Focus{}), mdt::Error::ok);
  EXPECT_EQ(code(ViewSpec::kMinZoom, Focus{}), mdt::Error::ok);
  EXPECT_EQ(code(ViewSpec::kMaxZoom, Focus{4.0, 2.0, 0.0}), mdt::Error::ok);  // the box's corner
  const double bad_zooms[] = {0.0, -1.0, nan, 0.5 * ViewSpec::kMinZoom, 2 * ViewSpec::kMaxZoom, INFINITY};
  for (double z : bad_zooms) EXPECT_EQ(code(z, Focus{}), mdt::Error::invalid_argument) << z;
  EXPECT_EQ(code(2, Focus{4.5, std::nullopt, std::nullopt}), mdt::Error::invalid_argument);
  EXPECT_EQ(code(2, Focus{std::nullopt, -0.1, std::nullopt}), mdt::Error::invalid_argument);
  EXPECT_EQ(code(2, Focus{std::nullopt, std::nullopt, nan}), mdt::Error::invalid_argument);
}

// The integral of the thickness over the 12 triangles equals the box volume times S^2
// (notes 2.2 item 8), for axis, diagonal and generic views and non-cubic boxes.
TEST(BoxTemplate, ThicknessIntegralIsVolume) {
  const double views[][2] = {{0, 0}, {90, 0}, {45, 0}, {45, 35.26438968}, {-120, -50}, {200, 75}, {30, 20}, {0, 90}};
  const Vec3 extents[] = {{1, 1, 1}, {3, 1, 0.5}, {0.25, 2, 7}};
  for (const auto& v : views) {
    const Camera c = make(v[0], v[1]);
    for (const Vec3& L : extents) {
      const BoxTemplate t = make_box_template(c, L);
      double integral = 0;
      for (std::size_t tri = 0; tri < 12; ++tri) {
        const int i0 = kBoxTriangles[tri * 3], i1 = kBoxTriangles[tri * 3 + 1], i2 = kBoxTriangles[tri * 3 + 2];
        const auto& a = t.offset[i0];
        const auto& b = t.offset[i1];
        const auto& cc = t.offset[i2];
        const double area = 0.5 * std::fabs((b[0] - a[0]) * (cc[1] - a[1]) - (b[1] - a[1]) * (cc[0] - a[0]));
        integral += area * (t.thickness[i0] + t.thickness[i1] + t.thickness[i2]) / 3;
      }
      const double s = c.pixels_per_unit();
      EXPECT_NEAR(integral / (L[0] * L[1] * L[2] * s * s), 1.0, 1e-9) << "view " << v[0] << "," << v[1];
    }
  }
}

// At random screen points, the interpolated thickness equals the exact chord of the ray.
TEST(BoxTemplate, InterpolatedThicknessIsExactChord) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> U(0, 1);
  const double views[][2] = {{30, 20}, {-120, -50}, {45, 35.26438968}, {200, 75}, {10, -5}};
  for (const auto& v : views) {
    const Camera c = make(v[0], v[1], {6, 6, 6});
    const Vec3 lo{1, 2, 0.5}, hi{3.5, 3, 4};
    const BoxTemplate t = make_box_template(c, {hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]});
    Vec3 nearc;
    for (int m = 0; m < 3; ++m) nearc[m] = t.near_side[m] ? hi[m] : lo[m];
    const auto n = c.project_index(nearc);
    int inside = 0;
    for (int k = 0; k < 2000; ++k) {
      const double sx = U(rng) * 64, sy = U(rng) * 64;
      double tri_t = -1;
      for (std::size_t tri = 0; tri < 12 && tri_t < 0; ++tri) {
        const int idx[3] = {kBoxTriangles[tri * 3], kBoxTriangles[tri * 3 + 1], kBoxTriangles[tri * 3 + 2]};
        double px[3], py[3];
        for (int q = 0; q < 3; ++q) {
          px[q] = n[0] + t.offset[idx[q]][0];
          py[q] = n[1] + t.offset[idx[q]][1];
        }
        const double den = (py[1] - py[2]) * (px[0] - px[2]) + (px[2] - px[1]) * (py[0] - py[2]);
        if (std::fabs(den) < 1e-12) continue;
        const double w0 = ((py[1] - py[2]) * (sx - px[2]) + (px[2] - px[1]) * (sy - py[2])) / den;
        const double w1 = ((py[2] - py[0]) * (sx - px[2]) + (px[0] - px[2]) * (sy - py[2])) / den;
        const double w2 = 1 - w0 - w1;
        if (w0 < -1e-12 || w1 < -1e-12 || w2 < -1e-12) continue;
        tri_t = w0 * t.thickness[idx[0]] + w1 * t.thickness[idx[1]] + w2 * t.thickness[idx[2]];
      }
      Vec3 o, d;
      c.ray(sx, sy, o, d);
      double t0, t1, exact = 0;
      if (render_test::slab(o, d, c.to_world(lo), c.to_world(hi), t0, t1)) exact = t1 - t0;
      if (tri_t < 0) {
        EXPECT_NEAR(exact, 0, 1e-9);
      } else {
        ++inside;
        EXPECT_NEAR(tri_t, exact, 1e-9 * t.plateau) << "view " << v[0] << "," << v[1];
      }
    }
    EXPECT_GT(inside, 50);
  }
}
