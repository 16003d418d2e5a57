// Rendering .mdt files through mdt::traverse (synthetic volumes encoded in memory).
#include <gtest/gtest.h>

#include <cmath>

#include "mdt/codec.hpp"
#include "mdt/synth.hpp"
#include "mdt/traversal.hpp"
#include "mdtrender/file_render.hpp"
#include "mdtrender/grid_source.hpp"
#include "mdtrender/image_difference.hpp"
#include "render_reference.hpp"

using namespace mdtrender;
using render_test::diff8;

namespace {

struct File {
  std::vector<uint8_t> bytes;
  mdt::Reader reader;
};

class FileRenderTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto r = Renderer::create();
    ASSERT_TRUE(r.is_ok()) << r.status().to_string();
    renderer_ = std::make_unique<Renderer>(std::move(r.value()));
  }
  static void TearDownTestSuite() { renderer_.reset(); }

  static mdt::Volume synth(mdt::SynthKind kind, std::vector<uint64_t> dims) {
    mdt::SynthOptions o;
    o.dims = std::move(dims);
    auto v = mdt::synthesize(kind, o);
    EXPECT_TRUE(v.is_ok()) << v.status().to_string();
    return std::move(v.value());
  }

  // Encodes into memory and opens a Reader over it (nullptr + skip message if unsupported).
  static std::unique_ptr<File> encode(const mdt::Volume& v, mdt::EncodeOptions opt) {
    auto e = mdt::encode(v, opt);
    EXPECT_TRUE(e.is_ok()) << e.status().to_string();
    if (!e) return nullptr;
    auto f = std::make_unique<File>();
    f->bytes = std::move(e->bytes);
    auto r = mdt::Reader::open_memory(f->bytes);
    EXPECT_TRUE(r.is_ok()) << r.status().to_string();
    if (!r) return nullptr;
    f->reader = std::move(r.value());
    return f;
  }

  static RenderResult render(mdt::Reader& reader, const RenderOptions& opt) {
    auto r = render_file(*renderer_, reader, opt);
    EXPECT_TRUE(r.is_ok()) << r.status().to_string();
    return r.is_ok() ? std::move(r.value()) : RenderResult{};
  }

  // Renders a with oa and b with ob under a's default transfer function (each file's own would
  // differ where their data ranges do): the 8-bit difference of the two images.
  static auto diff_under_tf_of_first(mdt::Reader& a, RenderOptions oa, mdt::Reader& b, RenderOptions ob) {
    const auto tf = default_tf_for_file(a.info(), oa.traversal);
    oa.tf = tf;
    ob.tf = tf;
    return diff8(render(a, oa).image, render(b, ob).image);
  }

  static std::vector<mdt::DrawNode> nodes_of(mdt::Reader& reader, const RenderOptions& opt) {
    auto cam = camera_for_file(reader.info(), opt.traversal, opt.view).value();
    mdt::TraversalOptions t = opt.traversal;
    t.view_dir = cam.view_dir_index();
    std::vector<mdt::DrawNode> out;
    auto st = mdt::traverse(reader, t, [&](const mdt::DrawNode& n) { out.push_back(n); });
    EXPECT_TRUE(st.is_ok()) << st.status().to_string();
    return out;
  }

  // The voxels [lo, hi) of a 3-D volume as constant unit boxes (the exact integrator's input).
  static std::vector<mdt::DrawNode> voxel_boxes(const mdt::Volume& v, std::array<uint64_t, 3> lo,
                                                std::array<uint64_t, 3> hi) {
    std::vector<mdt::DrawNode> boxes;
    for (uint64_t z = lo[2]; z < hi[2]; ++z)
      for (uint64_t y = lo[1]; y < hi[1]; ++y)
        for (uint64_t x = lo[0]; x < hi[0]; ++x) {
          mdt::DrawNode n;
          n.lo = {double(x), double(y), double(z)};
          n.hi = {double(x + 1), double(y + 1), double(z + 1)};
          n.corner.fill(static_cast<float>(v.get(x + v.dim(0) * (y + v.dim(1) * z))));
          n.constant = true;
          boxes.push_back(n);
        }
    return boxes;
  }

  static RenderOptions options(int size = 128, double az = 30, double el = 20) {
    RenderOptions o;
    o.view = {size, size, az, el};
    return o;
  }

  static std::unique_ptr<Renderer> renderer_;
};
std::unique_ptr<Renderer> FileRenderTest::renderer_;

}  // namespace

// The standard image (error 0, all the way down) of a lossless file equals the dense grid
// render: zero-error nodes are constant (mean) or exactly k-linear regions.
TEST_F(FileRenderTest, StandardImageMatchesDenseGrid) {
  const auto v = synth(mdt::SynthKind::blobs, {24, 20, 16});
  for (mdt::Model model : {mdt::Model::voxel_mean, mdt::Model::cell_linear}) {
    auto f = encode(v, mdt::EncodeOptions::lossless(model));
    ASSERT_TRUE(f);
    const auto opt = options(128, 30, 20);
    const auto r = render(f->reader, opt);
    const auto cam = camera_for_file(f->reader.info(), opt.traversal, opt.view).value();
    const auto tf = default_tf_for_file(f->reader.info(), opt.traversal);
    ASSERT_TRUE(renderer_->begin_frame(cam, tf).is_ok());
    ASSERT_TRUE(for_each_grid_box(v, model, cam.view_dir_index(), [&](const mdt::DrawNode& n) { renderer_->draw(n); }).is_ok());
    const auto dense = renderer_->end_frame().value();
    const auto d = diff8(r.image, dense);
    EXPECT_GT(d.pixels, 1000u);
    EXPECT_LT(d.rms, model == mdt::Model::voxel_mean ? 0.05 : 0.5) << mdt::model_name(model);
    EXPECT_LE(d.max, model == mdt::Model::voxel_mean ? 1 : 4) << mdt::model_name(model);
    EXPECT_EQ(r.stats.file_bytes, f->reader.info().file_bytes);
    EXPECT_GT(r.stats.bytes_read, 0u);
  }
}

// The default transfer function's opacity scale: the imaged diagonal, or 4x the thinnest
// drawn extent where smaller. A cube and a region of an eighth of it keep the diagonal (a
// region looks as in the whole); a 2-D image or a one-sample slab gets 16 / 4 at its maximum,
// so it is drawn nearly opaque: the 2-D image's brightest pixel was 50 of 255 with the
// diagonal alone, now above 200.
TEST_F(FileRenderTest, DefaultTransferFunctionOpacityFollowsTheThinnestExtent) {
  const auto cube = encode(synth(mdt::SynthKind::blobs, {16, 16, 16}), mdt::EncodeOptions::lossless());
  ASSERT_TRUE(cube);
  const mdt::FileInfo& ci = cube->reader.info();
  auto tau_max = [](const mdt::FileInfo& info, const mdt::TraversalOptions& t) {
    return default_tf_for_file(info, t)(info.max).tau;
  };
  mdt::TraversalOptions t;
  EXPECT_FLOAT_EQ(tau_max(ci, t), static_cast<float>(16 / std::sqrt(3.0 * 16 * 16)));
  t.region = mdt::Region{{0, 8, 0}, {8, 16, 8}};
  EXPECT_FLOAT_EQ(tau_max(ci, t), static_cast<float>(16 / std::sqrt(3.0 * 16 * 16)));
  t.region = mdt::Region{{0, 0, 5}, {16, 16, 6}};  // one z sample
  EXPECT_FLOAT_EQ(tau_max(ci, t), 4.0f);
  const auto flat = encode(synth(mdt::SynthKind::blobs, {64, 64}), mdt::EncodeOptions::lossless());
  ASSERT_TRUE(flat);
  EXPECT_FLOAT_EQ(tau_max(flat->reader.info(), mdt::TraversalOptions{}), 4.0f);
  const auto r = render(flat->reader, options(128, 30, 20));
  float brightest = 0;
  for (std::size_t i = 0; i + 3 < r.image.rgba.size(); i += 4)
    brightest = std::max({brightest, r.image.rgba[i], r.image.rgba[i + 1], r.image.rgba[i + 2]});
  EXPECT_GT(brightest, 200.0f / 255.0f);
}

// mdt::traverse hands nodes back to front for views in all 8 octants (mixed node sizes).
TEST_F(FileRenderTest, TraverseOrderIsBackToFrontInAllOctants) {
  const auto v = synth(mdt::SynthKind::blobs, {14, 12, 10});
  for (mdt::Model model : {mdt::Model::voxel_mean, mdt::Model::cell_linear}) {
    auto f = encode(v, mdt::EncodeOptions::lossless(model));
    ASSERT_TRUE(f);
    for (double az : {45.0, 135.0, -45.0, -135.0}) {
      for (double el : {30.0, -30.0}) {
        auto opt = options(64, az, el);
        opt.traversal.error = 0.05;
        const auto nodes = nodes_of(f->reader, opt);
        ASSERT_GT(nodes.size(), 50u);
        const auto d = camera_for_file(f->reader.info(), opt.traversal, opt.view)->view_dir_index();
        EXPECT_EQ(render_test::back_to_front_violation(nodes, d), "")
            << mdt::model_name(model) << " az " << az << " el " << el;
      }
    }
  }
}

// Level of detail: a larger threshold draws fewer nodes and reads no more bytes; a max
// depth is respected.
TEST_F(FileRenderTest, LevelOfDetailDrawsFewerNodesAndReadsFewerBytes) {
  const auto v = synth(mdt::SynthKind::blobs, {48, 48, 48});
  auto f = encode(v, mdt::EncodeOptions::lossless());
  ASSERT_TRUE(f);
  auto opt = options(128);
  RenderStats prev;
  const auto standard = render(f->reader, opt);
  prev = standard.stats;
  // (bytes only drop once drawn nodes stop needing pages: error 4 draws top records only)
  for (double e : {0.05, 0.25, 1.0, 4.0}) {
    opt.traversal.error = e;
    const auto r = render(f->reader, opt);
    EXPECT_LT(r.stats.nodes_drawn, prev.nodes_drawn) << "error " << e;
    EXPECT_LE(r.stats.bytes_read, prev.bytes_read) << "error " << e;
    prev = r.stats;
  }
  EXPECT_LT(prev.bytes_read, standard.stats.bytes_read);
  opt.traversal.error = 0;
  opt.traversal.max_depth = 2;
  for (const auto& n : nodes_of(f->reader, opt)) EXPECT_LE(n.depth, 2);
  const auto shallow = render(f->reader, opt);
  EXPECT_LT(shallow.stats.nodes_drawn, standard.stats.nodes_drawn);
  EXPECT_LT(shallow.stats.bytes_read, standard.stats.bytes_read);
  EXPECT_EQ(shallow.stats.max_depth_used, 2);
  // A limit past the deepest nodes reports the root height (the samples' depth), not itself.
  opt.traversal.max_depth = f->reader.info().root_height + 3;
  EXPECT_EQ(render(f->reader, opt).stats.max_depth_used, f->reader.info().root_height);
}

// Page decodes on worker threads (TraversalOptions::threads) draw the same nodes in the same
// order with the same counters as one thread: thresholds, a depth limit, a region, coverage
// weighting, a cold and a warm (kept) page cache, cell and mean models.
TEST_F(FileRenderTest, TraversalThreadsDrawTheSameNodesInTheSameOrder) {
  const auto v = synth(mdt::SynthKind::blobs, {40, 36, 33});
  for (mdt::Model model : {mdt::Model::voxel_mean, mdt::Model::cell_linear}) {
    mdt::EncodeOptions eo = mdt::EncodeOptions::max_error(0.01, model);
    eo.page_height = 3;
    eo.record_height = 2;
    auto f = encode(v, eo);
    ASSERT_TRUE(f);
    ASSERT_GT(f->reader.info().pages, 40u);
    std::vector<mdt::TraversalOptions> cases(6);
    cases[1].error = 0.05;
    cases[2].error = 0.3;
    cases[3].max_depth = 5;  // height 1: below the records
    cases[4].region = mdt::Region{{5, 0, 9}, {30, 17, 33}};
    cases[4].error = 0.02;
    cases[4].view_dir = {0.3, -0.5, 0.8};
    cases[5].error = 0.02;
    cases[5].coverage_pixels = 4;
    cases[5].projected_pixels = [](const std::array<double, 3>& lo, const std::array<double, 3>& hi) {
      return (hi[0] - lo[0]) * (hi[1] - lo[1]);
    };
    auto same = [](const mdt::DrawNode& a, const mdt::DrawNode& b) {
      return a.lo == b.lo && a.hi == b.hi && a.corner == b.corner && a.constant == b.constant &&
             a.height == b.height && a.depth == b.depth && a.error == b.error && a.importance == b.importance;
    };
    for (std::size_t c = 0; c < cases.size(); ++c) {
      std::vector<mdt::DrawNode> one;
      auto r1 = mdt::Reader::open_memory(f->bytes);
      ASSERT_TRUE(r1.is_ok());
      auto s1 = mdt::traverse(*r1, cases[c], [&](const mdt::DrawNode& n) { one.push_back(n); });
      ASSERT_TRUE(s1.is_ok()) << s1.status().to_string();
      ASSERT_GT(s1->pages_decoded, 0u) << "case " << c;
      for (unsigned t : {2u, 3u, 0u}) {
        mdt::TraversalOptions o = cases[c];
        o.threads = t;
        auto rt = mdt::Reader::open_memory(f->bytes);
        ASSERT_TRUE(rt.is_ok());
        // A cold call (keep_page_cache false) keeps no page; the first warm call decodes them
        // all again and keeps them; the second decodes none.
        for (int pass = 0; pass < 3; ++pass) {
          const bool warm = pass == 2;
          o.keep_page_cache = pass > 0;
          std::vector<mdt::DrawNode> got;
          auto st = mdt::traverse(*rt, o, [&](const mdt::DrawNode& n) { got.push_back(n); });
          ASSERT_TRUE(st.is_ok()) << st.status().to_string();
          ASSERT_EQ(got.size(), one.size()) << "case " << c << " threads " << t;
          for (std::size_t i = 0; i < got.size(); ++i)
            ASSERT_TRUE(same(got[i], one[i])) << "case " << c << " threads " << t << " node " << i;
          EXPECT_EQ(st->nodes_visited, s1->nodes_visited) << "case " << c << " threads " << t;
          EXPECT_EQ(st->nodes_drawn, s1->nodes_drawn);
          EXPECT_EQ(st->bytes_read, warm ? 0u : s1->bytes_read) << "case " << c << " threads " << t;
          EXPECT_EQ(st->pages_decoded, warm ? 0u : s1->pages_decoded) << "case " << c << " threads " << t;
        }
      }
    }
  }
}

// Pixel coverage weighting (paper §5 item 3) with the camera's projected area, and the
// allowed-time option, reach traversal through render_file.
TEST_F(FileRenderTest, CoverageAndTimeBudget) {
  const auto v = synth(mdt::SynthKind::blobs, {48, 48, 48});
  auto f = encode(v, mdt::EncodeOptions::lossless());
  ASSERT_TRUE(f);
  auto opt = options(64);
  opt.traversal.error = 0.05;
  const auto plain = render(f->reader, opt);
  opt.traversal.coverage_pixels = 16;
  const auto weighted = render(f->reader, opt);
  EXPECT_LT(weighted.stats.nodes_drawn, plain.stats.nodes_drawn);
  opt = options(64);
  opt.traversal.time_budget_ms = 10;
  opt.traversal.cost_per_node_ms = 0.01;  // at most ~1000 nodes
  const auto budget = render(f->reader, opt);
  EXPECT_GE(budget.stats.max_depth_used, 0);
  EXPECT_LE(budget.stats.nodes_drawn, 1000u);
}

// Region restrict: traversal only draws nodes meeting the region, the renderer clips them to
// it, and the image equals the dense render of the sub-volume's boxes.
TEST_F(FileRenderTest, RegionRestrictOnlyDrawsInside) {
  const auto v = synth(mdt::SynthKind::blobs, {32, 32, 32});
  auto f = encode(v, mdt::EncodeOptions::lossless());
  ASSERT_TRUE(f);
  auto opt = options(128);
  auto region = mdt::Region::parse("4:20,8:30,0:16", 3);
  ASSERT_TRUE(region.is_ok()) << region.status().to_string();
  opt.traversal.region = region.value();
  const auto nodes = nodes_of(f->reader, opt);
  ASSERT_FALSE(nodes.empty());
  for (const auto& n : nodes) {
    for (int m = 0; m < 3; ++m) {
      EXPECT_LT(n.lo[m], static_cast<double>(region->hi[m]));
      EXPECT_GT(n.hi[m], static_cast<double>(region->lo[m]));
    }
  }
  const auto r = render(f->reader, opt);
  const auto full = render(f->reader, options(128));
  EXPECT_LT(r.stats.nodes_drawn, full.stats.nodes_drawn);
  // Reference: the constant voxels of the region, drawn by the exact CPU integrator.
  const auto boxes = voxel_boxes(v, {4, 8, 0}, {20, 30, 16});
  const auto cam = camera_for_file(f->reader.info(), opt.traversal, opt.view).value();
  const auto ref = render_test::integrate_constant_boxes(cam, default_tf_for_file(f->reader.info(), opt.traversal), boxes);
  const auto d = diff8(r.image, ref);
  EXPECT_LE(d.max, 1);
  EXPECT_LT(d.rms, 0.05);
  // Fitted to the region (--fit region): the camera fits the region's box, the region's
  // centre lands on the image centre, and the image still matches the exact integrator.
  opt.fit_to_region = true;
  const auto fcam = camera_for_file(f->reader.info(), opt).value();
  const auto box_cam = Camera::orthographic(opt.view, {4, 8, 0}, {20, 30, 16}, {1, 1, 1}).value();
  EXPECT_DOUBLE_EQ(fcam.pixels_per_unit(), box_cam.pixels_per_unit());
  EXPECT_GT(fcam.pixels_per_unit(), 1.3 * cam.pixels_per_unit());
  EXPECT_NEAR(fcam.project_index({12, 19, 8})[0], 64, 1e-9);
  EXPECT_NEAR(fcam.project_index({12, 19, 8})[1], 64, 1e-9);
  const auto rf = render(f->reader, opt);
  EXPECT_EQ(rf.stats.nodes_drawn, r.stats.nodes_drawn);
  const auto reff = render_test::integrate_constant_boxes(fcam, default_tf_for_file(f->reader.info(), opt.traversal), boxes);
  const auto df = diff8(rf.image, reff);
  EXPECT_GT(df.pixels, d.pixels);
  EXPECT_LE(df.max, 1);
  EXPECT_LT(df.rms, 0.05);
  // Without a region the fit is the whole domain.
  RenderOptions whole = options(128);
  whole.fit_to_region = true;
  EXPECT_DOUBLE_EQ(camera_for_file(f->reader.info(), whole)->pixels_per_unit(),
                   camera_for_file(f->reader.info(), whole.traversal, whole.view)->pixels_per_unit());
}

// Zoom and focus (paper §5 item 8, clipping): a close-up of one corner draws what the exact
// integrator draws through the same camera, while the traversal skips the nodes off the
// image, so it decodes fewer pages and reads fewer bytes than the whole view.
TEST_F(FileRenderTest, ZoomClipsAndDecodesOnlyWhatIsDrawn) {
  const auto v = synth(mdt::SynthKind::blobs, {24, 24, 24});
  auto eo = mdt::EncodeOptions::lossless();
  eo.record_height = 3;
  eo.page_height = 3;  // pages of 8^3 on the centred lattice: 4 per axis (4 + 8 + 8 + 4 samples)
  auto f = encode(v, eo);
  ASSERT_TRUE(f);
  auto opt = options(96);
  const auto full = render(f->reader, opt);
  opt.view.zoom = 3;
  opt.view.focus = {5.0, 6.0, 4.0};
  const auto r = render(f->reader, opt);
  EXPECT_LT(r.stats.nodes_visited, full.stats.nodes_visited);
  EXPECT_LT(r.stats.nodes_drawn, full.stats.nodes_drawn);
  EXPECT_LT(r.stats.pages_decoded, full.stats.pages_decoded);
  EXPECT_LT(r.stats.bytes_read, full.stats.bytes_read);
  ASSERT_EQ(f->reader.info().pages, 64u);
  EXPECT_EQ(full.stats.pages_decoded, 64u);
  const auto boxes = voxel_boxes(v, {0, 0, 0}, {24, 24, 24});
  const auto cam = camera_for_file(f->reader.info(), opt.traversal, opt.view).value();
  EXPECT_NEAR(cam.project_index({5, 6, 4})[0], 48, 1e-9);
  const auto ref = render_test::integrate_constant_boxes(cam, default_tf_for_file(f->reader.info(), opt.traversal), boxes);
  const auto d = diff8(r.image, ref);
  EXPECT_GT(d.pixels, 96u * 96u / 2);  // the close-up fills most of the image
  EXPECT_LE(d.max, 1);
  EXPECT_LT(d.rms, 0.05);
  // Zoom 1 about the domain centre is the default view, pixel for pixel.
  opt.view.zoom = 1;
  opt.view.focus = {12.0, 12.0, 12.0};
  const auto same = render(f->reader, opt);
  EXPECT_EQ(same.image.rgba, full.image.rgba);
  // A focus outside the domain fails cleanly.
  opt.view.focus = {12.0, 25.0, 12.0};
  EXPECT_EQ(render_file(*renderer_, f->reader, opt).code(), mdt::Error::invalid_argument);
}

// A 4-D file rendered with slice t=K equals the render of the extracted 3-D volume.
TEST_F(FileRenderTest, SliceOf4dEqualsExtracted3d) {
  const auto v4 = synth(mdt::SynthKind::blobs4d, {20, 18, 16, 6});
  const uint64_t K = 3, n3 = 20 * 18 * 16;
  const uint64_t dims3[3] = {20, 18, 16};
  auto v3 = mdt::Volume::create(v4.type(), dims3).value();
  for (uint64_t i = 0; i < n3; ++i) v3.set(i, v4.get(i + K * n3));
  auto f4 = encode(v4, mdt::EncodeOptions::lossless());
  auto f3 = encode(v3, mdt::EncodeOptions::lossless());
  ASSERT_TRUE(f4 && f3);
  auto opt4 = options(128);
  ASSERT_TRUE(apply_slices(f4->reader.info(), {{3, K}}, opt4.traversal).is_ok());
  EXPECT_EQ(opt4.traversal.imaged_axes, (std::array<int, 3>{0, 1, 2}));
  // Same colours: the 3-D file's data range differs from the 4-D one, so one TF for both.
  const auto d = diff_under_tf_of_first(f4->reader, opt4, f3->reader, options(128));
  EXPECT_GT(d.pixels, 1000u);
  EXPECT_LE(d.max, 1);
  EXPECT_LT(d.rms, 0.05);
}

// A cell-model 3-D file sliced at z = K draws plane K: the render of that plane extracted as a
// 2-D cell file (whose flat third axis is drawn one unit thick). It drew the slab of cells
// between planes K and K+1, and at the last plane, past the cell domain, an empty image.
TEST_F(FileRenderTest, CellModelSliceDrawsItsPlaneUpToTheLast) {
  const auto v = synth(mdt::SynthKind::marschner_lobb, {16, 14, 12});
  auto f3 = encode(v, mdt::EncodeOptions::lossless(mdt::Model::cell_linear));
  ASSERT_TRUE(f3);
  for (uint64_t K : {uint64_t{0}, uint64_t{5}, uint64_t{11}}) {
    SCOPED_TRACE(K);
    const uint64_t dims2[2] = {16, 14};
    auto v2 = mdt::Volume::create(v.type(), dims2).value();
    for (uint64_t i = 0; i < 16 * 14; ++i) v2.set(i, v.get(i + K * 16 * 14));
    auto f2 = encode(v2, mdt::EncodeOptions::lossless(mdt::Model::cell_linear));
    ASSERT_TRUE(f2);
    auto o3 = options(96, 0, 0), o2 = options(96, 0, 0);  // looking along z
    ASSERT_TRUE(apply_slices(f3->reader.info(), {{2, K}}, o3.traversal).is_ok());
    EXPECT_EQ(o3.traversal.imaged_axes, (std::array<int, 3>{0, 1, 3}));  // z fixed, a flat axis imaged
    ASSERT_EQ(o3.traversal.fixed.size(), 1u);
    EXPECT_EQ(o3.traversal.fixed[0], (std::pair<int, uint64_t>{2, K}));
    const auto d = diff_under_tf_of_first(f3->reader, o3, f2->reader, o2);
    EXPECT_GT(d.pixels, 1000u);
    EXPECT_LE(d.max, 1);
  }
}

// f64 data of any magnitude draws as the same data scaled to 1 would: node values reach the
// transfer function in double (DrawNode::corner). They were float, so data near 1e-300
// became 0 and drew black. Scaling by a power of two is exact, and the default transfer
// function follows the file's range, so the images agree pixel for pixel.
TEST_F(FileRenderTest, TinyDoublesDrawAsTheirScaledData) {
  mdt::SynthOptions so;
  so.dims = {20, 18, 16};
  so.type = mdt::SampleType::f64;
  const auto v = mdt::synthesize(mdt::SynthKind::marschner_lobb, so).value();
  auto tiny = mdt::Volume::create(v.type(), v.dims()).value();
  for (uint64_t i = 0; i < v.sample_count(); ++i) tiny.set(i, v.get(i) * 0x1p-900);
  for (mdt::Model model : {mdt::Model::voxel_mean, mdt::Model::cell_linear}) {
    auto a = encode(v, mdt::EncodeOptions::lossless(model));
    auto b = encode(tiny, mdt::EncodeOptions::lossless(model));
    ASSERT_TRUE(a && b);
    const auto opt = options(96, 30, 20);
    const auto ra = render(a->reader, opt), rb = render(b->reader, opt);
    const auto d = diff8(ra.image, rb.image);
    EXPECT_GT(d.pixels, 1000u) << mdt::model_name(model);
    EXPECT_EQ(d.max, 0) << mdt::model_name(model);
    const auto na = nodes_of(a->reader, opt), nb = nodes_of(b->reader, opt);
    ASSERT_EQ(na.size(), nb.size());
    for (std::size_t i = 0; i < na.size(); ++i)
      for (int c = 0; c < 8; ++c) ASSERT_EQ(nb[i].corner[c], na[i].corner[c] * 0x1p-900) << i << " " << c;
  }
}

// Any positive spacing is legal in a file, but OpenGL draws in float32: a world extent
// outside [1e-30, 1e30] is refused with a message naming the axis (spacings of 1e-40 drew a
// black image, 5e-324 failed on a view direction of infinities); within it, the same image as
// spacing 1 (the view is fitted to the box).
TEST_F(FileRenderTest, SpacingsBeyondFloatRangeAreRefused) {
  mdt::FileInfo info;
  info.rank = 3;
  info.dims = {8, 8, 8};
  mdt::TraversalOptions t;
  ViewSpec view;
  for (const std::vector<double>& sp : std::vector<std::vector<double>>{{1, 5e-324, 1}, {1e-40, 1e-40, 1e-40}, {1e300, 1, 1}}) {
    info.spacing = sp;
    const auto c = camera_for_file(info, t, view);
    EXPECT_EQ(c.code(), mdt::Error::unsupported) << sp[0] << " " << sp[1];
    EXPECT_NE(c.status().message().find("world units"), std::string::npos) << c.status().message();
  }
  info.spacing = {1, 1, 1};
  const double ppu = camera_for_file(info, t, view)->pixels_per_unit();
  info.spacing = {1e-25, 1e-25, 1e-25};
  const auto small = camera_for_file(info, t, view);
  ASSERT_TRUE(small.is_ok()) << small.status().to_string();
  EXPECT_NEAR(small->pixels_per_unit() * 1e-25 / ppu, 1.0, 1e-9);
}

TEST_F(FileRenderTest, SliceArgumentsAreChecked) {
  mdt::FileInfo info;
  info.rank = 4;
  info.dims = {8, 8, 8, 5};
  mdt::TraversalOptions t;
  EXPECT_EQ(apply_slices(info, {{3, 5}}, t).code(), mdt::Error::invalid_argument);
  EXPECT_EQ(apply_slices(info, {{4, 0}}, t).code(), mdt::Error::invalid_argument);
  EXPECT_EQ(apply_slices(info, {{3, 1}, {3, 2}}, t).code(), mdt::Error::invalid_argument);
  ASSERT_TRUE(apply_slices(info, {{2, 4}}, t).is_ok());  // z fixed: image x, y, t
  EXPECT_EQ(t.imaged_axes, (std::array<int, 3>{0, 1, 3}));
  ASSERT_EQ(t.fixed.size(), 1u);
  EXPECT_EQ(t.fixed[0], (std::pair<int, uint64_t>{2, 4}));
  // No --slice: the fourth axis is drawn at its first index in the region (it drew t = 0,
  // outside a region of t 2:4, and so nothing).
  mdt::TraversalOptions tq;
  tq.region = mdt::Region{{0, 0, 0, 2}, {8, 8, 8, 4}};
  ASSERT_TRUE(apply_slices(info, {}, tq).is_ok());
  ASSERT_EQ(tq.fixed.size(), 1u);
  EXPECT_EQ(tq.fixed[0], (std::pair<int, uint64_t>{3, 2}));
  mdt::TraversalOptions tn;
  ASSERT_TRUE(apply_slices(info, {}, tn).is_ok());
  EXPECT_EQ(tn.fixed[0], (std::pair<int, uint64_t>{3, 0}));
  info.rank = 3;
  info.dims = {8, 8, 8};
  mdt::TraversalOptions t3;
  ASSERT_TRUE(apply_slices(info, {{2, 4}}, t3).is_ok());  // 3-D: a one-sample slab
  EXPECT_TRUE(t3.fixed.empty());
  ASSERT_TRUE(t3.region.has_value());
  EXPECT_EQ(t3.region->lo[2], 4u);
  EXPECT_EQ(t3.region->hi[2], 5u);
  // A slice outside the region's range on its axis used to give an empty slab (a black image
  // and status 0 from mdtrender); a fixed axis of a 4-D file likewise drew nothing.
  mdt::TraversalOptions tr;
  tr.region = mdt::Region{{0, 0, 2}, {8, 8, 3}};
  EXPECT_EQ(apply_slices(info, {{2, 1}}, tr).code(), mdt::Error::invalid_argument);
  ASSERT_TRUE(apply_slices(info, {{2, 2}}, tr).is_ok());
  EXPECT_EQ(tr.region->lo[2], 2u);
  EXPECT_EQ(tr.region->hi[2], 3u);
  info.rank = 4;
  info.dims = {8, 8, 8, 5};
  mdt::TraversalOptions t4;
  t4.region = mdt::Region{{0, 0, 0, 1}, {8, 8, 8, 3}};
  EXPECT_EQ(apply_slices(info, {{3, 4}}, t4).code(), mdt::Error::invalid_argument);
  EXPECT_TRUE(apply_slices(info, {{3, 2}}, t4).is_ok());
}

// --max-error that is not a power of two is itself tried: 0.1 ended the doubling scan at
// 0.0625, so no level could take a threshold above it.
TEST_F(FileRenderTest, SweepTriesItsMaxError) {
  const auto v = synth(mdt::SynthKind::blobs, {32, 32, 32});
  auto f = encode(v, mdt::EncodeOptions::lossless());
  ASSERT_TRUE(f);
  SweepOptions sw;
  sw.frames = 1;
  sw.bisection_steps = 2;
  sw.max_error = 0.1;
  auto levels = sweep(*renderer_, f->reader, options(64), sw);
  ASSERT_TRUE(levels.is_ok()) << levels.status().to_string();
  ASSERT_EQ(levels->size(), 5u);
  EXPECT_GT((*levels)[4].error, 0.0625);  // level 4's bounds are loose: 0.1 sigma meets them here
  EXPECT_LE((*levels)[4].error, 0.1);
  EXPECT_LE((*levels)[4].achieved_level, 4);
}

// The Table 3 sweep: level 0 is the standard image; each level's threshold reaches at most
// that level.
TEST_F(FileRenderTest, SweepFindsErrorLevels) {
  const auto v = synth(mdt::SynthKind::blobs, {32, 32, 32});
  auto f = encode(v, mdt::EncodeOptions::lossless());
  ASSERT_TRUE(f);
  SweepOptions sw;
  sw.frames = 1;
  sw.bisection_steps = 4;
  std::vector<double> shares;  // the progress callback's calls
  sw.progress = [&](double f) { shares.push_back(f); };
  auto levels = sweep(*renderer_, f->reader, options(96), sw);
  ASSERT_TRUE(levels.is_ok()) << levels.status().to_string();
  ASSERT_EQ(levels->size(), 5u);
  // Progress: more than a few calls, strictly increasing, within (0, 1], the last exactly 1.
  ASSERT_GT(shares.size(), 10u);
  EXPECT_GT(shares.front(), 0);
  for (std::size_t i = 1; i < shares.size(); ++i) EXPECT_GT(shares[i], shares[i - 1]) << i;
  EXPECT_EQ(shares.back(), 1.0);
  EXPECT_EQ((*levels)[0].level, 0);
  EXPECT_EQ((*levels)[0].error, 0);
  EXPECT_EQ((*levels)[0].rme2, 0);
  EXPECT_EQ((*levels)[0].speedup, 1);
  for (int l = 1; l <= 4; ++l) {
    const auto& s = (*levels)[static_cast<std::size_t>(l)];
    EXPECT_EQ(s.level, l);
    EXPECT_LE(s.achieved_level, l);
    EXPECT_LE(s.rme2, kRme2Bound[static_cast<std::size_t>(l)]);
    EXPECT_LE(s.mae, kMaeBound[static_cast<std::size_t>(l)]);
    EXPECT_LE(s.nodes_drawn, (*levels)[0].nodes_drawn);
    EXPECT_LE(s.nodes_visited, (*levels)[0].nodes_visited);
    EXPECT_LE(s.triangles, 12 * s.nodes_drawn);  // 4 per constant box, 12 per k-linear box
    EXPECT_GE(s.triangles, 4 * (s.nodes_drawn > 0));
    EXPECT_GT(s.fragments, 0u);
    // The fill floor is the calibration applied to this level's fragments.
    EXPECT_NEAR(s.fill_floor_ms, s.frame_fixed_ms + s.fragment_ns * 1e-6 * static_cast<double>(s.fragments),
                1e-9 * (1 + s.fill_floor_ms));
  }
  EXPECT_GE((*levels)[0].fragment_ns, 0);  // a timing: only its sign is a property
  EXPECT_GT((*levels)[0].fragments, (*levels)[4].fragments);
  EXPECT_GT((*levels)[4].error, 0);
  EXPECT_LT((*levels)[4].nodes_drawn, (*levels)[0].nodes_drawn);
}

TEST_F(FileRenderTest, CorruptFileFailsCleanly) {
  const auto v = synth(mdt::SynthKind::blobs, {16, 16, 16});
  auto e = mdt::encode(v, mdt::EncodeOptions::lossless());
  ASSERT_TRUE(e.is_ok());
  int failures = 0;
  for (std::size_t pos : {std::size_t{0}, std::size_t{20}, e->bytes.size() / 2, e->bytes.size() - 3}) {
    auto bytes = e->bytes;
    bytes[pos] ^= 0x5a;
    auto r = mdt::Reader::open_memory(bytes);
    if (!r) {
      ++failures;
      EXPECT_FALSE(r.status().to_string().empty());
      continue;
    }
    auto img = render_file(*renderer_, r.value(), options(32));
    if (!img) ++failures;
  }
  EXPECT_EQ(failures, 4);
}
