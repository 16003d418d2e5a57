// Caller-supplied parameters of the public API are checked: a bad Region, option or Reader is
// an invalid_argument naming the problem, never a crash, a silent rewrite or a silent default.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <limits>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "mdt/mdt.hpp"

namespace {

using mdt::Error;
using mdt::Region;
using mdt::SampleType;
using mdt::Volume;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

Volume blobs(std::vector<uint64_t> dims) {
  mdt::SynthOptions o;
  o.dims = std::move(dims);
  o.type = SampleType::u8;
  auto v = mdt::synthesize(mdt::SynthKind::blobs, o);
  EXPECT_TRUE(v.is_ok()) << v.status().to_string();
  return std::move(v.value());
}

std::vector<uint8_t> encoded(std::vector<uint64_t> dims) {
  auto e = mdt::encode(blobs(std::move(dims)), mdt::EncodeOptions::lossless());
  EXPECT_TRUE(e.is_ok()) << e.status().to_string();
  return e.is_ok() ? std::move(e->bytes) : std::vector<uint8_t>{};
}

// A Status or Result: code and message.
template <class S>
::testing::AssertionResult refused(const S& s, const std::string& words) {
  const mdt::Status st = [&] {
    if constexpr (std::is_same_v<S, mdt::Status>) return s;
    else return s.status();
  }();
  if (st.code() != Error::invalid_argument)
    return ::testing::AssertionFailure() << "expected invalid_argument, got " << st.to_string();
  if (st.message().find(words) == std::string::npos)
    return ::testing::AssertionFailure() << "message '" << st.message() << "' lacks '" << words << "'";
  return ::testing::AssertionSuccess();
}

mdt::Result<mdt::TraversalStats> traverse(mdt::Reader& r, const mdt::TraversalOptions& o) {
  return mdt::traverse(r, o, [](const mdt::DrawNode&) {});
}

// A Result made from an ok Status holds no value: it is an error that says so. It was neither
// (is_ok() false, code() Error::ok, status() ok), so a caller's `if (!r) return r.status();`
// passed an ok Status on for a value that was never there.
TEST(ApiResult, MadeFromAnOkStatusIsAnError) {
  const mdt::Result<int> r = mdt::Status::ok();
  EXPECT_FALSE(r.is_ok());
  EXPECT_EQ(r.code(), Error::invalid_argument);
  EXPECT_FALSE(r.status().is_ok());
  EXPECT_NE(r.status().message().find("ok Status"), std::string::npos) << r.status().to_string();
  const mdt::Result<int> e = mdt::Status(Error::truncated, "short");
  EXPECT_EQ(e.code(), Error::truncated);
  EXPECT_EQ(e.status().message(), "short");
  const mdt::Result<int> v = 7;
  ASSERT_TRUE(v.is_ok());
  EXPECT_EQ(*v, 7);
}

TEST(ApiRegion, LoAndHiOfDifferentLengthsAreRefusedEverywhere) {
  const Volume v = blobs({12, 10, 8});
  const auto bytes = encoded({12, 10, 8});
  auto r = mdt::Reader::open_memory(bytes);
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  const std::vector<Region> bad = {{{0, 0, 1}, {3, 3}}, {{1}, {}}, {{1}, {2, 3}}, {{}, {4}}};
  for (const Region& g : bad) {
    const std::string what = std::to_string(g.lo.size()) + " and " + std::to_string(g.hi.size());
    mdt::DecodeOptions d;
    d.region = g;
    EXPECT_TRUE(refused(r->decode(d), "lo and hi differ in length")) << what;
    mdt::TraversalOptions t;
    t.region = g;
    EXPECT_TRUE(refused(traverse(*r, t), "lo and hi differ in length")) << what;
    mdt::EncodeOptions e = mdt::EncodeOptions::lossless();
    e.region = g;
    EXPECT_TRUE(refused(mdt::encode(v, e), "lo and hi differ in length")) << what;
  }
}

TEST(ApiRegion, EncodeAndTraversalRefuseTheRegionsDecodeRefuses) {
  const Volume v = blobs({12, 10, 8});
  const auto bytes = encoded({12, 10, 8});
  auto r = mdt::Reader::open_memory(bytes);
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  const std::vector<std::pair<Region, std::string>> bad = {
      {{{2}, {2}}, "region x range 2:2 is empty"},
      {{{0, 5}, {12, 3}}, "region y range 5:3 is empty"},
      {{{0, 0, 0}, {12, 10, 9}}, "region z range 0:9 exceeds the extent 8"},
      {{{0, 0, 0, 0}, {1, 1, 1, 1}}, "region has 4 axes, the volume 3"},
  };
  for (const auto& [g, words] : bad) {
    mdt::DecodeOptions d;
    d.region = g;
    EXPECT_TRUE(refused(r->decode(d), words));
    mdt::TraversalOptions t;
    t.region = g;
    EXPECT_TRUE(refused(traverse(*r, t), words));
    mdt::EncodeOptions e = mdt::EncodeOptions::lossless();
    e.region = g;
    EXPECT_TRUE(refused(mdt::encode(v, e), words));
  }
  // A region of fewer axes than the volume, and the whole volume, are fine everywhere.
  for (const Region& g : {Region{{2}, {9}}, Region{{0, 0, 0}, {12, 10, 8}}, Region{}}) {
    mdt::DecodeOptions d;
    d.region = g;
    EXPECT_TRUE(r->decode(d).is_ok());
    mdt::TraversalOptions t;
    t.region = g;
    EXPECT_TRUE(traverse(*r, t).is_ok());
    mdt::EncodeOptions e = mdt::EncodeOptions::lossless();
    e.region = g;
    EXPECT_TRUE(mdt::encode(v, e).is_ok());
  }
}

TEST(ApiReader, UnopenedAndMovedFromReadersFailCleanly) {
  const auto bytes = encoded({8, 8, 8});
  auto opened = mdt::Reader::open_memory(bytes);
  ASSERT_TRUE(opened.is_ok()) << opened.status().to_string();
  mdt::Reader moved_to = std::move(opened.value());
  mdt::Reader unopened;
  for (mdt::Reader* r : {&unopened, &opened.value()}) {
    EXPECT_FALSE(r->is_open());
    EXPECT_TRUE(refused(r->decode(), "the reader has no open file"));
    EXPECT_TRUE(refused(traverse(*r, {}), "the reader has no open file"));
    EXPECT_EQ(r->info().rank, 0);
    EXPECT_TRUE(r->info().dims.empty());
    EXPECT_TRUE(r->page_stats().empty());
    EXPECT_EQ(r->stats().bytes_read, 0u);
    r->reset_stats();
  }
  // The Reader moved to works.
  EXPECT_TRUE(moved_to.is_open());
  EXPECT_EQ(moved_to.info().rank, 3);
  EXPECT_TRUE(moved_to.decode().is_ok());
  // Move-assigning an open reader into an unopened one opens it.
  unopened = std::move(moved_to);
  EXPECT_TRUE(unopened.decode().is_ok());
}

TEST(ApiFixed, RepeatedAxesAndIndicesOutsideTheRegionAreRefused) {
  const auto bytes = encoded({10, 9, 8, 5});
  auto r = mdt::Reader::open_memory(bytes);
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  {
    mdt::DecodeOptions d;
    d.fixed = {{0, 1}, {0, 2}};
    EXPECT_TRUE(refused(r->decode(d), "axis 0 is fixed twice"));
    d.fixed = {{3, 4}};
    d.region = Region{{0, 0, 0, 1}, {10, 9, 8, 3}};
    EXPECT_TRUE(refused(r->decode(d), "index 4 is outside the region range 1:3 of axis 3"));
    d.fixed = {{3, 7}};  // outside the volume
    EXPECT_TRUE(refused(r->decode(d), "outside the volume"));
    d.fixed = {{3, 2}};  // inside the region: fine
    auto ok = r->decode(d);
    ASSERT_TRUE(ok.is_ok()) << ok.status().to_string();
    EXPECT_EQ(ok->dims(), (std::vector<uint64_t>{10, 9, 8}));
  }
  {
    mdt::TraversalOptions t;
    t.fixed = {{3, 1}, {3, 2}};
    EXPECT_TRUE(refused(traverse(*r, t), "axis 3 is fixed twice"));
    t.fixed = {{3, 4}};
    t.region = Region{{0, 0, 0, 1}, {10, 9, 8, 3}};
    EXPECT_TRUE(refused(traverse(*r, t), "index 4 is outside the region range 1:3 of axis 3"));
    t.fixed = {{3, 2}};
    EXPECT_TRUE(traverse(*r, t).is_ok());
    // An axis neither imaged nor fixed is taken at its first index in the region (it was
    // taken at 0, outside this region, and nothing was drawn).
    t.fixed.clear();
    uint64_t drawn = 0;
    auto st = mdt::traverse(*r, t, [&](const mdt::DrawNode&) { ++drawn; });
    ASSERT_TRUE(st.is_ok()) << st.status().to_string();
    EXPECT_GT(drawn, 0u);
  }
}

TEST(ApiTraversal, ImagedAxesMustBeDistinctAxesOfTheFile) {
  const auto four = encoded({6, 5, 4, 3});
  auto r4 = mdt::Reader::open_memory(four);
  ASSERT_TRUE(r4.is_ok()) << r4.status().to_string();
  // Axes 0..3 are the file's, 4..6 flat ones (a cell-model slice images one in its axis' place).
  for (const std::array<int, 3>& axes : {std::array<int, 3>{0, 1, 7}, std::array<int, 3>{-1, 1, 2},
                                         std::array<int, 3>{0, 1, 40}}) {
    mdt::TraversalOptions t;
    t.imaged_axes = axes;
    EXPECT_TRUE(refused(traverse(*r4, t), "is out of range")) << axes[0] << axes[1] << axes[2];
  }
  mdt::TraversalOptions t4;
  t4.imaged_axes = {0, 3, 3};
  EXPECT_TRUE(refused(traverse(*r4, t4), "is listed twice"));
  t4.imaged_axes = {1, 2, 3};
  EXPECT_TRUE(traverse(*r4, t4).is_ok());
  t4.imaged_axes = {0, 6, 2};  // a flat axis where 1 would be; axis 1 and 3 at their first index
  EXPECT_TRUE(traverse(*r4, t4).is_ok());
  t4.imaged_axes = {0, 4, 4};
  EXPECT_TRUE(refused(traverse(*r4, t4), "is listed twice"));

  // A file of fewer than 3 axes images the missing ones as flat (2..4 here), once each.
  const auto two = encoded({6, 5});
  auto r2 = mdt::Reader::open_memory(two);
  ASSERT_TRUE(r2.is_ok()) << r2.status().to_string();
  mdt::TraversalOptions t2;
  EXPECT_TRUE(traverse(*r2, t2).is_ok());
  t2.imaged_axes = {0, 2, 2};
  EXPECT_TRUE(refused(traverse(*r2, t2), "is listed twice"));
  t2.imaged_axes = {0, 1, 3};
  EXPECT_TRUE(traverse(*r2, t2).is_ok());
  t2.imaged_axes = {0, 1, 5};
  EXPECT_TRUE(refused(traverse(*r2, t2), "is out of range"));
}

TEST(ApiOptions, DecodeDepthAndThresholdAreChecked) {
  const auto bytes = encoded({8, 8, 8});
  auto r = mdt::Reader::open_memory(bytes);
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  mdt::DecodeOptions d;
  d.max_depth = -2;
  EXPECT_TRUE(refused(r->decode(d), "max depth must be >= 0 or -1"));
  mdt::EncodeOptions e = mdt::EncodeOptions::lossless();
  e.max_depth = -7;
  EXPECT_TRUE(refused(mdt::encode(blobs({8, 8, 8}), e), "max depth must be >= 0 or -1"));
  d.max_depth = -1;
  for (double bad : {kNaN, kInf, -kInf}) {
    d.error = bad;
    EXPECT_TRUE(refused(r->decode(d), "error threshold must be finite")) << bad;
  }
  for (double ok : {-1.0, -0.5, 0.0, 0.3}) {  // < 0: the file's own threshold
    d.error = ok;
    EXPECT_TRUE(r->decode(d).is_ok()) << ok;
  }
}

TEST(ApiOptions, TraversalBudgetsAndWeightsAreChecked) {
  const auto bytes = encoded({8, 8, 8});
  auto r = mdt::Reader::open_memory(bytes);
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  for (double bad : {kNaN, -1.0, kInf}) {
    mdt::TraversalOptions t;
    t.time_budget_ms = bad;
    EXPECT_TRUE(refused(traverse(*r, t), "time budget")) << bad;
    t = {};
    t.cost_per_node_ms = bad;
    EXPECT_TRUE(refused(traverse(*r, t), "cost per node")) << bad;
    t = {};
    t.coverage_pixels = bad;
    EXPECT_TRUE(refused(traverse(*r, t), "coverage")) << bad;
    t = {};
    t.error = bad;
    EXPECT_TRUE(refused(traverse(*r, t), "error threshold")) << bad;
  }
  mdt::TraversalOptions t;
  t.max_depth = -2;
  EXPECT_TRUE(refused(traverse(*r, t), "max depth must be >= 0 or -1"));
  // A view direction that is not finite (negative components are directions, not errors),
  // and an empty draw callback (it threw std::bad_function_call, an abort).
  for (double bad : {kNaN, kInf, -kInf}) {
    t = {};
    t.view_dir = {0, bad, 1};
    EXPECT_TRUE(refused(traverse(*r, t), "view direction must be finite")) << bad;
  }
  t = {};
  t.view_dir = {-1, 0.5, -2};
  EXPECT_TRUE(traverse(*r, t).is_ok());
  EXPECT_TRUE(refused(mdt::traverse(*r, {}, nullptr), "the draw callback is empty"));
  t = {};
  t.time_budget_ms = 5;
  t.cost_per_node_ms = 0.001;
  t.coverage_pixels = 2;
  // Coverage weighting without the projected area it needs was silently off.
  EXPECT_TRUE(refused(traverse(*r, t), "coverage pixels need projected_pixels"));
  t.projected_pixels = [](const std::array<double, 3>& lo, const std::array<double, 3>& hi) {
    return (hi[0] - lo[0]) * (hi[1] - lo[1]);
  };
  EXPECT_TRUE(traverse(*r, t).is_ok());
}

// Result's operator* works on temporaries and const results as value() does (it had only the
// lvalue form: `return *mdt::synthesize(k, so);` did not compile).
TEST(ApiOptions, ResultDereferencesLikeValue) {
  auto make = [] { return mdt::Result<std::vector<int>>(std::vector<int>{1, 2, 3}); };
  const std::vector<int> moved = *make();
  EXPECT_EQ(moved.size(), 3u);
  const mdt::Result<std::vector<int>> c = make();
  const std::vector<int>& ref = *c;
  EXPECT_EQ(&ref, &c.value());
  mdt::Result<std::vector<int>> m = make();
  std::vector<int> taken = *std::move(m);
  EXPECT_EQ(taken, (std::vector<int>{1, 2, 3}));
}

TEST(ApiOptions, EncoderLevelsMustBeInTheirRange) {
  const Volume v = blobs({8, 8, 8});
  {
    // Clusters of 125 are the cell model's (the CLI's --cluster is a usage error without it).
    mdt::EncodeOptions e = mdt::EncodeOptions::lossless();
    e.cluster = 125;
    EXPECT_TRUE(refused(mdt::encode(v, e), "cluster 125 applies to the cell-linear model only"));
    e.model = mdt::Model::cell_linear;
    EXPECT_TRUE(mdt::encode(v, e).is_ok());
  }
  for (int bad : {100, -100, 0, 23}) {
    mdt::EncodeOptions e = mdt::EncodeOptions::lossless();
    e.zstd_level = bad;
    EXPECT_TRUE(refused(mdt::encode(v, e), "zstd level must be 1..22")) << bad;
  }
  for (int bad : {10, -1}) {
    mdt::EncodeOptions e = mdt::EncodeOptions::lossless();
    e.zlib_level = bad;
    EXPECT_TRUE(refused(mdt::encode(v, e), "zlib level must be 0..9")) << bad;
  }
  mdt::EncodeOptions e = mdt::EncodeOptions::lossless();
  e.zstd_level = 22;
  e.zlib_level = 0;
  EXPECT_TRUE(mdt::encode(v, e).is_ok());
  // Each refusal names the one option that is wrong and its value (hunt 12: the heights shared
  // one message naming both, the LZMA preset and format version left the value out).
  auto with = [&](auto set) {
    mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
    set(o);
    return mdt::encode(v, o);
  };
  EXPECT_TRUE(refused(with([](auto& o) { o.page_height = 99; }), "page height must be 0..30 (0 = automatic), not 99"));
  EXPECT_TRUE(refused(with([](auto& o) { o.record_height = -1; }), "record height must be 0..30 (0 = automatic), not -1"));
  EXPECT_TRUE(refused(with([](auto& o) { o.lzma_preset = 10; }), "LZMA preset must be -1..9, not 10"));
  EXPECT_TRUE(refused(with([](auto& o) { o.format_version = 3; }), ", not 3"));
  auto r = mdt::Reader::open("");
  ASSERT_FALSE(r.is_ok());
  EXPECT_EQ(r.code(), mdt::Error::io_open);
  EXPECT_NE(r.status().message().find("the file name is empty"), std::string::npos) << r.status().to_string();
}

TEST(VolumeSpacing, WrongCountNonPositiveAndNonFiniteSpacingsAreRefused) {
  auto made = Volume::create(SampleType::u8, std::vector<uint64_t>{4, 3, 2});
  ASSERT_TRUE(made.is_ok());
  Volume v = std::move(made.value());
  const std::vector<double> unit{1, 1, 1};
  for (const std::vector<double>& bad : {std::vector<double>{2, 3}, std::vector<double>{2, 3, 4, 5},
                                         std::vector<double>{}, std::vector<double>{2, 0, -1},
                                         std::vector<double>{2, kNaN, 3}, std::vector<double>{2, kInf, 3},
                                         std::vector<double>{-kInf, 1, 1}}) {
    const mdt::Status st = v.set_spacing(bad);
    EXPECT_EQ(st.code(), Error::invalid_argument) << st.to_string();
    EXPECT_EQ(v.spacing(), unit) << "a refused spacing leaves the old one";
  }
  EXPECT_TRUE(refused(v.set_spacing({2, 3}), "spacing has 2 values, the volume 3 axes"));
  EXPECT_TRUE(refused(v.set_spacing({2, 0, -1}), "spacing of axis 1 is 0: a spacing must be positive and finite"));
  EXPECT_TRUE(refused(v.set_spacing({2, kNaN, 3}), "spacing of axis 1 is nan"));
  EXPECT_TRUE(refused(v.set_spacing({2, kInf, 3}), "spacing of axis 1 is inf"));
  EXPECT_TRUE(v.set_spacing({0.5, 2, 1e-300}).is_ok());
  EXPECT_EQ(v.spacing(), (std::vector<double>{0.5, 2, 1e-300}));
}

}  // namespace
