// GL renderer against closed forms and the independent CPU references (render_reference.hpp).
// Tolerances are in 8-bit levels after the one quantisation q = floor(255 v + 0.5):
//  - constant boxes, per-fragment exp: RMS < 0.05, max <= 1 (rounding only; notes 2.9 got
//    RMS 0.007-0.009, max 1)
//  - closed forms: |alpha - exact| < 2e-4 in float
//  - cell-trilinear boxes vs a fine ray march: the front/back-averaging approximation
//    (notes 2.8.3), bounds stated per test.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>

#include "mdtrender/grid_source.hpp"
#include "mdtrender/renderer.hpp"
#include "render_reference.hpp"

using namespace mdtrender;
using render_test::diff8;

namespace {

class RendererTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto r = Renderer::create();
    ASSERT_TRUE(r.is_ok()) << r.status().to_string();
    renderer_ = std::make_unique<Renderer>(std::move(r.value()));
  }
  static void TearDownTestSuite() { renderer_.reset(); }

  static FloatImage render(const Camera& cam, const TransferFunction& tf, const std::vector<mdt::DrawNode>& nodes,
                           OpacityMode mode = OpacityMode::per_fragment) {
    renderer_->set_opacity_mode(mode);
    EXPECT_TRUE(renderer_->begin_frame(cam, tf).is_ok());
    for (const auto& n : nodes) renderer_->draw(n);
    auto img = renderer_->end_frame();
    EXPECT_TRUE(img.is_ok()) << img.status().to_string();
    renderer_->set_opacity_mode(OpacityMode::per_fragment);
    return img.value();
  }

  static std::vector<mdt::DrawNode> grid_nodes(const mdt::Volume& v, mdt::Model m, const Camera& cam) {
    std::vector<mdt::DrawNode> out;
    EXPECT_TRUE(for_each_grid_box(v, m, cam.view_dir_index(), [&](const mdt::DrawNode& n) { out.push_back(n); }).is_ok());
    return out;
  }

  static Camera camera(const mdt::Volume& v, mdt::Model m, double az, double el, Vec3 sp = {1, 1, 1},
                       int w = 128, int h = 96) {
    Vec3 lo, hi;
    model_domain(m, {v.dim(0), v.dim(1), v.dim(2)}, lo, hi);
    return Camera::orthographic({w, h, az, el}, lo, hi, sp).value();
  }

  static mdt::DrawNode box(Vec3 lo, Vec3 hi, float value) {
    mdt::DrawNode n;
    n.lo = lo;
    n.hi = hi;
    n.corner.fill(value);
    n.constant = true;
    return n;
  }

  static const float* px(const FloatImage& img, int x, int y_gl) {  // y in GL (bottom-up) order
    return &img.rgba[(static_cast<std::size_t>(img.height - 1 - y_gl) * img.width + x) * 4];
  }

  static std::unique_ptr<Renderer> renderer_;
};
std::unique_ptr<Renderer> RendererTest::renderer_;

TransferFunction flat_tf(float r, float g, float b, float tau) {
  return TransferFunction::from_points({{0, {r, g, b, tau}}, {1, {r, g, b, tau}}}).value();
}

}  // namespace

TEST_F(RendererTest, DescribesLlvmpipe) {
  EXPECT_NE(renderer_->describe().find("llvmpipe"), std::string::npos) << renderer_->describe();
}

// One constant box seen along an axis: alpha = 1 - exp(-tau L_z) inside the footprint.
TEST_F(RendererTest, ConstantBoxAxisViewClosedForm) {
  const auto cam = Camera::orthographic({64, 48, 0, 0}, {0, 0, 0}, {4, 2, 3}, {1, 1, 1}).value();
  const auto tf = flat_tf(1.0f, 0.5f, 0.25f, 0.2f);
  const auto img = render(cam, tf, {box({0, 0, 0}, {4, 2, 3}, 0.5f)});
  const double a = 1 - std::exp(-0.2 * 3);
  const auto lo = cam.project_index({0, 0, 0}), hi = cam.project_index({4, 2, 0});
  int inside = 0, edge = 0;
  for (int y = 0; y < img.height; ++y) {
    for (int x = 0; x < img.width; ++x) {
      const double cx = x + 0.5, cy = y + 0.5;
      const bool in = cx > lo[0] + 0.01 && cx < hi[0] - 0.01 && cy > lo[1] + 0.01 && cy < hi[1] - 0.01;
      const bool out = cx < lo[0] - 0.01 || cx > hi[0] + 0.01 || cy < lo[1] - 0.01 || cy > hi[1] + 0.01;
      edge += !in && !out;
      const float* p = px(img, x, y);
      if (in) {
        ++inside;
        EXPECT_NEAR(p[3], a, 2e-4);
        EXPECT_NEAR(p[0], 1.0 * a, 2e-4);
        EXPECT_NEAR(p[1], 0.5 * a, 2e-4);
        EXPECT_NEAR(p[2], 0.25 * a, 2e-4);
      } else if (out) {
        EXPECT_EQ(p[3], 0.0f);
      }
    }
  }
  EXPECT_GT(inside, 1000);
  // The fill counter: the 12 triangles tile the footprint, so one fragment per covered pixel
  // (pixels whose centre lies on an edge may go either way).
  EXPECT_GE(renderer_->stats().fragments, static_cast<uint64_t>(inside));
  EXPECT_LE(renderer_->stats().fragments, static_cast<uint64_t>(inside + edge));
}

// A cube seen along its diagonal and in a generic view: per pixel, alpha equals
// 1 - exp(-tau * chord) with the exact chord of the pixel-centre ray.
TEST_F(RendererTest, ConstantBoxGenericViewsClosedForm) {
  // Includes views a hair off an axis, where one slab's crossings run off to ~1e9 lengths.
  for (auto [az, el] : {std::pair{45.0, 35.26438968}, std::pair{30.0, 20.0}, std::pair{-120.0, -50.0},
                        std::pair{1e-7, 0.0}, std::pair{90.0, 1e-5}, std::pair{0.3, -0.2}}) {
    const auto cam = Camera::orthographic({80, 80, az, el}, {0, 0, 0}, {2, 3, 1.5}, {1, 1, 1}).value();
    const float tau = 0.7f;
    const auto img = render(cam, flat_tf(1, 1, 1, tau), {box({0, 0, 0}, {2, 3, 1.5}, 0.5f)});
    double max_err = 0;
    uint64_t covered = 0;
    for (int y = 0; y < img.height; ++y) {
      for (int x = 0; x < img.width; ++x) {
        const double c = render_test::chord(cam, x, y, {0, 0, 0}, {2, 3, 1.5});
        max_err = std::max(max_err, std::fabs(px(img, x, y)[3] - (1 - std::exp(-tau * c))));
        covered += c > 0;
      }
    }
    EXPECT_LT(max_err, 2e-4) << "view " << az << "," << el;
    EXPECT_EQ(renderer_->stats().triangles, 4u);  // drawn by the silhouette path
    // One fragment per pixel whose centre ray crosses the box, up to the silhouette's pixels.
    const double f = static_cast<double>(renderer_->stats().fragments);
    EXPECT_NEAR(f, static_cast<double>(covered), 0.02 * static_cast<double>(covered)) << "view " << az << "," << el;
  }
}

// Linear boxes where the renderer's model is exact: (a) the scalar varies across the screen
// only, (b) tau is linear along the ray with constant colour (front/back mean is exact).
TEST_F(RendererTest, LinearBoxClosedForm) {
  const auto tf = TransferFunction::from_points({{0, {1, 1, 1, 0.1f}}, {1, {1, 1, 1, 0.5f}}}).value();
  const auto cam = Camera::orthographic({64, 64, 0, 0}, {0, 0, 0}, {4, 4, 2}, {1, 1, 1}).value();
  mdt::DrawNode n;
  n.lo = {0, 0, 0};
  n.hi = {4, 4, 2};
  for (int c = 0; c < 8; ++c) n.corner[static_cast<std::size_t>(c)] = (c & 1) ? 1.0f : 0.0f;  // s = x / 4
  auto img = render(cam, tf, {n});
  const auto lo = cam.project_index({0, 0, 0});
  const double s = cam.pixels_per_unit();
  int checked = 0;
  for (int y = 2; y < 62; ++y) {
    for (int x = 0; x < 64; ++x) {
      const double u = (x + 0.5 - lo[0]) / (4 * s);
      if (u < 0.005 || u > 0.995 || (y + 0.5 - lo[1]) / (4 * s) < 0.005 || (y + 0.5 - lo[1]) / (4 * s) > 0.995) continue;
      ++checked;
      EXPECT_NEAR(px(img, x, y)[3], 1 - std::exp(-(0.1 + 0.4 * u) * 2), 2e-4) << x << "," << y;
    }
  }
  EXPECT_GT(checked, 2000);
  // (b) s = 1 at the far face (z = 0, the eye is on +z), 0 at the near face.
  for (int c = 0; c < 8; ++c) n.corner[static_cast<std::size_t>(c)] = (c & 4) ? 0.0f : 1.0f;
  img = render(cam, tf, {n});
  EXPECT_NEAR(px(img, 32, 32)[3], 1 - std::exp(-0.5 * (0.1 + 0.5) * 2), 2e-4);
}

// Constant voxels (the mean model at full depth) against the exact per-box integrator.
TEST_F(RendererTest, ConstantGridMatchesExactIntegrator) {
  struct Case { uint64_t n[3]; Vec3 sp; double k, az, el; };
  const Case cases[] = {{{16, 16, 16}, {1, 1, 1}, 20, 30, 20},
                        {{16, 16, 16}, {1, 1, 1}, 1, -120, -50},
                        {{12, 10, 14}, {1, 1.5, 0.8}, 5, 200, 75}};
  for (const Case& c : cases) {
    const auto v = render_test::blobs(c.n[0], c.n[1], c.n[2]);
    const auto cam = camera(v, mdt::Model::voxel_mean, c.az, c.el, c.sp);
    const auto tf = render_test::blob_tf(c.k);
    const auto nodes = grid_nodes(v, mdt::Model::voxel_mean, cam);
    const auto gl = render(cam, tf, nodes);
    const auto ref = render_test::integrate_constant_boxes(cam, tf, nodes);
    const auto d = diff8(gl, ref);
    EXPECT_GT(d.pixels, 2000u);
    EXPECT_LT(d.rms, 0.05) << "k=" << c.k << " view " << c.az << "," << c.el;
    EXPECT_LE(d.max, 1) << "k=" << c.k << " view " << c.az << "," << c.el;
  }
}

// Gouraud alpha (per vertex) is visibly wrong at high opacity; per fragment is not (notes 2.8.1).
TEST_F(RendererTest, PerVertexOpacityIsWorseThanPerFragment) {
  const auto v = render_test::blobs(16, 16, 16);
  const auto cam = camera(v, mdt::Model::voxel_mean, 30, 20);
  const auto tf = render_test::blob_tf(20);
  const auto nodes = grid_nodes(v, mdt::Model::voxel_mean, cam);
  const auto ref = render_test::integrate_constant_boxes(cam, tf, nodes);
  const auto frag = diff8(render(cam, tf, nodes), ref);
  const auto vert = diff8(render(cam, tf, nodes, OpacityMode::per_vertex), ref);
  EXPECT_LT(frag.rms, 0.05);
  EXPECT_GT(vert.rms, 1.0);
  EXPECT_GT(vert.max, 5);
}

// Cell-trilinear boxes against a fine ray march (step 0.02 cell) of the trilinear field.
TEST_F(RendererTest, TrilinearGridMatchesRayMarch) {
  // Measured: 16^3 k=1 rms 0.89 max 6; 16^3 k=20 rms 2.04 max 14 (notes 2.9: 32^3 k=1
  // 0.46/3, 16^3 k=20 2.94/20).
  struct Case { uint64_t n; double k; double rms, max; };
  const Case cases[] = {{16, 1, 1.2, 8}, {16, 20, 3.0, 20}, {32, 1, 0.7, 5}};
  for (const Case& c : cases) {
    const auto v = render_test::blobs(c.n, c.n, c.n);
    const auto cam = camera(v, mdt::Model::cell_linear, 30, 20);
    const auto tf = render_test::blob_tf(c.k);
    const auto nodes = grid_nodes(v, mdt::Model::cell_linear, cam);
    const auto gl = render(cam, tf, nodes);
    const auto ref = render_test::march_trilinear(cam, tf, v, 0.02);
    const auto d = diff8(gl, ref);
    EXPECT_LT(d.rms, c.rms) << "k=" << c.k;
    EXPECT_LE(d.max, c.max) << "k=" << c.k;
    std::printf("trilinear %llu^3 k=%g: rms %.3f max %.0f over %llu px\n", static_cast<unsigned long long>(c.n), c.k, d.rms, d.max,
                static_cast<unsigned long long>(d.pixels));
  }
}

TEST_F(RendererTest, RendersAreBitIdentical) {
  const auto v = render_test::blobs(16, 16, 16);
  const auto cam = camera(v, mdt::Model::cell_linear, 30, 20);
  const auto tf = render_test::blob_tf(5);
  const auto nodes = grid_nodes(v, mdt::Model::cell_linear, cam);
  const auto a = render(cam, tf, nodes);
  const auto b = render(cam, tf, nodes);
  ASSERT_EQ(a.rgba.size(), b.rgba.size());
  EXPECT_EQ(std::memcmp(a.rgba.data(), b.rgba.data(), a.rgba.size() * sizeof(float)), 0);
  auto fresh = Renderer::create();
  ASSERT_TRUE(fresh.is_ok());
  ASSERT_TRUE(fresh->begin_frame(cam, tf).is_ok());
  for (const auto& n : nodes) fresh->draw(n);
  auto c = fresh->end_frame();
  ASSERT_TRUE(c.is_ok());
  EXPECT_EQ(std::memcmp(a.rgba.data(), c->rgba.data(), a.rgba.size() * sizeof(float)), 0);
}

// Frames over 2^27 pixels in whole 64-pixel tiles (2 GiB of float RGBA) are refused with
// invalid_argument before anything is allocated: OSMesa's 32-bit offsets crashed at 11585 x
// 11585 and 16384 x 8193. The renderer is usable afterwards.
TEST_F(RendererTest, FramesOverTwoGibibytesAreRefused) {
  const auto tf = render_test::blob_tf(5);
  for (const auto [w, h] : {std::pair{12000, 12000}, std::pair{11585, 11585}, std::pair{16384, 8193}}) {
    const auto big = Camera::orthographic({w, h, 0, 0}, {0, 0, 0}, {4, 4, 2}, {1, 1, 1});
    ASSERT_TRUE(big.is_ok());
    const mdt::Status st = renderer_->begin_frame(big.value(), tf);
    EXPECT_EQ(st.code(), mdt::Error::invalid_argument) << st.to_string();
    EXPECT_NE(st.message().find("2 GiB"), std::string::npos) << st.message();
  }
  const auto cam = Camera::orthographic({32, 32, 0, 0}, {0, 0, 0}, {4, 4, 2}, {1, 1, 1}).value();
  EXPECT_EQ(render(cam, tf, {}).width, 32);
}

// Compositing needs order: the same two boxes drawn front-to-back give a different (wrong)
// image; back-to-front matches the depth-sorted reference.
TEST_F(RendererTest, MisorderedPairGivesDifferentImage) {
  const auto cam = Camera::orthographic({64, 64, 20, 10}, {0, 0, 0}, {2, 2, 2}, {1, 1, 1}).value();
  const auto tf = TransferFunction::from_points({{0, {1, 0, 0, 2}}, {1, {0, 0, 1, 2}}}).value();
  // The eye is on +z: the box at z in [1, 2] is the near one.
  const auto far = box({0, 0, 0}, {2, 2, 1}, 0.0f), near = box({0, 0, 1}, {2, 2, 2}, 1.0f);
  const auto right = render(cam, tf, {far, near});
  const auto wrong = render(cam, tf, {near, far});
  const auto ref = render_test::integrate_constant_boxes(cam, tf, {far, near});
  EXPECT_LE(diff8(right, ref).max, 1);
  EXPECT_GT(diff8(wrong, ref).max, 50);
}

// Constant boxes go through the silhouette path and k-linear ones through the 7-region
// template, in separate batches: a frame that alternates them must still composite in call
// order. Three layers, far to near: constant, k-linear (corners equal up to 1e-6, so the same
// colour), constant; against the exact integrator of three constant boxes.
TEST_F(RendererTest, AlternatingBoxKindsKeepTheirOrder) {
  const auto cam = Camera::orthographic({64, 64, 20, 10}, {0, 0, 0}, {2, 2, 3}, {1, 1, 1}).value();
  const auto tf = TransferFunction::from_points({{0, {1, 0, 0, 1.5f}}, {1, {0, 0, 1, 1.5f}}}).value();
  const auto far = box({0, 0, 0}, {2, 2, 1}, 0.0f), near = box({0, 0, 2}, {2, 2, 3}, 1.0f);
  auto mid = box({0, 0, 1}, {2, 2, 2}, 0.5f);
  auto mid_linear = mid;
  mid_linear.constant = false;
  mid_linear.corner[7] = 0.5f + 1e-6f;
  const auto img = render(cam, tf, {far, mid_linear, near});
  EXPECT_EQ(renderer_->stats().batches, 3u);  // one per change of kind
  EXPECT_EQ(renderer_->stats().triangles, 4u + 12u + 4u);
  const auto ref = render_test::integrate_constant_boxes(cam, tf, {far, mid, near});
  EXPECT_LE(diff8(img, ref).max, 1);
  const auto wrong = render(cam, tf, {far, near, mid_linear});
  EXPECT_GT(diff8(wrong, ref).max, 20);
}

TEST_F(RendererTest, TransparentBoxesAreSkipped) {
  const auto cam = Camera::orthographic({32, 32, 30, 20}, {0, 0, 0}, {2, 1, 1}, {1, 1, 1}).value();
  const auto tf = TransferFunction::from_points({{0, {1, 1, 1, 0}}, {0.5, {1, 1, 1, 0}}, {1, {1, 1, 1, 1}}}).value();
  mdt::DrawNode lin;  // linear box whose corner values are all in the transparent range
  lin.lo = {1, 0, 0};
  lin.hi = {2, 1, 1};
  for (int c = 0; c < 8; ++c) lin.corner[static_cast<std::size_t>(c)] = 0.1f * static_cast<float>(c % 4);
  render(cam, tf, {box({0, 0, 0}, {1, 1, 1}, 0.2f), lin, box({1, 0, 0}, {2, 1, 1}, 0.9f)});
  EXPECT_EQ(renderer_->stats().boxes, 3u);
  EXPECT_EQ(renderer_->stats().boxes_transparent, 2u);
  EXPECT_EQ(renderer_->stats().triangles, 4u);  // the constant box: its silhouette hexagon
  EXPECT_GT(renderer_->stats().fragments, 0u);  // only the one drawn box: its footprint
  EXPECT_LT(renderer_->stats().fragments, 32u * 32u / 2);
}

// The grid source's order is back to front for views in all 8 octants: for every pair drawn
// i before j, no separating axis may put i in front of j unless another puts it behind.
TEST(GridSource, BackToFrontInAllOctants) {
  const auto v = render_test::blobs(5, 4, 3);
  for (double az : {45.0, 135.0, -45.0, -135.0}) {
    for (double el : {30.0, -30.0}) {
      const auto cam = Camera::orthographic({32, 32, az, el}, {0, 0, 0}, {5, 4, 3}, {1, 2, 1}).value();
      const Vec3 d = cam.view_dir_index();
      std::vector<mdt::DrawNode> nodes;
      ASSERT_TRUE(for_each_grid_box(v, mdt::Model::voxel_mean, d, [&](const mdt::DrawNode& n) { nodes.push_back(n); }).is_ok());
      ASSERT_EQ(nodes.size(), 60u);
      EXPECT_EQ(render_test::back_to_front_violation(nodes, d), "") << "az " << az << " el " << el;
      std::reverse(nodes.begin(), nodes.end());  // the checker does catch front-to-back
      EXPECT_NE(render_test::back_to_front_violation(nodes, d), "");
    }
  }
}
