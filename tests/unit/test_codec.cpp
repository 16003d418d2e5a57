// Encode/decode round trips, error guarantees, partial decode and bad input for .mdt.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <filesystem>
#include <fstream>
#include <random>
#include <thread>
#include <tuple>

#include "mdt/mdt.hpp"
#include "test_support.hpp"

namespace {

using mdt::Model;
using mdt::SampleType;
using mdt::Volume;

Volume make_blobs(SampleType t, std::vector<uint64_t> dims, uint64_t seed = 3) {
  mdt::SynthOptions o;
  o.dims = std::move(dims);
  o.type = t;
  o.seed = seed;
  auto v = mdt::synthesize(mdt::SynthKind::blobs, o);
  EXPECT_TRUE(v.is_ok()) << v.status().to_string();
  return std::move(v.value());
}

// The Marschner-Lobb test signal, float32: smooth, where unpruned pages pay.
Volume make_ml(std::vector<uint64_t> dims) {
  mdt::SynthOptions o;
  o.dims = std::move(dims);
  o.type = SampleType::f32;
  return mdt::synthesize(mdt::SynthKind::marschner_lobb, o).value();
}

// Independent check of the decoded samples: max abs and RMS error in long double.
struct Err { long double max = 0, rms = 0; };
Err compare(const Volume& a, const Volume& b) {
  EXPECT_EQ(a.sample_count(), b.sample_count());
  long double sse = 0, mx = 0;
  for (uint64_t i = 0; i < a.sample_count(); ++i) {
    const long double d = static_cast<long double>(a.get(i)) - static_cast<long double>(b.get(i));
    sse += d * d;
    mx = std::max(mx, std::fabs(d));
  }
  return {mx, std::sqrt(sse / static_cast<long double>(a.sample_count()))};
}

Volume decode_all(const std::vector<uint8_t>& bytes, mdt::DecodeOptions opt = {}) {
  auto r = mdt::Reader::open_memory(bytes);
  EXPECT_TRUE(r.is_ok()) << r.status().to_string();
  auto v = r->decode(opt);
  EXPECT_TRUE(v.is_ok()) << v.status().to_string();
  return std::move(v.value());
}

struct Case { Model model; SampleType type; std::vector<uint64_t> dims; };

class CodecRoundTrip : public ::testing::TestWithParam<Case> {};

TEST_P(CodecRoundTrip, LosslessIsBitExact) {
  const Case& c = GetParam();
  Volume v = make_blobs(c.type, c.dims);
  for (int H : {1, 2, 3}) {
    auto o = mdt::EncodeOptions::lossless(c.model);
    o.record_height = H;
    o.page_height = 3;
    auto e = mdt::encode(v, o);
    ASSERT_TRUE(e.is_ok()) << e.status().to_string();
    Volume d = decode_all(e->bytes);
    ASSERT_EQ(d.byte_size(), v.byte_size());
    EXPECT_EQ(0, std::memcmp(d.data(), v.data(), v.byte_size())) << "H=" << H;
    EXPECT_EQ(e->report.max_abs_error, 0.0);
    EXPECT_EQ(e->report.output_bytes, e->bytes.size());
    EXPECT_TRUE(mdt::check_memory(e->bytes).is_ok());
  }
}

// Importance weighting at threshold 0 (hunt 12): a node of importance 0 is a leaf whatever
// its error, so the file is not lossless; the encoder says so in its report, and check
// accepts the file it wrote (it held it to the lossless Min/Max rule: "corrupt_data").
// Samples of importance 1 stay exact.
TEST_P(CodecRoundTrip, ImportanceWeightedAtThresholdZeroPassesCheck) {
  const Case& c = GetParam();
  Volume v = make_blobs(c.type, c.dims);
  const mdt::VolumeStats st = mdt::compute_stats(v);
  const double mid = 0.5 * (st.min + st.max);
  auto o = mdt::EncodeOptions::lossless(c.model);
  o.page_height = 3;
  // 0 below the middle of the range, 1 from it on.
  o.importance = mdt::ImportanceFunction::from_points({{mid, 0.0}, {std::nextafter(mid, INFINITY), 1.0}}).value();
  auto e = mdt::encode(v, o);
  ASSERT_TRUE(e.is_ok()) << e.status().to_string();
  EXPECT_TRUE(mdt::check_memory(e->bytes).is_ok()) << mdt::check_memory(e->bytes).to_string();
  Volume d = decode_all(e->bytes);
  double worst = 0;
  for (uint64_t i = 0; i < v.sample_count(); ++i) worst = std::max(worst, std::fabs(d.get(i) - v.get(i)));
  EXPECT_EQ(e->report.max_abs_error, worst);
}

TEST_P(CodecRoundTrip, MaxNormBoundHoldsOnEverySample) {
  const Case& c = GetParam();
  Volume v = make_blobs(c.type, c.dims);
  const double sigma = mdt::compute_stats(v).stddev;
  for (double t : {0.01, 0.1, 0.5}) {
    auto o = mdt::EncodeOptions::max_error(t, c.model);
    o.page_height = 3;
    auto e = mdt::encode(v, o);
    ASSERT_TRUE(e.is_ok()) << e.status().to_string();
    Volume d = decode_all(e->bytes);
    const Err err = compare(v, d);
    EXPECT_LE(static_cast<double>(err.max), t * sigma) << "t=" << t;
    EXPECT_NEAR(static_cast<double>(err.max), e->report.max_abs_error, 1e-9 * (1 + sigma));
    EXPECT_NEAR(static_cast<double>(err.rms), e->report.rmse, 1e-9 * (1 + sigma));
  }
}

TEST_P(CodecRoundTrip, RmsBoundHolds) {
  const Case& c = GetParam();
  Volume v = make_blobs(c.type, c.dims);
  const double sigma = mdt::compute_stats(v).stddev;
  for (double t : {0.01, 0.1, 0.5}) {
    auto o = mdt::EncodeOptions::rms_error(t, c.model);
    o.page_height = 3;
    auto e = mdt::encode(v, o);
    ASSERT_TRUE(e.is_ok()) << e.status().to_string();
    Volume d = decode_all(e->bytes);
    const Err err = compare(v, d);
    EXPECT_LE(static_cast<double>(err.rms), t * sigma * (1 + 1e-12)) << "t=" << t;
    EXPECT_NEAR(static_cast<double>(err.rms), e->report.rmse, 1e-9 * (1 + sigma));
    EXPECT_NEAR(static_cast<double>(err.max), e->report.max_abs_error, 1e-9 * (1 + sigma));
  }
}

INSTANTIATE_TEST_SUITE_P(
    Models, CodecRoundTrip,
    ::testing::Values(Case{Model::voxel_mean, SampleType::u8, {23, 17, 9}},
                      Case{Model::voxel_mean, SampleType::f32, {16, 16, 16}},
                      Case{Model::voxel_mean, SampleType::i16, {5, 31, 2, 3}},
                      Case{Model::voxel_linear, SampleType::u8, {19, 20, 7}},
                      Case{Model::voxel_linear, SampleType::f64, {12, 9, 10}},
                      Case{Model::cell_linear, SampleType::u16, {13, 11, 17}},
                      Case{Model::cell_linear, SampleType::f32, {17, 17, 1}},
                      Case{Model::voxel_mean, SampleType::u8, {1, 1, 1}},
                      Case{Model::cell_linear, SampleType::u8, {2, 3}},
                      Case{Model::voxel_mean, SampleType::i32, {100}}));

TEST(Codec, RegionDecodeEqualsCropOfFullDecode) {
  Volume v = make_blobs(SampleType::u8, {40, 33, 20});
  for (Model m : {Model::voxel_mean, Model::voxel_linear, Model::cell_linear}) {
    auto o = mdt::EncodeOptions::max_error(0.05, m);
    o.page_height = 3;
    auto e = mdt::encode(v, o);
    ASSERT_TRUE(e.is_ok());
    Volume full = decode_all(e->bytes);
    mdt::DecodeOptions d;
    d.region = mdt::Region{{5, 8, 3}, {30, 21, 19}};
    auto r = mdt::Reader::open_memory(e->bytes);
    ASSERT_TRUE(r.is_ok());
    auto part = r->decode(d);
    ASSERT_TRUE(part.is_ok()) << part.status().to_string();
    ASSERT_EQ(part->dims(), (std::vector<uint64_t>{25, 13, 16}));
    for (uint64_t z = 0; z < 16; ++z)
      for (uint64_t y = 0; y < 13; ++y)
        for (uint64_t x = 0; x < 25; ++x) {
          const uint64_t a = x + 25 * (y + 13 * z);
          const uint64_t b = (x + 5) + 40 * ((y + 8) + 33 * (z + 3));
          ASSERT_EQ(part->get(a), full.get(b)) << mdt::model_name(m);
        }
    EXPECT_LT(r->stats().bytes_read, e->bytes.size());
  }
}

// Region and depth pruning make leaves whatever their error: for every model and cluster
// size the file must check and decode, within the bound inside the region. (Cell models
// with 125-sample clusters have no leaf bits at height 1: such nodes must stay interior.)
TEST(Codec, RegionAndDepthPruningWriteValidFilesForEveryModel) {
  Volume v = make_blobs(SampleType::u8, {33, 30, 21});
  const double sigma = mdt::compute_stats(v).stddev;
  struct C { Model m; int cluster; };
  for (C c : {C{Model::voxel_mean, 27}, C{Model::voxel_linear, 27}, C{Model::cell_linear, 27},
              C{Model::cell_linear, 125}})
    for (int variant = 0; variant < 2; ++variant) {
      auto o = mdt::EncodeOptions::max_error(0.05, c.m);
      o.cluster = c.cluster;
      o.page_height = 3;
      if (variant == 0) o.region = mdt::Region{{0, 0, 0}, {17, 15, 11}};  // odd cuts: height-1 nodes straddle
      else o.max_depth = 4;
      SCOPED_TRACE(std::string(model_name(c.m)) + " cluster " + std::to_string(c.cluster) +
                   (variant == 0 ? " region" : " depth"));
      auto e = mdt::encode(v, o);
      ASSERT_TRUE(e.is_ok()) << e.status().to_string();
      const mdt::Status st = mdt::check_memory(e->bytes);
      ASSERT_TRUE(st.is_ok()) << st.to_string();
      Volume d = decode_all(e->bytes);
      if (variant == 1) continue;
      long double mx = 0;
      for (uint64_t z = 0; z < 11; ++z)
        for (uint64_t y = 0; y < 15; ++y)
          for (uint64_t x = 0; x < 17; ++x) {
            const uint64_t i = x + 33 * (y + 30 * z);
            mx = std::max(mx, std::fabs(static_cast<long double>(d.get(i)) - static_cast<long double>(v.get(i))));
          }
      EXPECT_LE(static_cast<double>(mx), 0.05 * sigma * (1 + 1e-9));
    }
}

TEST(Codec, EighthRegionReadsFarLessThanTheFile) {
  Volume v = make_blobs(SampleType::f32, {64, 64, 64});
  auto e = mdt::encode(v, mdt::EncodeOptions::lossless());
  ASSERT_TRUE(e.is_ok());
  auto r = mdt::Reader::open_memory(e->bytes);
  ASSERT_TRUE(r.is_ok());
  const uint64_t at_open = r->stats().bytes_read;  // header, section table, top records, index
  EXPECT_GE(at_open, 256u);
  mdt::DecodeOptions d;
  d.region = mdt::Region{{0, 0, 0}, {32, 32, 32}};
  ASSERT_TRUE(r->decode(d).is_ok());
  EXPECT_GT(r->stats().bytes_read, at_open);
  EXPECT_LT(r->stats().bytes_read, e->bytes.size() / 4);  // open included
}

// The automatic page height (EncodeOptions::page_height = 0), on volumes above the 2^21-sample
// search: floor(18/k), raised while a page would hold fewer than 2^17 samples of the volume.
// Expected heights worked by hand from the extents.
TEST(Codec, AutomaticPageHeightCountsTheVolumesExtents) {
  struct Want { std::vector<uint64_t> dims; int page_height; };
  const Want cases[] = {
      {{136, 136, 136}, 6},     // 64^3 = 2^18 samples, as for every cube
      {{1024, 1024, 3}, 8},     // 64x64x3 = 2^13.6 samples, 128x128x3 2^15.6, 256x256x3 2^17.6
      {{40, 40, 40, 40}, 5},    // 16^4 = 2^16, 32^4 = 2^20
      {{128, 128, 128, 2}, 6},  // 16^3 x 2 = 2^13, 32^3 x 2 = 2^16, 64^3 x 2 = 2^19
      {{100000, 30}, 13},       // 512 x 30 = 2^13.9, ..., 8192 x 30 = 2^17.9
      {{3000, 2000}, 9},        // 512^2 = 2^18
  };
  for (const Want& w : cases) {
    mdt::SynthOptions so;
    so.dims = w.dims;
    so.type = SampleType::u8;
    so.value = 7;
    Volume v = mdt::synthesize(mdt::SynthKind::constant, so).value();
    ASSERT_GT(v.sample_count(), uint64_t{1} << 21);
    auto e = mdt::encode(v, mdt::EncodeOptions::lossless());
    ASSERT_TRUE(e.is_ok()) << e.status().to_string();
    EXPECT_EQ(mdt::Reader::open_memory(e->bytes)->info().page_height, w.page_height) << v.sample_count();
    mdt::EncodeOptions fixed = mdt::EncodeOptions::lossless();
    fixed.page_height = 6;  // an explicit height is kept
    auto f = mdt::encode(v, fixed);
    ASSERT_TRUE(f.is_ok());
    EXPECT_EQ(mdt::Reader::open_memory(f->bytes)->info().page_height, 6);
  }
}

// EncodeOptions::page_budget: finer pages while the file stays within the budget over the
// automatic layout. On 130^3 blobs the default 64^3 pages put every 1/8 region across the split
// at 64 (its [0, 65) corner touches the eight largest pages). The budget is set just above what
// 32^3 pages cost here (measured by an explicit encode), below what 16^3 pages cost: the encoder
// must take 32^3 pages, and the corner decode reads less.
TEST(Codec, PageBudgetTakesTheFinestPagesWithinIt) {
  const Volume v = make_blobs(SampleType::u8, {130, 130, 130});
  ASSERT_GT(v.sample_count(), uint64_t{1} << 21);  // above the small-volume search
  mdt::EncodeOptions o = mdt::EncodeOptions::max_error(0.01);
  o.centred_tree = false;  // the paper's tree, which the expectations were worked out for
  auto a = mdt::encode(v, o);
  ASSERT_TRUE(a.is_ok());
  auto sized = [&](int P) {
    mdt::EncodeOptions e = o;
    e.page_height = P;
    auto r = mdt::encode(v, e);
    EXPECT_TRUE(r.is_ok());
    return static_cast<double>(r->bytes.size());
  };
  const double base = static_cast<double>(a->bytes.size());
  ASSERT_EQ(a->report.page_height, 6);
  const double s5 = sized(5), s4 = sized(4);
  mdt::EncodeOptions ob = o;
  ob.page_budget = s5 / base - 1 + 0.002;
  ASSERT_GT(s4, (1 + ob.page_budget) * base) << "16^3 pages should be over the budget";
  auto b = mdt::encode(v, ob);
  ASSERT_TRUE(b.is_ok());
  const mdt::FileInfo ia = mdt::Reader::open_memory(a->bytes)->info();
  const mdt::FileInfo ib = mdt::Reader::open_memory(b->bytes)->info();
  EXPECT_EQ(a->report.page_height, ia.page_height);
  EXPECT_EQ(b->report.page_height, ib.page_height);
  EXPECT_EQ(b->report.output_bytes, b->bytes.size());
  EXPECT_LT(ib.page_height, ia.page_height);
  EXPECT_GT(b->report.pages, a->report.pages);
  EXPECT_EQ(ib.page_height, 5);
  EXPECT_EQ(static_cast<double>(b->bytes.size()), s5);
  // An explicit page height ignores the budget; a zero budget is the automatic layout.
  mdt::EncodeOptions fixed = ob;
  fixed.page_height = ia.page_height;
  auto f = mdt::encode(v, fixed);
  mdt::EncodeOptions zero = o;
  zero.page_budget = 0;
  auto z = mdt::encode(v, zero);
  ASSERT_TRUE(f.is_ok() && z.is_ok());
  EXPECT_EQ(f->bytes, a->bytes);
  EXPECT_EQ(z->bytes, a->bytes);
  // The bound holds and the [0, 65) corner decode reads less of the finer file.
  EXPECT_LE(compare(v, decode_all(b->bytes)).max, static_cast<long double>(ib.eps));
  auto share = [](const std::vector<uint8_t>& bytes) {
    auto r = mdt::Reader::open_memory(bytes);
    mdt::DecodeOptions d;
    d.region = mdt::Region{{0, 0, 0}, {65, 65, 65}};
    EXPECT_TRUE(r->decode(d).is_ok());
    return static_cast<double>(r->stats().bytes_read) / static_cast<double>(bytes.size());
  };
  EXPECT_LT(share(b->bytes), 0.5 * share(a->bytes));
  // On a small volume the budget counts from the automatic layout's own search.
  const Volume s = make_blobs(SampleType::u8, {96, 80, 70});
  mdt::EncodeOptions os = mdt::EncodeOptions::lossless();
  os.centred_tree = false;  // the paper's tree, which the expectations were worked out for
  auto sa = mdt::encode(s, os);
  os.page_budget = 10;
  auto sb = mdt::encode(s, os);
  ASSERT_TRUE(sa.is_ok() && sb.is_ok());
  EXPECT_LT(mdt::Reader::open_memory(sb->bytes)->info().page_height, mdt::Reader::open_memory(sa->bytes)->info().page_height);
  EXPECT_LE(static_cast<double>(sb->bytes.size()), 11.0 * static_cast<double>(sa->bytes.size()));
  EXPECT_EQ(compare(s, decode_all(sb->bytes)).max, 0);
  for (double bad : {-0.1, 10.5, std::nan("")}) {
    mdt::EncodeOptions ox = o;
    ox.page_budget = bad;
    auto x = mdt::encode(v, ox);
    ASSERT_FALSE(x.is_ok());
    EXPECT_EQ(x.code(), mdt::Error::invalid_argument);
  }
}

// What the rule is for: on a slab of 3 slices, 64x64x3 pages cost far more than 256x256x3
// (0.80x the bytes here, 0.01 sigma, format version 2; 0.78x with version 1's larger page
// index entries; the bound holds either way).
TEST(Codec, ThinSlabGetsLargerPagesAndASmallerFile) {
  const Volume v = make_blobs(SampleType::u16, {1024, 1024, 3});
  mdt::EncodeOptions o = mdt::EncodeOptions::max_error(0.01);
  auto a = mdt::encode(v, o);
  o.page_height = 6;
  auto b = mdt::encode(v, o);
  ASSERT_TRUE(a.is_ok() && b.is_ok());
  EXPECT_LT(static_cast<double>(a->bytes.size()), 0.85 * static_cast<double>(b->bytes.size()));
  const mdt::FileInfo info = mdt::Reader::open_memory(a->bytes)->info();
  EXPECT_LE(compare(v, decode_all(a->bytes)).max, static_cast<long double>(info.eps));
}

// On volumes of at most 2^21 samples the automatic layout is within 15 % of one page.
TEST(Codec, AutomaticPagesCostAtMost15PercentOnSmallVolumes) {
  std::vector<std::pair<const char*, Volume>> vols;
  vols.emplace_back("marschner-lobb 64^3", make_ml({64, 64, 64}));
  vols.emplace_back("blobs u8 96x80x70", make_blobs(SampleType::u8, {96, 80, 70}));
  vols.emplace_back("blobs u16 512x512x4", make_blobs(SampleType::u16, {512, 512, 4}));
  for (auto& [name, v] : vols) {
    for (double err : {0.0, 0.01}) {
      mdt::EncodeOptions o = err > 0 ? mdt::EncodeOptions::max_error(err) : mdt::EncodeOptions::lossless();
      auto a = mdt::encode(v, o);
      o.page_height = 30;  // capped at the root height: one page
      auto one = mdt::encode(v, o);
      ASSERT_TRUE(a.is_ok() && one.is_ok());
      EXPECT_LE(static_cast<double>(a->bytes.size()), 1.15 * static_cast<double>(one->bytes.size()))
          << name << " error " << err;
    }
  }
}

// Pages never make a file larger than its input when one page does not: small noise fields,
// whose pages cost up to 15 % more than one page, are laid out as one page instead (a 33x31
// f32 field was 4,387 bytes in 6 pages for an input of 4,092). Checked for every size of a
// sweep whose one-page file fits in the input.
TEST(Codec, PagesNeverMakeTheFileLargerThanItsInput) {
  int checked = 0;
  for (uint64_t nx = 24; nx <= 48; nx += 3)
    for (uint64_t ny : {17u, 31u, 40u}) {
      const std::vector<uint64_t> dims = {nx, ny};
      Volume v = Volume::create(SampleType::f32, dims).value();
      std::mt19937 rng(static_cast<unsigned>(nx * 100 + ny));
      std::normal_distribution<float> noise(0, 1);
      for (uint64_t i = 0; i < v.sample_count(); ++i) v.set(i, noise(rng));
      mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
      auto a = mdt::encode(v, o);
      o.page_height = 30;
      auto one = mdt::encode(v, o);
      ASSERT_TRUE(a.is_ok() && one.is_ok());
      if (one->bytes.size() > v.byte_size()) continue;
      ++checked;
      EXPECT_LE(a->bytes.size(), v.byte_size()) << nx << "x" << ny << ": " << a->report.pages << " pages";
      EXPECT_EQ(compare(v, decode_all(a->bytes)).max, 0.0L);
    }
  EXPECT_GE(checked, 10);  // the sweep still has sizes where one page fits
}

// A looser bound never costs a label map more than its lossless file: lossy integer pages
// also try the exact context-coded page, which meets any bound (a 96^3 label map was 7,468
// bytes lossless but 16,378 at 0.3 sigma, where the predictor's bins of 3 labels lose).
TEST(Codec, LooserBoundsNeverMakeALabelMapLarger) {
  mdt::SynthOptions so;
  so.dims = {96, 96, 96};
  so.type = SampleType::u8;
  const Volume v = mdt::synthesize(mdt::SynthKind::labels, so).value();
  for (mdt::Effort effort : {mdt::Effort::fast, mdt::Effort::balanced}) {
    mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
    o.effort = effort;
    auto lossless = mdt::encode(v, o);
    ASSERT_TRUE(lossless.is_ok());
    for (double err : {0.3, 1.0, 2.0}) {
      SCOPED_TRACE("error " + std::to_string(err));
      o.error = err;
      auto a = mdt::encode(v, o);
      ASSERT_TRUE(a.is_ok());
      ASSERT_GE(a->report.eps, 1.0);  // a lossy bound for integers
      EXPECT_LE(a->bytes.size(), lossless->bytes.size() + lossless->bytes.size() / 100);
      EXPECT_LE(compare(v, decode_all(a->bytes)).max, static_cast<long double>(a->report.eps));
    }
  }
}

// fast also tries the unpruned page for the k-linear models, whose leaves cost 2^k
// coefficients: with pruned pages alone its files were up to 25x balanced's and grew as the
// bound loosened (headsq_quarter cell-linear: 250,232 bytes at 1 sigma against 9,865).
TEST(Codec, FastEffortStaysNearBalancedForLinearModels) {
  const Volume v = make_blobs(SampleType::i16, {48, 44, 40});
  for (Model model : {Model::voxel_linear, Model::cell_linear}) {
    for (double err : {0.1, 1.0}) {
      SCOPED_TRACE(std::string(mdt::model_name(model)) + " error " + std::to_string(err));
      mdt::EncodeOptions o = mdt::EncodeOptions::max_error(err, model);
      o.effort = mdt::Effort::fast;
      auto fast = mdt::encode(v, o);
      o.effort = mdt::Effort::balanced;
      auto bal = mdt::encode(v, o);
      ASSERT_TRUE(fast.is_ok() && bal.is_ok());
      EXPECT_LE(static_cast<double>(fast->bytes.size()), 1.5 * static_cast<double>(bal->bytes.size()));
      EXPECT_LE(compare(v, decode_all(fast->bytes)).max, static_cast<long double>(fast->report.eps));
    }
  }
}

// Eight pages or more at the default height: one step finer is also laid out and kept when
// its file is no larger (finer pages cost nothing then, and a region decode reads less).
// Marschner-Lobb i16 96^3 at 0.01 sigma: 27 pages of 32^3, smaller than 8 of 64^3; a volume
// whose finer pages cost more keeps the default.
TEST(Codec, ManyPagesTakeOneStepFinerWhenItIsNoLarger) {
  mdt::SynthOptions so;
  so.dims = {96, 96, 96};
  so.type = SampleType::i16;
  const Volume ml = mdt::synthesize(mdt::SynthKind::marschner_lobb, so).value();
  const Volume blobs = make_blobs(SampleType::u8, {96, 96, 96});
  for (const Volume* v : {&ml, &blobs}) {
    mdt::EncodeOptions o = mdt::EncodeOptions::max_error(0.01);
    o.centred_tree = false;  // the paper's tree, which the expectations were worked out for
    auto a = mdt::encode(*v, o);
    o.page_height = 6;
    auto p6 = mdt::encode(*v, o);
    o.page_height = 5;
    auto p5 = mdt::encode(*v, o);
    ASSERT_TRUE(a.is_ok() && p6.is_ok() && p5.is_ok());
    ASSERT_GE(p6->report.pages, 8u);
    const bool finer = p5->bytes.size() <= p6->bytes.size();
    EXPECT_EQ(finer, v == &ml) << "the test volumes no longer show both cases";
    EXPECT_EQ(a->report.page_height, finer ? 5 : 6);
    EXPECT_EQ(a->bytes, finer ? p5->bytes : p6->bytes);  // the report is the layout's own too
    EXPECT_EQ(a->report.pages, finer ? p5->report.pages : p6->report.pages);
    EXPECT_EQ(a->report.output_bytes, a->bytes.size());
    EXPECT_LE(compare(*v, decode_all(a->bytes)).max, static_cast<long double>(a->report.eps));
  }
}

// Fewer than 8 pages at the default height: one step finer, if that too is within 15 % of one
// page. A noisy 64x64x93 field gets 32^3 pages (12, not 2), and its 1/8 region decode reads
// under 30 % of the file instead of most of it; a field whose noise repeats with period 32 in x
// (LZ matches that 32-wide pages would cut apart) keeps the default.
TEST(Codec, FewPagesTakeOneStepFinerWithinTheBudget) {
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0, 40);
  const std::vector<uint64_t> dims = {64, 64, 93};
  Volume smooth = Volume::create(SampleType::i16, dims).value();
  Volume periodic = Volume::create(SampleType::u8, dims).value();
  std::vector<uint8_t> tile(32 * 64 * 93);
  for (auto& b : tile) b = static_cast<uint8_t>(rng());
  for (uint64_t z = 0, i = 0; z < 93; ++z)
    for (uint64_t y = 0; y < 64; ++y)
      for (uint64_t x = 0; x < 64; ++x, ++i) {
        const double f = 1000 * std::sin(0.09 * static_cast<double>(x)) * std::cos(0.07 * static_cast<double>(y)) +
                         8 * static_cast<double>(z);
        smooth.set(i, std::round(f + noise(rng)));
        periodic.set(i, tile[(z * 64 + y) * 32 + x % 32]);
      }
  auto page_height = [](const std::vector<uint8_t>& b) { return mdt::Reader::open_memory(b)->info().page_height; };
  for (double err : {0.0, 0.01}) {
    SCOPED_TRACE("error " + std::to_string(err));
    mdt::EncodeOptions o = err > 0 ? mdt::EncodeOptions::max_error(err) : mdt::EncodeOptions::lossless();
    o.centred_tree = false;  // the paper's tree, which the expectations were worked out for
    auto a = mdt::encode(smooth, o);
    mdt::EncodeOptions one_page = o;
    one_page.page_height = 30;
    auto one = mdt::encode(smooth, one_page);
    mdt::EncodeOptions p6 = o;
    p6.page_height = 6;
    auto b = mdt::encode(smooth, p6);
    ASSERT_TRUE(a.is_ok() && one.is_ok() && b.is_ok());
    EXPECT_EQ(b->report.pages, 2u);
    EXPECT_EQ(page_height(a->bytes), 5);
    EXPECT_EQ(a->report.pages, 12u);
    EXPECT_LE(static_cast<double>(a->bytes.size()), 1.15 * static_cast<double>(one->bytes.size()));
    auto r = mdt::Reader::open_memory(a->bytes);
    ASSERT_TRUE(r.is_ok());
    mdt::DecodeOptions d;
    d.region = mdt::Region{{0, 0, 0}, {32, 32, 46}};
    ASSERT_TRUE(r->decode(d).is_ok());
    EXPECT_LT(static_cast<double>(r->stats().bytes_read), 0.30 * static_cast<double>(a->bytes.size()));
    const mdt::FileInfo info = r->info();
    EXPECT_LE(compare(smooth, decode_all(a->bytes)).max, static_cast<long double>(info.eps));
    auto c = mdt::encode(periodic, o);
    ASSERT_TRUE(c.is_ok());
    EXPECT_EQ(page_height(c->bytes), 6) << "32-wide pages would split the repeats";
    // The multi-axis predictor order (predictive-codec.md §5.2) wins on this noisy field with
    // best (balanced asks for 3 % and gets less here); the decode-oriented setting (streams
    // forced) never uses it: it decodes about half as fast.
    auto multi_pages = [](const std::vector<uint8_t>& b) {
      int n = 0;
      for (const mdt::PageStats& p : mdt::Reader::open_memory(b)->page_stats()) n += p.predictive_multi_axis;
      return n;
    };
    mdt::EncodeOptions best = o;
    best.effort = mdt::Effort::best;
    auto be = mdt::encode(smooth, best);
    ASSERT_TRUE(be.is_ok());
    EXPECT_GT(multi_pages(be->bytes), 0);
    EXPECT_LE(be->bytes.size(), a->bytes.size());
    mdt::EncodeOptions streams = o;
    streams.entropy = mdt::Entropy::streams;
    auto st = mdt::encode(smooth, streams);
    ASSERT_TRUE(st.is_ok());
    EXPECT_EQ(multi_pages(st->bytes), 0);
    EXPECT_LE(compare(smooth, decode_all(be->bytes)).max, static_cast<long double>(info.eps));
  }
}

// best lays its page-height search out at balanced and codes the layout chosen at best: the
// same pages as balanced, each coded at least as small (best's own search could keep finer
// pages that balanced's rejected, and a larger file: neghip voxel-linear at 0.1 sigma was
// 14,630 bytes in 40 pages at best, 13,199 in 8 at balanced).
TEST(Codec, BestKeepsBalancedsLayoutAndIsNoLarger) {
  mdt::SynthOptions so;
  so.dims = {66, 60, 54};
  so.type = SampleType::u8;
  const Volume labels = mdt::synthesize(mdt::SynthKind::labels, so).value();
  const Volume blobs = make_blobs(SampleType::u8, {66, 60, 54});
  int cases = 0;
  for (const Volume* v : {&labels, &blobs}) {
    for (Model m : {Model::voxel_mean, Model::voxel_linear}) {
      for (double err : {0.0, 0.1}) {
        SCOPED_TRACE(std::string(mdt::model_name(m)) + " error " + std::to_string(err) + " volume " +
                     std::to_string(cases / 4));
        mdt::EncodeOptions o = mdt::EncodeOptions::max_error(err, m);
        auto bal = mdt::encode(*v, o);
        o.effort = mdt::Effort::best;
        auto best = mdt::encode(*v, o);
        ASSERT_TRUE(bal.is_ok() && best.is_ok());
        const mdt::FileInfo fb = mdt::Reader::open_memory(bal->bytes)->info();
        const mdt::FileInfo fx = mdt::Reader::open_memory(best->bytes)->info();
        EXPECT_EQ(fx.page_height, fb.page_height);
        EXPECT_EQ(fx.record_height, fb.record_height);
        EXPECT_LE(best->bytes.size(), bal->bytes.size());
        EXPECT_LE(compare(*v, decode_all(best->bytes)).max, static_cast<long double>(fx.eps));
        cases++;
      }
    }
  }
  EXPECT_EQ(cases, 8);
}

// A region covering the whole volume and a depth no prunable node reaches limit nothing:
// the file is the one without them, not flagged bound-limited (which also turned unpruned
// pages off); a region short of the volume on one axis, or a reachable depth, is a limit.
TEST(Codec, LimitsThatLimitNothingAreNoLimits) {
  const Volume v = make_blobs(SampleType::u8, {30, 28, 26});
  const mdt::EncodeOptions plain = mdt::EncodeOptions::max_error(0.05);
  auto base = mdt::encode(v, plain);
  ASSERT_TRUE(base.is_ok());
  const int root = mdt::Reader::open_memory(base->bytes)->info().root_height;
  auto limited = [&](const mdt::EncodeOptions& o) {
    auto e = mdt::encode(v, o);
    EXPECT_TRUE(e.is_ok()) << e.status().to_string();
    if (!e) return std::pair{false, std::size_t{0}};
    return std::pair{mdt::Reader::open_memory(e->bytes)->info().bound_limited, e->bytes.size()};
  };
  EXPECT_FALSE(mdt::Reader::open_memory(base->bytes)->info().bound_limited);
  mdt::EncodeOptions o = plain;
  o.region = mdt::Region{{0, 0, 0}, {30, 28, 26}};
  EXPECT_EQ(limited(o), std::pair(false, base->bytes.size()));
  o.region = mdt::Region{{0}, {30}};  // axes left out: their whole extent
  EXPECT_EQ(limited(o), std::pair(false, base->bytes.size()));
  o.region = mdt::Region{{0, 0, 0}, {30, 28, 25}};
  EXPECT_TRUE(limited(o).first);
  o = plain;
  o.max_depth = 100;
  EXPECT_EQ(limited(o), std::pair(false, base->bytes.size()));
  o.max_depth = root;  // depth root: height 0, below the prune height
  EXPECT_EQ(limited(o), std::pair(false, base->bytes.size()));
  o.max_depth = root - 1;  // height-1 nodes may be leaves
  EXPECT_TRUE(limited(o).first);
  // A node budget the whole tree fits in limits nothing either. It used to turn unpruned
  // pages off: neghip with a 5,000-byte budget took 0.47 sigma alone, 1.67 sigma beside a node
  // budget of 100,000 (its whole tree: 46,425 nodes). The same file with or without it.
  o = plain;
  o.max_nodes = 2 * v.sample_count();  // a BON tree has fewer nodes than twice its samples
  auto loose = mdt::encode(v, o);
  ASSERT_TRUE(loose.is_ok());
  EXPECT_EQ(loose->bytes, base->bytes);
  o.max_bytes = base->bytes.size() / 2;
  mdt::EncodeOptions bytes_only = plain;
  bytes_only.max_bytes = o.max_bytes;
  auto both = mdt::encode(v, o), bytes = mdt::encode(v, bytes_only);
  ASSERT_TRUE(both.is_ok() && bytes.is_ok());
  EXPECT_EQ(both->bytes, bytes->bytes);
}

// Nodes rebuilt from a page (below the record height) of an importance-weighted file get
// their importance from the decoded samples with the file's importance function: they came
// back as 255, so importance weighting acted on the stored records only and a traversal
// depended on the record height (neghip at 0.3 sigma: 37,605 nodes at H = 4, 14,582 at H = 1).
TEST(Codec, RebuiltNodesKeepTheirImportance) {
  const Volume v = make_blobs(SampleType::u8, {40, 36, 33});
  const auto f = mdt::ImportanceFunction::parse("0 0\n100 0.1\n200 1\n").value();
  std::vector<uint64_t> drawn;
  for (int H : {1, 4}) {
    mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
    o.importance = f;
    o.record_height = H;
    auto e = mdt::encode(v, o);
    ASSERT_TRUE(e.is_ok()) << e.status().to_string();
    auto r = mdt::Reader::open_memory(e->bytes);
    ASSERT_TRUE(r.is_ok());
    mdt::TraversalOptions to;
    to.error = 0.3;
    to.use_importance = true;
    uint64_t checked = 0;
    auto t = mdt::traverse(*r, to, [&](const mdt::DrawNode& n) {
      if (n.height == 0) return;
      // Brute force over the node's samples (lossless: decoded = original).
      double mx = 0;
      for (uint64_t z = static_cast<uint64_t>(std::ceil(n.lo[2] - 0.5)); z < n.hi[2] - 0.5 + 1e-9 && z < 33; ++z)
        for (uint64_t y = static_cast<uint64_t>(std::ceil(n.lo[1] - 0.5)); y < n.hi[1] - 0.5 + 1e-9 && y < 36; ++y)
          for (uint64_t x = static_cast<uint64_t>(std::ceil(n.lo[0] - 0.5)); x < n.hi[0] - 0.5 + 1e-9 && x < 40; ++x)
            mx = std::max(mx, f(v.get(x + 40 * (y + 36 * z))));
      EXPECT_EQ(n.importance, mdt::ImportanceFunction::to_byte(mx)) << "H=" << H << " height " << n.height;
      checked++;
    });
    ASSERT_TRUE(t.is_ok()) << t.status().to_string();
    EXPECT_GT(checked, 100u);
    drawn.push_back(t->nodes_drawn);
  }
  EXPECT_EQ(drawn[0], drawn[1]);
}

// Threshold 0 stops at nodes with no error (the paper, section 5: "until a node with no error
// is found"): a lossless integer volume of 64 constant 8^3 blocks draws 64 boxes, each exactly
// its block (the centred tree: a few more, its boxes straddle blocks). Every zero-error node
// was refined to its samples (32,768 boxes): the error compared had an absolute slack of
// 2^-150 for f32 rounding, needed only for float data (whose errors can underflow; there it
// stays), and the builder's fractional per-volume reference left the mean of equal integers
// an ulp off, an error of 3.6e-15 (an integer reference now). Every box drawn is exact.
TEST(Codec, ThresholdZeroStopsAtNodesWithNoError) {
  for (SampleType type : {SampleType::u8, SampleType::i32, SampleType::f32}) {
    SCOPED_TRACE(mdt::sample_type_name(type));
    const std::vector<uint64_t> dims{32, 32, 32};
    auto v = Volume::create(type, dims);
    ASSERT_TRUE(v.is_ok());
    for (uint64_t z = 0; z < 32; ++z)
      for (uint64_t y = 0; y < 32; ++y)
        for (uint64_t x = 0; x < 32; ++x) v->set(x + 32 * (y + 32 * z), static_cast<double>((x / 8) + 4 * (y / 8) + 16 * (z / 8)));
    for (int H : {1, 4})
     for (bool centred : {false, true}) {
      mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
      o.record_height = H;
      o.centred_tree = centred;  // the paper's tree splits at multiples of 8: one node a block
      auto e = mdt::encode(*v, o);
      ASSERT_TRUE(e.is_ok()) << e.status().to_string();
      auto r = mdt::Reader::open_memory(e->bytes);
      ASSERT_TRUE(r.is_ok());
      mdt::TraversalOptions to;
      to.error = 0;
      uint64_t exact = 0;
      auto t = mdt::traverse(*r, to, [&](const mdt::DrawNode& n) {
        // Every box drawn covers samples of one value (brute force), whatever its size.
        std::set<double> values;
        for (uint64_t z = static_cast<uint64_t>(n.lo[2] + 0.5); z < n.hi[2]; ++z)
          for (uint64_t y = static_cast<uint64_t>(n.lo[1] + 0.5); y < n.hi[1]; ++y)
            for (uint64_t x = static_cast<uint64_t>(n.lo[0] + 0.5); x < n.hi[0]; ++x) values.insert(v->get(x + 32 * (y + 32 * z)));
        exact += values.size() == 1;
      });
      ASSERT_TRUE(t.is_ok()) << t.status().to_string();
      EXPECT_EQ(exact, t->nodes_drawn) << "H=" << H;
      if (type == SampleType::f32) continue;  // the slack stays: float errors can underflow
      if (!centred) EXPECT_EQ(t->nodes_drawn, 64u) << "H=" << H;
      else EXPECT_LT(t->nodes_drawn, 32768u / 100) << "H=" << H;  // the centred lattice's boxes straddle blocks
    }
  }
}

// Axis names by the file's own description: position without one, kinds, then a frame's
// directions (hand-made FileInfo; each case worked out from the rule in codec.hpp).
TEST(Codec, AxisNamesFollowTheFilesAxes) {
  auto named = [](const mdt::FileInfo& f, const char* n) {
    const auto a = mdt::axis_named(f, n);
    return a ? a.value() : -1;
  };
  mdt::FileInfo bare;
  bare.rank = 4;
  bare.dims = {4, 5, 6, 7};
  EXPECT_EQ(named(bare, "x"), 0);
  EXPECT_EQ(named(bare, "z"), 2);
  EXPECT_EQ(named(bare, "t"), 3);
  EXPECT_EQ(named(bare, "2"), 2);
  EXPECT_FALSE(mdt::axis_is_spatial(bare, 3));
  EXPECT_EQ(named(bare, "4"), -1);
  EXPECT_EQ(named(bare, "w"), -1);
  mdt::FileInfo three = bare;
  three.rank = 3;
  three.dims = {4, 5, 6};
  EXPECT_EQ(named(three, "t"), -1);
  // 2-D + time: t is axis 2, and there is no z.
  mdt::FileInfo cine = three;
  cine.axes.resize(3);
  cine.axes[0].kind = "space";
  cine.axes[1].kind = "space";
  cine.axes[2].kind = "time";
  EXPECT_EQ(named(cine, "t"), 2);
  EXPECT_EQ(named(cine, "y"), 1);
  const auto z = mdt::axis_named(cine, "z");
  ASSERT_FALSE(z.is_ok());
  EXPECT_EQ(z.status().code(), mdt::Error::invalid_argument);
  EXPECT_NE(z.status().message().find("2 spatial axes"), std::string::npos) << z.status().message();
  // A Slicer sequence: the list axis first, no space direction; x, y, z are axes 1-3, no t.
  mdt::FileInfo seq = bare;
  seq.axes.resize(4);
  seq.axes[0].kind = "list";
  for (int j = 1; j < 4; ++j) seq.axes[static_cast<std::size_t>(j)].kind = "domain";
  seq.frame = mdt::SpaceFrame{};
  seq.frame->dimension = 3;
  seq.frame->directions = {{}, {1, 0, 0}, {0, 1.5, 0}, {0, 0, 2}};
  EXPECT_FALSE(mdt::axis_is_spatial(seq, 0));
  EXPECT_EQ(named(seq, "x"), 1);
  EXPECT_EQ(named(seq, "z"), 3);
  const auto t = mdt::axis_named(seq, "t");
  ASSERT_FALSE(t.is_ok());
  EXPECT_NE(t.status().message().find("no time axis (axis kinds: list domain domain domain)"), std::string::npos)
      << t.status().message();
  EXPECT_EQ(named(seq, "0"), 0);
  // Axis descriptions without kinds (units, labels only) name by position, as none do.
  mdt::FileInfo units = bare;
  units.axes.resize(4);
  for (auto& a : units.axes) a.unit = "mm";
  EXPECT_EQ(named(units, "t"), 3);
  EXPECT_EQ(named(units, "z"), 2);
  EXPECT_FALSE(mdt::axis_is_spatial(units, 3));
  // A frame without kinds whose axis 3 has a space direction (axis 0 has none): no t, and
  // x, y, z are axes 1-3 (t sliced axis 3 like z).
  mdt::FileInfo nf = bare;
  nf.frame = seq.frame;
  EXPECT_EQ(named(nf, "x"), 1);
  EXPECT_EQ(named(nf, "z"), 3);
  const auto nt = mdt::axis_named(nf, "t");
  ASSERT_FALSE(nt.is_ok());
  EXPECT_NE(nt.status().message().find("no time axis"), std::string::npos) << nt.status().message();
}

// A slice of a file that describes no axes keeps the roles positions give them: a z slice of
// x, y, z, t says space space time, a t slice of a 5-D volume says space space space list (its
// axis 4 would otherwise move to time's place), and a t slice of 4-D needs no kinds.
TEST(Codec, SlicesOfUndescribedFilesKeepTheirAxisRoles) {
  for (const auto& [dims, fixed, want] : std::vector<std::tuple<std::vector<uint64_t>, std::pair<int, uint64_t>, std::vector<std::string>>>{
           {{6, 5, 4, 3}, {2, 1}, {"space", "space", "time"}},
           {{6, 5, 4, 3, 2}, {3, 1}, {"space", "space", "space", "list"}},
           {{6, 5, 4, 3}, {3, 2}, {}}}) {
    SCOPED_TRACE(dims.size());
    const Volume v = make_blobs(SampleType::u8, dims);
    auto e = mdt::encode(v, mdt::EncodeOptions::lossless());
    ASSERT_TRUE(e.is_ok());
    auto r = mdt::Reader::open_memory(e->bytes);
    ASSERT_TRUE(r.is_ok());
    mdt::DecodeOptions d;
    d.fixed = {fixed};
    auto out = r->decode(d);
    ASSERT_TRUE(out.is_ok()) << out.status().to_string();
    std::vector<std::string> kinds;
    for (const auto& a : out->axes()) kinds.push_back(a.kind);
    EXPECT_EQ(kinds, want);
  }
}

// The automatic record height follows the rank (default_record_height): a record per 2^16
// samples of a 1-D signal and a 2-D image, not per 16 or 256 (a 1-D signal at 0.1 sigma was
// three quarters node records). The files hold their bound, are smaller than at H = 4, and
// 3-D keeps H = 4.
TEST(Codec, AutomaticRecordHeightFollowsTheRank) {
  std::mt19937 rng(5);
  std::normal_distribution<float> noise(0.0f, 0.05f);
  for (const std::vector<uint64_t>& dims : std::vector<std::vector<uint64_t>>{{1 << 16}, {1, 1 << 16}, {256, 256}, {256, 256, 1}, {40, 40, 40}}) {
    SCOPED_TRACE(dims.size());
    auto made = Volume::create(SampleType::f32, dims);
    ASSERT_TRUE(made.is_ok());
    Volume v = std::move(made.value());
    float* x = v.as<float>();
    for (std::size_t i = 0; i < v.sample_count(); ++i)
      x[i] = std::sin(0.01f * static_cast<float>(i % 4093)) + 0.3f * std::sin(0.137f * static_cast<float>(i)) + noise(rng);
    // Axes of one sample do not count: 1 x N is a signal, N x N x 1 an image.
    const int rank = static_cast<int>(std::count_if(dims.begin(), dims.end(), [](uint64_t n) { return n > 1; }));
    EXPECT_EQ(mdt::default_record_height(rank), rank == 1 ? 16 : rank == 2 ? 8 : mdt::kDefaultRecordHeight);
    auto o = mdt::EncodeOptions::max_error(0.1);
    auto automatic = mdt::encode(v, o);
    ASSERT_TRUE(automatic.is_ok()) << automatic.status().to_string();
    o.record_height = 4;
    auto four = mdt::encode(v, o);
    ASSERT_TRUE(four.is_ok());
    auto r = mdt::Reader::open_memory(automatic->bytes);
    ASSERT_TRUE(r.is_ok());
    // The automatic search may also keep records only above the pages (H = P).
    const int H = r->info().record_height, P = r->info().page_height;
    EXPECT_TRUE(H == std::min(mdt::default_record_height(rank), P) || H == P) << H << " " << P;
    auto d = r->decode();
    ASSERT_TRUE(d.is_ok());
    double worst = 0;
    for (std::size_t i = 0; i < v.sample_count(); ++i)
      worst = std::max(worst, std::fabs(static_cast<double>(d->as<float>()[i]) - x[i]));
    EXPECT_LE(worst, r->info().eps);
    if (rank < 3) EXPECT_LT(static_cast<double>(automatic->bytes.size()), 0.8 * static_cast<double>(four->bytes.size()));
  }
}

TEST(Codec, SliceOf4DEqualsExtracted3D) {
  mdt::SynthOptions so;
  so.dims = {12, 10, 9, 5};
  so.type = SampleType::f32;
  auto v4 = mdt::synthesize(mdt::SynthKind::blobs4d, so);
  ASSERT_TRUE(v4.is_ok());
  auto e = mdt::encode(v4.value(), mdt::EncodeOptions::lossless());
  ASSERT_TRUE(e.is_ok());
  mdt::DecodeOptions d;
  d.fixed = {{3, 2}};
  Volume s = decode_all(e->bytes, d);
  ASSERT_EQ(s.rank(), 3);
  for (uint64_t i = 0; i < 12 * 10 * 9; ++i) ASSERT_EQ(s.get(i), v4->get(i + 2 * 12 * 10 * 9));
}

// A decode at a coarser threshold t (DecodeOptions::error) is within t*sigma of the original
// samples (L-infinity files: every sample; L2 files of the voxel models: the RMS), although the
// page trees below the record height are rebuilt from samples that are themselves only within
// the file's bound, and models are rounded to the sample type: every model, integer and float
// samples, small pages (most nodes rebuilt) and the default layout.
TEST(Codec, CoarserThresholdDecodeMeetsItsBound) {
  for (Model model : {Model::voxel_mean, Model::voxel_linear, Model::cell_linear})
    for (SampleType type : {SampleType::u8, SampleType::i16, SampleType::f32})
      for (double q : {std::numeric_limits<double>::infinity(), 2.0}) {
        if (q == 2 && model == Model::cell_linear) continue;  // RMS over closed node ranges: see §8
        Volume v = make_blobs(type, {37, 32, 29});
        const double sigma = mdt::compute_stats(v).stddev;
        for (int P : {0, 3}) {
          mdt::EncodeOptions o = mdt::EncodeOptions::max_error(0.02, model);
          o.norm_q = q;
          o.page_height = P;
          o.record_height = std::min(P == 0 ? 4 : P, 2);
          auto e = mdt::encode(v, o);
          ASSERT_TRUE(e.is_ok()) << e.status().to_string();
          const Volume full = decode_all(e->bytes);
          bool coarser_differs = false;
          for (double t : {0.03, 0.1, 0.3, 1.0}) {
            mdt::DecodeOptions d;
            d.error = t;
            const Volume c = decode_all(e->bytes, d);
            const Err err = compare(v, c);
            EXPECT_LE(static_cast<double>(std::isinf(q) ? err.max : err.rms), t * sigma)
                << mdt::model_name(model) << " " << mdt::sample_type_name(type) << " q=" << q << " P=" << P << " t=" << t;
            coarser_differs = coarser_differs || std::memcmp(c.data(), full.data(), full.byte_size()) != 0;
          }
          EXPECT_TRUE(coarser_differs) << "the cuts are coarser than the file";
        }
      }
}

// The same where rounding dominates: samples on a large offset (u32 near 3e9, f64 near 1e15,
// sigma about 20 and 1.5), so the f32 coefficients of a stored record and the binary64
// evaluation of a rebuilt model are off by more than the bound. Height-1 voxel-linear nodes,
// which interpolate their samples in exact arithmetic, were drawn from their models anyway:
// errors of 3.4 sigma (record height 1) and 0.17 sigma (default layout, rebuilt nodes) where
// 0.1 sigma was asked. The decode must descend to the samples instead.
TEST(Codec, CoarserDecodeOfLargeOffsetDataMeetsItsBound) {
  struct Case { SampleType type; std::vector<uint64_t> dims; double offset; int record_height; };
  for (const Case& c : {Case{SampleType::u32, {64}, 3e9, 1}, Case{SampleType::i32, {40, 9}, 2e9, 1},
                        Case{SampleType::f64, {64}, 3e9, 1}, Case{SampleType::f64, {30, 30, 30}, 1e15, 4},
                        Case{SampleType::f32, {24, 20, 18}, 1e7, 4}}) {
    auto vol = Volume::create(c.type, c.dims);
    ASSERT_TRUE(vol.is_ok());
    Volume& v = vol.value();
    std::mt19937_64 rng(3);
    std::uniform_real_distribution<double> noise(0.0, 1.0);
    for (uint64_t i = 0; i < v.sample_count(); ++i)
      v.set(i, c.offset + std::round(20 * std::sin(0.7 * static_cast<double>(i))) + static_cast<double>(i % 17) +
                   (mdt::is_float(c.type) ? noise(rng) : 0.0));
    const double sigma = mdt::compute_stats(v).stddev;
    for (Model model : {Model::voxel_linear, Model::voxel_mean}) {
      for (double file_error : {0.0, 0.01}) {
        mdt::EncodeOptions o = mdt::EncodeOptions::max_error(file_error, model);
        o.record_height = c.record_height;
        auto e = mdt::encode(v, o);
        ASSERT_TRUE(e.is_ok()) << e.status().to_string();
        for (double t : {0.02, 0.1, 0.5}) {
          mdt::DecodeOptions d;
          d.error = t;
          const Err err = compare(v, decode_all(e->bytes, d));
          EXPECT_LE(static_cast<double>(err.max), t * sigma)
              << mdt::sample_type_name(c.type) << " " << mdt::model_name(model) << " H=" << c.record_height
              << " file error " << file_error << " t=" << t;
        }
      }
    }
  }
}

// Subnormal f32 samples: rounding a model's value to f32 (and storing an f32 coefficient) has
// an absolute error of up to 2^-150 there, not the relative 2^-24 of normal floats; a coarser
// decode must allow for it. Without it, voxel-linear L-infinity at t = 2.559 was 1.0067x the
// bound (subnormal slopes times the node's half extents). 300 thresholds from 0.02 to 7.
TEST(Codec, CoarserDecodeOfSubnormalFloatsMeetsItsBound) {
  const std::vector<uint64_t> dims = {24, 22, 20};
  Volume v = Volume::create(SampleType::f32, dims).value();
  std::mt19937 rng(11);
  std::uniform_int_distribution<int> k(0, 40000);
  for (uint64_t i = 0; i < v.sample_count(); ++i) {
    const double smooth = 20000 + 15000 * std::sin(0.05 * static_cast<double>(i % 24)) * std::cos(0.07 * static_cast<double>(i / 24));
    v.set(i, std::ldexp(std::round(smooth) + k(rng) % 7, -149));
  }
  const double sigma = mdt::compute_stats(v).stddev;
  ASSERT_LT(sigma, 1e-40);
  for (Model model : {Model::voxel_mean, Model::voxel_linear}) {
    for (double q : {2.0, std::numeric_limits<double>::infinity()}) {
      mdt::EncodeOptions o = mdt::EncodeOptions::max_error(0.01, model);
      o.norm_q = q;
      auto e = mdt::encode(v, o);
      ASSERT_TRUE(e.is_ok()) << e.status().to_string();
      for (int ti = 0; ti < 300; ++ti) {
        const double t = 0.02 * std::pow(1.02, ti);
        mdt::DecodeOptions d;
        d.error = t;
        const Err err = compare(v, decode_all(e->bytes, d));
        const long double got = q == 2 ? err.rms : err.max;
        EXPECT_LE(got, static_cast<long double>(t * sigma))
            << mdt::model_name(model) << " q=" << q << " t=" << t << " ratio " << static_cast<double>(got / (t * sigma));
      }
    }
  }
}

// f64 samples far below f32's range: their nodal errors round to f32 subnormals or to 0
// (2^-150 absolutely), which a coarser decode must allow for: at sigma 1e-50 every stored
// error was 0 and a decode at 0.05 sigma took the root's mean (3.7 sigma off). And an Lq bound
// whose q-th power underflows binary64 is refused: at sigma 1e-170 under L2 the sums of
// squared errors vanished and the volume was pruned to its mean (RMS 1.0 sigma at 0.05).
TEST(Codec, TinyDoubleSamplesKeepTheirBounds) {
  std::mt19937 rng(5);
  std::normal_distribution<double> n(0, 1);
  auto make = [&](double scale) {
    const std::vector<uint64_t> dims = {16, 16, 16};
    Volume v = Volume::create(SampleType::f64, dims).value();
    for (uint64_t i = 0; i < v.sample_count(); ++i)
      v.set(i, scale * (std::sin(0.3 * static_cast<double>(i % 16)) + 0.2 * n(rng)));
    return v;
  };
  for (double scale : {1e-44, 1e-50, 1e-100}) {
    const Volume v = make(scale);
    const double sigma = mdt::compute_stats(v).stddev;
    auto e = mdt::encode(v, mdt::EncodeOptions::lossless());
    ASSERT_TRUE(e.is_ok()) << e.status().to_string();
    for (double t : {0.01, 0.05, 0.2, 1.0}) {
      mdt::DecodeOptions d;
      d.error = t;
      const Err err = compare(v, decode_all(e->bytes, d));
      EXPECT_LE(err.max, static_cast<long double>(t * sigma))
          << "scale " << scale << " t=" << t << " ratio " << static_cast<double>(err.max / (t * sigma));
    }
  }
  for (double scale : {1e-170, 1e-300}) {
    const Volume v = make(scale);
    mdt::EncodeOptions o = mdt::EncodeOptions::rms_error(0.05);
    auto e = mdt::encode(v, o);
    ASSERT_FALSE(e.is_ok()) << "scale " << scale;
    EXPECT_EQ(e.status().code(), mdt::Error::unsupported);
    EXPECT_NE(e.status().message().find("is below 1.42e-146, the least the L2 norm takes"), std::string::npos) << e.status().message();
    // L-infinity has no powers to underflow, and the other Lq norms are scaled by the
    // largest residual: q = 3 holds its bound on the same volume.
    const double sigma = mdt::compute_stats(v).stddev;
    for (double q : {std::numeric_limits<double>::infinity(), 3.0}) {
      o.norm_q = q;
      auto m = mdt::encode(v, o);
      ASSERT_TRUE(m.is_ok()) << m.status().to_string();
      const Volume d = decode_all(m->bytes);
      long double sum = 0, mx = 0;
      for (uint64_t i = 0; i < v.sample_count(); ++i) {
        const long double r = std::fabs(static_cast<long double>(d.get(i)) - static_cast<long double>(v.get(i))) / sigma;
        sum += r * r * r;
        mx = std::max(mx, r);
      }
      if (std::isinf(q)) EXPECT_LE(mx, 0.05L) << "scale " << scale;
      else EXPECT_LE(std::cbrt(sum / static_cast<long double>(v.sample_count())), 0.05L) << "scale " << scale;
    }
  }
  // L2 at sigma 1e-100: eps^2 of 1e-203 is well inside binary64.
  const Volume ok = make(1e-100);
  auto e = mdt::encode(ok, mdt::EncodeOptions::rms_error(0.05));
  ASSERT_TRUE(e.is_ok()) << e.status().to_string();
  EXPECT_LE(compare(ok, decode_all(e->bytes)).rms, static_cast<long double>(0.05 * mdt::compute_stats(ok).stddev));
}

// The time budget picks the deepest level whose drawn nodes x cost fit, with counting passes
// that stop early once over the budget: checked against plain depth-limited traversals, for
// budgets on both sides of every level's count, over the whole volume and in a region of one
// node a level (the first orthant of the centred tree: 1 node at depths 0 and 1, so "no more
// nodes than the depth before" must not be read as "nothing deeper to draw"; mdtrender's
// --time-budget with --region drew the root alone).
TEST(Codec, TimeBudgetPicksTheDeepestLevelThatFits) {
  const Volume v = make_blobs(SampleType::u8, {40, 36, 32});
  auto e = mdt::encode(v, mdt::EncodeOptions::lossless());
  ASSERT_TRUE(e.is_ok());
  auto r = mdt::Reader::open_memory(e->bytes);
  ASSERT_TRUE(r.is_ok());
  const int root = r->info().root_height;
  using Drawn = std::vector<std::pair<std::array<double, 3>, std::array<double, 3>>>;
  for (int with_region = 0; with_region < 2; ++with_region) {
    SCOPED_TRACE(with_region ? "region" : "whole volume");
    std::optional<mdt::Region> region;
    if (with_region) region = mdt::Region{{0, 0, 0}, {20, 18, 16}};
    std::vector<uint64_t> count;
    std::vector<Drawn> nodes;
    for (int d = 0; d <= root + 1; ++d) {
      mdt::TraversalOptions to;
      to.max_depth = d;
      to.region = region;
      Drawn drawn;
      auto st = mdt::traverse(*r, to, [&](const mdt::DrawNode& n) { drawn.emplace_back(n.lo, n.hi); });
      ASSERT_TRUE(st.is_ok());
      count.push_back(st->nodes_drawn);
      nodes.push_back(drawn);
    }
    if (with_region) {
      ASSERT_EQ(count[0], 1u);
      ASSERT_EQ(count[1], 1u) << "the region should be one node at depth 1";
      ASSERT_NE(nodes[0], nodes[1]);
    }
    for (int d = 0; d <= root; ++d)
      for (double budget : {static_cast<double>(count[d]), static_cast<double>(count[d]) + 0.5}) {
        mdt::TraversalOptions to;
        to.region = region;
        to.time_budget_ms = budget;
        to.cost_per_node_ms = 1;
        auto st = mdt::traverse(*r, to, [](const mdt::DrawNode&) {});
        ASSERT_TRUE(st.is_ok());
        int want = 0;
        for (int k = 0; k <= root + 1; ++k)
          if (static_cast<double>(count[k]) <= budget) want = k;
          else break;
        // A deeper depth that draws the same nodes limits nothing: the depth used is the first
        // that drew them (at most the root height: the deepest node is at depth root_height).
        while (want > 0 && nodes[want - 1] == nodes[want]) --want;
        EXPECT_LE(st->max_depth_used, root);
        EXPECT_EQ(st->max_depth_used, want) << "budget " << budget;
        EXPECT_EQ(st->nodes_drawn, count[want]);
      }
  }
}

// TraversalOptions::progress is the share of the walked samples whose nodes are done: each
// report is the whole percentage of the samples of the nodes drawn so far and the one being
// drawn (worked out here from the drawn boxes, clipped to the region), reports only grow, and
// the last is 1 once every node is drawn. Whole volume, a region, a 4-D slice, two threads, a
// time budget's counting passes (which report nothing), voxel models; the cell model's
// reports grow to 1 too.
TEST(Codec, TraversalProgressIsTheShareOfSamplesDone) {
  struct Case {
    const char* name;
    std::vector<uint64_t> dims;
    Model model;
    double error;
    std::optional<mdt::Region> region;
    std::vector<std::pair<int, uint64_t>> fixed;
    unsigned threads;
    bool budget;
  };
  const std::vector<Case> cases = {
      {"whole", {40, 36, 32}, Model::voxel_mean, 0, std::nullopt, {}, 1, false},
      {"lossy linear", {40, 36, 32}, Model::voxel_linear, 0.05, std::nullopt, {}, 1, false},
      {"region", {40, 36, 32}, Model::voxel_mean, 0, mdt::Region{{3, 5, 7}, {30, 20, 31}}, {}, 2, false},
      {"4-D slice", {20, 18, 16, 6}, Model::voxel_mean, 0.01, std::nullopt, {{3, 4}}, 1, true},
      {"cell", {24, 20, 18}, Model::cell_linear, 0.05, std::nullopt, {}, 1, false},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const Volume v = make_blobs(SampleType::u8, c.dims);
    auto eo = c.error > 0 ? mdt::EncodeOptions::max_error(c.error, c.model) : mdt::EncodeOptions::lossless(c.model);
    auto e = mdt::encode(v, eo);
    ASSERT_TRUE(e.is_ok()) << e.status().to_string();
    auto r = mdt::Reader::open_memory(e->bytes);
    ASSERT_TRUE(r.is_ok());
    mdt::TraversalOptions to;
    to.error = c.error > 0 ? 2 * c.error : 0;
    to.region = c.region;
    to.fixed = c.fixed;
    to.threads = c.threads;
    if (c.budget) {
      to.time_budget_ms = 1e6;
      to.cost_per_node_ms = 1;
    }
    std::array<uint64_t, 3> lo{0, 0, 0}, hi{c.dims[0], c.dims[1], c.dims[2]};
    if (c.region)
      for (std::size_t a = 0; a < 3; ++a) lo[a] = c.region->lo[a], hi[a] = c.region->hi[a];
    const double total = static_cast<double>((hi[0] - lo[0]) * (hi[1] - lo[1]) * (hi[2] - lo[2]));
    // Events in order: a progress report (>= 0) or a drawn node's clipped volume (< 0, negated).
    std::vector<double> events;
    to.progress = [&](double f) { events.push_back(f); };
    auto st = mdt::traverse(*r, to, [&](const mdt::DrawNode& n) {
      double vol = 1;
      for (std::size_t a = 0; a < 3; ++a)
        vol *= std::max(0.0, std::min(n.hi[a], static_cast<double>(hi[a])) - std::max(n.lo[a], static_cast<double>(lo[a])));
      events.push_back(-vol - 1);  // -1 keeps an empty box apart from a report of 0
    });
    ASSERT_TRUE(st.is_ok()) << st.status().to_string();
    ASSERT_FALSE(events.empty());
    EXPECT_EQ(events.back(), 1.0);
    double done = 0, last = -1;
    uint64_t reports = 0;
    for (std::size_t i = 0; i + 1 < events.size(); ++i) {
      if (events[i] < 0) {
        done -= events[i] + 1;
        continue;
      }
      ++reports;
      EXPECT_GT(events[i], last);
      EXPECT_LT(events[i], 1.0);
      last = events[i];
      if (c.model == Model::cell_linear) continue;
      // The node being decided is drawn next (no clipping callback: nothing is skipped whole).
      ASSERT_LT(events[i + 1], 0) << i;
      const double with_next = done - (events[i + 1] + 1);
      EXPECT_EQ(events[i], std::floor(std::min(99.0, 100 * with_next / total)) / 100) << i;
    }
    if (c.model != Model::cell_linear) {
      double all = 0;
      for (double x : events)
        if (x < 0) all -= x + 1;
      EXPECT_EQ(all, total);
    }
    EXPECT_GE(reports, 10u);
  }
}

// A viewer's page cache under a budget (TraversalOptions::page_cache_bytes): every frame draws
// what an unbounded cache draws, the cache never holds more than the budget after a frame,
// and a warm frame re-decodes what the budget dropped, and nothing when the budget holds all.
TEST(Codec, PageCacheBudgetBoundsTheCacheAndDrawsTheSame) {
  const Volume v = make_blobs(SampleType::u8, {40, 36, 32});
  mdt::EncodeOptions eo = mdt::EncodeOptions::lossless();
  eo.page_height = 3;  // 8^3 pages: many of them
  eo.record_height = 2;
  auto e = mdt::encode(v, eo);
  ASSERT_TRUE(e.is_ok());
  using Drawn = std::vector<std::tuple<std::array<double, 3>, std::array<double, 3>, std::array<double, 8>>>;
  auto frame = [](mdt::Reader& r, uint64_t budget, unsigned threads, Drawn& drawn) {
    mdt::TraversalOptions to;
    to.keep_page_cache = true;
    to.page_cache_bytes = budget;
    to.threads = threads;
    to.view_dir = {0.3, -0.5, 0.8};
    drawn.clear();
    auto st = mdt::traverse(r, to, [&](const mdt::DrawNode& n) { drawn.emplace_back(n.lo, n.hi, n.corner); });
    EXPECT_TRUE(st.is_ok()) << st.status().message();
    return st.is_ok() ? *st : mdt::TraversalStats{};
  };
  auto full = mdt::Reader::open_memory(e->bytes);
  ASSERT_TRUE(full.is_ok());
  Drawn want, got;
  const mdt::TraversalStats cold = frame(*full, 0, 1, want);
  const uint64_t all = full->cached_bytes();
  ASSERT_GT(cold.pages_decoded, 8u);
  ASSERT_GT(all, 0u);
  EXPECT_EQ(frame(*full, 0, 1, got).pages_decoded, 0u) << "an unbounded warm frame decodes nothing";
  EXPECT_EQ(got, want);
  EXPECT_EQ(full->cached_bytes(), all);
  for (unsigned threads : {1u, 2u}) {
    SCOPED_TRACE(threads);
    for (uint64_t budget : {all / 4, all / 2, all + 1}) {
      SCOPED_TRACE(budget);
      auto r = mdt::Reader::open_memory(e->bytes);
      ASSERT_TRUE(r.is_ok());
      for (int f = 0; f < 3; ++f) {
        const mdt::TraversalStats st = frame(*r, budget, threads, got);
        EXPECT_EQ(got, want) << "frame " << f;
        EXPECT_LE(r->cached_bytes(), budget) << "frame " << f;
        if (f == 0) EXPECT_EQ(st.pages_decoded, cold.pages_decoded);
        else if (budget > all) EXPECT_EQ(st.pages_decoded, 0u);
        else EXPECT_GT(st.pages_decoded, 0u) << "frame " << f << ": the budget dropped pages it needs";
      }
    }
  }
  // A budget that shrinks between frames trims the cache at once, before drawing.
  auto r = mdt::Reader::open_memory(e->bytes);
  ASSERT_TRUE(r.is_ok());
  frame(*r, 0, 1, got);
  EXPECT_EQ(r->cached_bytes(), all);
  frame(*r, all / 3, 1, got);
  EXPECT_EQ(got, want);
  EXPECT_LE(r->cached_bytes(), all / 3);
  // A decode between frames keeps the viewer's pages (it dropped them all).
  const uint64_t before = r->cached_bytes();
  mdt::DecodeOptions region;
  region.region = mdt::Region{{0, 0, 0}, {8, 8, 8}};
  ASSERT_TRUE(r->decode(region).is_ok());
  ASSERT_TRUE(r->decode().is_ok());
  EXPECT_EQ(r->cached_bytes(), before);
  // A budget just below the working set decodes again only about the part it cannot hold,
  // not all of it (dropping the least recently drawn page would: each warm frame meets the
  // pages in the order the last one did, so each would go just before it is needed), and so
  // does a time budget's counting passes, each of which walks the pages again (hunt 13: 5
  // decodes a page a frame).
  for (const bool timed : {false, true}) {
    SCOPED_TRACE(timed ? "time budget" : "no time budget");
    auto rb = mdt::Reader::open_memory(e->bytes);
    ASSERT_TRUE(rb.is_ok());
    mdt::TraversalOptions to;
    to.keep_page_cache = true;
    to.page_cache_bytes = all / 10 * 9;
    if (timed) {
      to.time_budget_ms = 1e9;  // every depth fits: the frame is the whole tree
      to.cost_per_node_ms = 1e-3;
    }
    uint64_t warm = 0;
    for (int f = 0; f < 4; ++f) {
      auto st = mdt::traverse(*rb, to, [](const mdt::DrawNode&) {});
      ASSERT_TRUE(st.is_ok());
      if (f > 0) warm = std::max(warm, st->pages_decoded);
    }
    // (A timed frame's counting passes each decode that part again.)
    EXPECT_LE(warm, cold.pages_decoded / (timed ? 2 : 6)) << "of " << cold.pages_decoded << " pages";
  }
}

// The selective traversal over a lossy file: above the file's threshold, every node it draws
// has a model within error * sigma of the original samples in its box, also the nodes rebuilt
// from a page's decoded samples (mean model: the drawn value is the box's constant).
TEST(Codec, TraversalDrawsNodesWithinItsThresholdOfTheOriginal) {
  const Volume v = make_blobs(SampleType::f32, {37, 32, 29});
  const double sigma = mdt::compute_stats(v).stddev;
  mdt::EncodeOptions o = mdt::EncodeOptions::max_error(0.02, Model::voxel_mean);
  o.page_height = 3;
  o.record_height = 2;
  auto e = mdt::encode(v, o);
  ASSERT_TRUE(e.is_ok()) << e.status().to_string();
  auto r = mdt::Reader::open_memory(e->bytes);
  ASSERT_TRUE(r.is_ok());
  for (double t : {0.05, 0.2, 1.0}) {
    mdt::TraversalOptions to;
    to.error = t;
    uint64_t boxes = 0, rebuilt_height = 0;
    long double worst = 0;
    auto st = mdt::traverse(*r, to, [&](const mdt::DrawNode& n) {
      if (n.height == 0) return;  // a single decoded sample: within the file's bound
      ++boxes;
      if (n.height < 2) ++rebuilt_height;  // below the record height: rebuilt from the page
      for (uint64_t z = static_cast<uint64_t>(n.lo[2]); z < static_cast<uint64_t>(n.hi[2]); ++z)
        for (uint64_t y = static_cast<uint64_t>(n.lo[1]); y < static_cast<uint64_t>(n.hi[1]); ++y)
          for (uint64_t x = static_cast<uint64_t>(n.lo[0]); x < static_cast<uint64_t>(n.hi[0]); ++x)
            worst = std::max(worst, std::fabs(static_cast<long double>(v.get(x + 37 * (y + 32 * z))) - n.corner[0]));
    });
    ASSERT_TRUE(st.is_ok()) << st.status().to_string();
    EXPECT_GT(rebuilt_height, 0u) << "t=" << t << ": some drawn nodes are rebuilt ones";
    // The drawn value is an f32 of the model: 2^-24 relative more.
    EXPECT_LE(static_cast<double>(worst), t * sigma * (1 + 1e-6)) << "t=" << t << " over " << boxes << " boxes";
  }
}

TEST(Codec, ConstantVolumeIsTinyAndExact) {
  mdt::SynthOptions so;
  so.dims = {64, 64, 64};
  so.type = SampleType::u8;
  so.value = 77;
  auto v = mdt::synthesize(mdt::SynthKind::constant, so);
  ASSERT_TRUE(v.is_ok());
  auto e = mdt::encode(v.value(), mdt::EncodeOptions::lossless());
  ASSERT_TRUE(e.is_ok());
  EXPECT_LT(e->bytes.size(), 1024u);
  Volume d = decode_all(e->bytes);
  EXPECT_EQ(0, std::memcmp(d.data(), v->data(), v->byte_size()));
}

// A file pruned with a region or a depth limit says that its bound holds only where the
// encoder was not limited (header flag 4; it claimed the bound everywhere, and a decode missed
// it by 248 on neghip); other files do not, and version 1 files, which cannot say, are refused.
TEST(Codec, RegionOrDepthLimitedFilesSaySo) {
  const Volume v = make_blobs(SampleType::u8, {24, 20, 16});
  auto limited = [&](const mdt::EncodeOptions& o) {
    auto e = mdt::encode(v, o);
    EXPECT_TRUE(e.is_ok()) << e.status().to_string();
    return mdt::Reader::open_memory(e->bytes).value().info().bound_limited;
  };
  mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
  EXPECT_FALSE(limited(o));
  mdt::EncodeOptions region = o;
  region.region = mdt::Region{{0, 0, 0}, {8, 8, 8}};
  EXPECT_TRUE(limited(region));
  auto e = mdt::encode(v, region);
  EXPECT_GT(compare(decode_all(e->bytes), v).max, 0) << "outside the region the bound does not hold";
  mdt::EncodeOptions depth = o;
  depth.max_depth = 1;
  EXPECT_TRUE(limited(depth));
  // Version 1 headers cannot say so: the encoder refuses to write such a file (it claimed its
  // bound everywhere, and info showed "error 0" for a file that decodes 248 off).
  for (mdt::EncodeOptions v1 : {region, depth}) {
    v1.format_version = 1;
    const auto r = mdt::encode(v, v1);
    ASSERT_FALSE(r.is_ok());
    EXPECT_EQ(r.status().code(), mdt::Error::invalid_argument);
    EXPECT_NE(r.status().message().find("needs format version 2"), std::string::npos) << r.status().message();
  }
}

// Lossless means bit-exact for floats too: negative zeros (which compare equal to +0 and so
// passed the error test as leaves, decoding as +0) and values below float's range (an f64
// 1e-310 beside 0 has a float nodal error of 0, so such a pair became a leaf decoding 0) come
// back bit for bit, in constant runs and mixed, with every model, codec choice and effort; and
// +0 beside the smallest subnormal, whose leaves' models can round to -0.
TEST(Codec, LosslessFloatsKeepNegativeZerosAndSubnormals) {
  for (SampleType t : {SampleType::f32, SampleType::f64}) {
    const double tiny = t == SampleType::f32 ? 1e-40 : 1e-310;  // subnormal in the type
    std::vector<Volume> cases;
    for (int pattern = 0; pattern < 3; ++pattern) {
      Volume v = Volume::create(t, std::vector<uint64_t>{20, 18, 17}).value();
      std::mt19937 rng(11 + pattern);
      const double pick[4] = {-0.0, 0.0, tiny, 2.5};
      for (uint64_t i = 0; i < v.sample_count(); ++i) {
        double x = pattern == 0 ? -0.0 : pick[rng() % 4];
        if (pattern == 2 && (i / 20) % 18 < 9) x = (i / 360) % 2 ? -0.0 : tiny;  // constant slabs
        v.set(i, x);
      }
      cases.push_back(std::move(v));
    }
    // The smallest subnormal beside +0 (hunt 16: f32 [1e-45, 0, 0, 0, 0]; the zeros' node came
    // out a tiny negative mean, -0 in the type, and they decoded as -0), 1-D and 3-D.
    const double least = t == SampleType::f32 ? static_cast<double>(std::numeric_limits<float>::denorm_min())
                                              : std::numeric_limits<double>::denorm_min();
    Volume five = Volume::create(t, std::vector<uint64_t>{5}).value();
    five.set(0, least);
    for (uint64_t i = 1; i < 5; ++i) five.set(i, 0.0);
    cases.push_back(std::move(five));
    Volume sparse = Volume::create(t, std::vector<uint64_t>{20, 18, 17}).value();
    for (uint64_t i = 0; i < sparse.sample_count(); ++i) sparse.set(i, i % 97 == 0 ? (i % 2 ? least : -least) : 0.0);
    cases.push_back(std::move(sparse));
    for (std::size_t c = 0; c < cases.size(); ++c) {
      const Volume& v = cases[c];
      for (Model m : {Model::voxel_mean, Model::voxel_linear, Model::cell_linear})
        for (mdt::CodecChoice codec : {mdt::CodecChoice::auto_select, mdt::CodecChoice::plain, mdt::CodecChoice::predictive})
          for (mdt::Effort e : {mdt::Effort::fast, mdt::Effort::balanced}) {
            SCOPED_TRACE(testing::Message() << mdt::sample_type_name(t) << " case " << c << " model " << static_cast<int>(m)
                                            << " codec " << static_cast<int>(codec) << " effort " << mdt::effort_name(e));
            mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
            o.model = m;
            o.codec = codec;
            o.effort = e;
            o.page_height = 3;  // several pages, leaves inside them and above
            auto r = mdt::encode(v, o);
            ASSERT_TRUE(r.is_ok()) << r.status().to_string();
            const Volume d = decode_all(r->bytes);
            ASSERT_EQ(d.byte_size(), v.byte_size());
            EXPECT_EQ(0, std::memcmp(d.data(), v.data(), v.byte_size()));
          }
    }
  }
}

// The report's errors are those of the decoded volume, also when whole subtrees above the
// pages are leaves (half the volume is a ramp plus a checkerboard of +-1, the other half blobs).
TEST(Codec, ReportedErrorsAreThoseOfTheDecodedVolume) {
  Volume blobs = make_blobs(SampleType::u8, {32, 32, 32});
  const std::vector<uint64_t> dims{32, 32, 32};
  Volume v = Volume::create(SampleType::u16, dims).value();
  for (uint64_t z = 0; z < 32; ++z)
    for (uint64_t y = 0; y < 32; ++y)
      for (uint64_t x = 0; x < 32; ++x) {
        const uint64_t i = x + 32 * (y + 32 * z);
        v.set(i, x < 16 ? 1000.0 + 3.0 * static_cast<double>(y) + ((x + y + z) % 2 ? 1 : -1) : 1000.0 + 4.0 * blobs.get(i));
      }
  for (Model m : {Model::voxel_mean, Model::voxel_linear, Model::cell_linear})
    for (double q : {2.0, std::numeric_limits<double>::infinity()}) {
      mdt::EncodeOptions o;
      o.model = m;
      o.norm_q = q;
      o.error = 1.5 / mdt::compute_stats(v).stddev * (m == Model::voxel_mean ? 50 : 1);
      o.page_height = 2;
      o.record_height = 1;
      auto e = mdt::encode(v, o);
      ASSERT_TRUE(e.is_ok()) << e.status().to_string();
      EXPECT_GT(e->report.leaves, 0u);
      const Err err = compare(v, decode_all(e->bytes));
      EXPECT_NEAR(static_cast<double>(err.rms), e->report.rmse, 1e-9) << model_name(m) << " q=" << q;
      EXPECT_NEAR(static_cast<double>(err.max), e->report.max_abs_error, 1e-9) << model_name(m) << " q=" << q;
      EXPECT_GT(err.max, 0) << model_name(m) << " q=" << q;
    }
  // Lossless inside a region, leaves outside it: the report must still see their error.
  mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
  o.region = mdt::Region::parse("0:16,0:32,0:32", 3).value();
  o.page_height = 2;
  auto e = mdt::encode(v, o);
  ASSERT_TRUE(e.is_ok()) << e.status().to_string();
  const Err err = compare(v, decode_all(e->bytes));
  EXPECT_GT(err.max, 0);
  EXPECT_NEAR(static_cast<double>(err.rms), e->report.rmse, 1e-9);
  EXPECT_NEAR(static_cast<double>(err.max), e->report.max_abs_error, 1e-9);
}

// 8-bit errors take 16-bit lanes in the error sums: the largest error (255) and rows longer
// than their 4096-sample blocks must still report what a brute-force comparison finds.
TEST(Codec, ReportedErrorsOfEightBitExtremes) {
  for (SampleType t : {SampleType::u8, SampleType::i8}) {
    const std::vector<uint64_t> dims{9000, 3, 2};
    Volume v = Volume::create(t, dims).value();
    const double lo = t == SampleType::u8 ? 0.0 : -128.0, hi = t == SampleType::u8 ? 255.0 : 127.0;
    for (uint64_t i = 0; i < v.sample_count(); ++i) v.set(i, i % 997 == 5 ? hi : lo);
    for (int depth : {0, 1, 2}) {
      mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
      o.max_depth = depth;  // leaves of the mean, near lo, over the whole rows
      auto e = mdt::encode(v, o);
      ASSERT_TRUE(e.is_ok()) << e.status().to_string();
      const Err err = compare(v, decode_all(e->bytes));
      EXPECT_EQ(err.max, 255) << sample_type_name(t) << " depth " << depth;
      EXPECT_EQ(e->report.max_abs_error, 255.0) << sample_type_name(t) << " depth " << depth;
      EXPECT_NEAR(static_cast<double>(err.rms), e->report.rmse, 1e-12 * (1 + e->report.rmse)) << sample_type_name(t);
    }
  }
}

// f64 samples beyond the float32 range of the stored coefficients and errors: one clear error
// naming the magnitude, for every bound (lossless too: before, 1e300 data said "error x sigma
// overflows"); within it, lossless is exact.
TEST(Codec, HugeDoubleSamplesAreRefusedWithTheirMagnitude) {
  for (double mag : {1e40, 1e300, 1.7e308}) {
    Volume v = Volume::create(SampleType::f64, std::vector<uint64_t>{6, 5, 4}).value();
    for (uint64_t i = 0; i < v.sample_count(); ++i) v.as<double>()[i] = (i % 3 == 0 ? -mag : mag) * (1.0 - 0.01 * static_cast<double>(i % 7));
    v.as<double>()[0] = -mag;
    for (double err : {0.0, 0.1}) {
      mdt::EncodeOptions o = err > 0 ? mdt::EncodeOptions::max_error(err) : mdt::EncodeOptions::lossless();
      auto e = mdt::encode(v, o);
      ASSERT_FALSE(e.is_ok()) << mag;
      EXPECT_EQ(e.code(), mdt::Error::unsupported) << e.status().to_string();
      EXPECT_NE(e.status().message().find("exceeds 3.40282e+38"), std::string::npos) << e.status().message();
    }
  }
  Volume ok = Volume::create(SampleType::f64, std::vector<uint64_t>{6, 5, 4}).value();
  for (uint64_t i = 0; i < ok.sample_count(); ++i) ok.as<double>()[i] = (i % 2 ? -1e37 : 1e37) * (1.0 + 1e-3 * static_cast<double>(i));
  auto e = mdt::encode(ok, mdt::EncodeOptions::lossless());
  ASSERT_TRUE(e.is_ok()) << e.status().to_string();
  EXPECT_EQ(compare(ok, decode_all(e->bytes)).max, 0.0L);
}

// A finite norm other than 2 bounds the Lq error (format-spec §9): brute force over the decoded
// volume in long double, for q = 1, 1.5 and 3 and each model. Every such q had been pruned
// by the L-infinity test, so --norm 1 wrote the --norm inf file; a looser norm now prunes more.
TEST(Codec, LqBoundsHoldAndPruneMoreThanLinf) {
  mdt::SynthOptions so;
  so.dims = {24, 20, 18};
  Volume v = mdt::synthesize(mdt::SynthKind::blobs, so).value();
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> noise(-0.02f, 0.02f);
  for (uint64_t i = 0; i < v.sample_count(); ++i) v.set(i, v.get(i) + noise(rng));
  const double sigma = mdt::compute_stats(v).stddev;
  for (Model m : {Model::voxel_mean, Model::voxel_linear, Model::cell_linear}) {
    mdt::EncodeOptions linf = mdt::EncodeOptions::max_error(0.3, m);
    linf.codec = mdt::CodecChoice::plain;
    auto ei = mdt::encode(v, linf);
    ASSERT_TRUE(ei.is_ok()) << ei.status().to_string();
    for (double q : {1.0, 1.5, 3.0}) {
      mdt::EncodeOptions o = linf;
      o.norm_q = q;
      auto e = mdt::encode(v, o);
      ASSERT_TRUE(e.is_ok()) << e.status().to_string();
      const Volume d = decode_all(e->bytes);
      long double sum = 0;
      for (uint64_t i = 0; i < v.sample_count(); ++i)
        sum += std::pow(std::fabs(static_cast<long double>(d.get(i)) - static_cast<long double>(v.get(i))),
                        static_cast<long double>(q));
      const long double lq = std::pow(sum / static_cast<long double>(v.sample_count()), 1.0L / q);
      EXPECT_LE(lq, static_cast<long double>(0.3 * sigma) * (1 + 1e-12L)) << model_name(m) << " q=" << q;
      EXPECT_GT(lq, 0.0L) << model_name(m) << " q=" << q;
      EXPECT_LT(e->bytes.size(), ei->bytes.size()) << model_name(m) << " q=" << q;
    }
  }
  // Residuals below double's normal range (f64 near 1e-300): the Lq errors are divided by
  // their largest residual, whose reciprocal overflows there; 0 * inf made them NaN and every
  // encode at q = 1 failed, lossless too.
  Volume tiny = Volume::create(SampleType::f64, std::vector<uint64_t>{6, 8, 6}).value();
  for (uint64_t i = 0; i < tiny.sample_count(); ++i) tiny.set(i, static_cast<double>(i % 5) * 0x1p-1030);
  mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
  o.norm_q = 1;
  auto e = mdt::encode(tiny, o);
  ASSERT_TRUE(e.is_ok()) << e.status().to_string();
  EXPECT_EQ(compare(tiny, decode_all(e->bytes)).max, 0.0L);
}

// The encode report's errors of f64 data near the bottom of double's range: their squares
// underflow (1e-301^2), so the report sums such errors in long double. It said rmse 0 for
// data near 1e-300 that a brute-force comparison puts at 7e-303.
TEST(Codec, ReportedErrorsOfTinyAndLargeDoubles) {
  for (double scale : {0x1p-1000, 0x1p-900, 0x1p-600, 1.0, 0x1p+100}) {
    Volume v = Volume::create(SampleType::f64, std::vector<uint64_t>{20, 18, 16}).value();
    uint64_t s = 7;
    for (uint64_t i = 0; i < v.sample_count(); ++i) {
      s = s * 6364136223846793005ull + 1442695040888963407ull;
      v.as<double>()[i] = scale * (1.0 + static_cast<double>(s >> 11) * 0x1p-53);
    }
    auto e = mdt::encode(v, mdt::EncodeOptions::max_error(0.2));
    ASSERT_TRUE(e.is_ok()) << e.status().to_string();
    const Err err = compare(v, decode_all(e->bytes));
    ASSERT_GT(err.rms, 0.0L) << scale;
    EXPECT_NEAR(e->report.rmse / static_cast<double>(err.rms), 1.0, 1e-9) << scale;
    EXPECT_EQ(e->report.max_abs_error, static_cast<double>(err.max)) << scale;
    EXPECT_LE(e->report.max_abs_error, e->report.eps) << scale;
  }
}

// Samples spanning more than FLT_MAX (+-FLT_MAX side by side): a linear model's slope leaves
// the float32 range of the stored coefficients. The encoder refuses it (before, the slope was
// clamped when stored while the node's error came from the unclamped fit, so a coarser decode
// put every sample 0.35 sigma off). The mean model's coefficients stay in range: its coarser
// decodes keep their bound.
TEST(Codec, LinearSlopesBeyondTheFloatRangeAreRefused) {
  const float big = std::numeric_limits<float>::max();
  Volume f = Volume::create(SampleType::f32, std::vector<uint64_t>{2, 2, 4}).value();
  for (uint64_t i = 0; i < f.sample_count(); ++i) f.as<float>()[i] = std::array<float, 4>{big, -big, 0, 1}[i % 4];
  Volume d = Volume::create(SampleType::f64, std::vector<uint64_t>{2, 2, 4}).value();
  for (uint64_t i = 0; i < d.sample_count(); ++i) d.as<double>()[i] = std::array<double, 4>{3e38, -3e38, 0, 1}[i % 4];
  for (const Volume* v : {&f, &d})
    for (Model m : {Model::voxel_linear, Model::cell_linear})
      for (double err : {0.0, 0.05}) {
        mdt::EncodeOptions o = err > 0 ? mdt::EncodeOptions::max_error(err, m) : mdt::EncodeOptions::lossless(m);
        auto e = mdt::encode(*v, o);
        ASSERT_FALSE(e.is_ok()) << sample_type_name(v->type()) << " " << static_cast<int>(m);
        EXPECT_EQ(e.code(), mdt::Error::unsupported);
        EXPECT_NE(e.status().message().find("float32 range"), std::string::npos) << e.status().message();
      }
  auto e = mdt::encode(f, mdt::EncodeOptions::lossless());
  ASSERT_TRUE(e.is_ok()) << e.status().to_string();
  const double sigma = e->report.sigma;
  for (double t : {0.05, 0.5}) {
    mdt::DecodeOptions o;
    o.error = t;
    EXPECT_LE(static_cast<double>(compare(f, decode_all(e->bytes, o)).max), t * sigma) << t;
  }
}

TEST(Codec, NaNSampleIsRejectedWithItsIndex) {
  Volume v = make_blobs(SampleType::f32, {4, 4, 4});
  v.as<float>()[21] = std::nanf("");
  auto e = mdt::encode(v, mdt::EncodeOptions::lossless());
  ASSERT_FALSE(e.is_ok());
  EXPECT_EQ(e.code(), mdt::Error::non_finite_sample);
  EXPECT_NE(e.status().message().find("21"), std::string::npos) << e.status().message();
}

// A centred tree (EncodeOptions::centred_tree, the default; header flag 2): on a 66^3 volume, whose halves
// fall one sample past the plain tree's split at 32, every 1/8 region [0, 33) or [33, 66) per
// axis is made of whole pages, and so reads little of the file; the plain file's [0, 33)^3 reads
// nearly all of it. Round trips, regions, coarser thresholds, threads and the flag hold;
// format version 1 keeps the paper's tree.
TEST(Codec, CentredTreeMakesEveryOctantWholePages) {
  const Volume v = make_blobs(SampleType::u8, {66, 66, 66});
  const double sigma = mdt::compute_stats(v).stddev;
  for (double err : {0.0, 0.05}) {
    SCOPED_TRACE(err);
    mdt::EncodeOptions o = err > 0 ? mdt::EncodeOptions::max_error(err) : mdt::EncodeOptions::lossless();
    o.page_height = 5;
    o.centred_tree = false;
    auto plain = mdt::encode(v, o);
    o.centred_tree = true;  // the default
    auto e = mdt::encode(v, o);
    EXPECT_EQ(e->bytes, mdt::encode(v, [&] { auto d = o; d.centred_tree = mdt::EncodeOptions{}.centred_tree; return d; }())->bytes);
    ASSERT_TRUE(plain.is_ok() && e.is_ok()) << e.status().to_string();
    auto r = mdt::Reader::open_memory(e->bytes);
    ASSERT_TRUE(r.is_ok());
    EXPECT_TRUE(r->info().centred_tree);
    EXPECT_FALSE(mdt::Reader::open_memory(plain->bytes)->info().centred_tree);
    const Volume full = decode_all(e->bytes);
    EXPECT_LE(compare(v, full).max, std::floor(err * sigma)) << "the bound";
    auto octant = [](const std::vector<uint8_t>& bytes, unsigned c, Volume* out) {
      auto rr = mdt::Reader::open_memory(bytes);
      mdt::DecodeOptions d;
      mdt::Region reg;
      for (int j = 0; j < 3; ++j) {
        reg.lo.push_back((c >> j) & 1 ? 33 : 0);
        reg.hi.push_back((c >> j) & 1 ? 66 : 33);
      }
      d.region = reg;
      auto part = rr->decode(d);
      EXPECT_TRUE(part.is_ok()) << part.status().to_string();
      if (out) *out = std::move(part.value());
      return static_cast<double>(rr->stats().bytes_read) / static_cast<double>(bytes.size());
    };
    for (unsigned c = 0; c < 8; ++c) {
      Volume part;
      EXPECT_LE(octant(e->bytes, c, &part), 0.30) << "octant " << c;
      ASSERT_EQ(part.dims(), (std::vector<uint64_t>{33, 33, 33}));
      for (uint64_t z = 0; z < 33; ++z)
        for (uint64_t y = 0; y < 33; ++y)
          for (uint64_t x = 0; x < 33; ++x) {
            const uint64_t ox = (c & 1) ? 33 : 0, oy = (c & 2) ? 33 : 0, oz = (c & 4) ? 33 : 0;
            ASSERT_EQ(part.get(x + 33 * (y + 33 * z)), full.get((x + ox) + 66 * ((y + oy) + 66 * (z + oz))));
          }
    }
    EXPECT_GE(octant(plain->bytes, 0, nullptr), 0.60) << "the plain tree's [0, 33)^3";
    // A coarser threshold decodes from the page trees rebuilt over the decoded samples, and
    // stays within its own bound of the original.
    mdt::DecodeOptions coarse;
    coarse.error = 0.2;
    EXPECT_LE(compare(v, decode_all(e->bytes, coarse)).max, 0.2 * sigma);
    o.threads = 2;
    auto t2 = mdt::encode(v, o);
    ASSERT_TRUE(t2.is_ok());
    EXPECT_EQ(t2->bytes, e->bytes) << "the same file on two threads";
  }
  mdt::EncodeOptions v1 = mdt::EncodeOptions::lossless();
  v1.format_version = 1;  // version 1 files hold the paper's tree whatever centred_tree says
  auto f1 = mdt::encode(v, v1);
  ASSERT_TRUE(f1.is_ok());
  EXPECT_FALSE(mdt::Reader::open_memory(f1->bytes)->info().centred_tree);
  EXPECT_EQ(compare(v, decode_all(f1->bytes)).max, 0.0L);
}

// ---- bad input: each case asserts the exact error ----
class BadFile : public ::testing::Test {
 protected:
  void SetUp() override {
    Volume v = make_blobs(SampleType::u8, {20, 20, 20});
    auto o = mdt::EncodeOptions::lossless();
    o.page_height = 3;
    o.format_version = 1;  // the hand-placed patches below use version 1's fixed-size fields
    auto e = mdt::encode(v, o);
    ASSERT_TRUE(e.is_ok());
    good = e->bytes;
  }
  static void put32(std::vector<uint8_t>& b, std::size_t at, uint32_t v) { std::memcpy(b.data() + at, &v, 4); }
  static void put64(std::vector<uint8_t>& b, std::size_t at, uint64_t v) { std::memcpy(b.data() + at, &v, 8); }
  static void fix_header_crc(std::vector<uint8_t>& b) { put32(b, 252, crc(b.data(), 252)); }
  static uint32_t crc(const uint8_t* p, std::size_t n) {
    uint32_t c = 0xFFFFFFFFu;
    for (std::size_t i = 0; i < n; ++i) {
      c ^= p[i];
      for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
    }
    return ~c;
  }
  static mdt::Error open_error(const std::vector<uint8_t>& b) {
    auto r = mdt::Reader::open_memory(b);
    if (!r) return r.code();
    auto v = r->decode();
    return v.code();
  }
  std::vector<uint8_t> good;
};

TEST_F(BadFile, Truncated) {
  for (std::size_t n : {std::size_t{0}, std::size_t{5}, std::size_t{100}, std::size_t{300}, good.size() - 1}) {
    std::vector<uint8_t> b(good.begin(), good.begin() + static_cast<std::ptrdiff_t>(n));
    const mdt::Error e = open_error(b);
    EXPECT_TRUE(e == mdt::Error::truncated || e == mdt::Error::bad_magic) << n << " " << mdt::error_name(e);
    if (n >= 8) EXPECT_EQ(e, mdt::Error::truncated) << n;
  }
}
TEST_F(BadFile, WrongMagic) {
  auto b = good;
  b[1] = 'X';
  EXPECT_EQ(open_error(b), mdt::Error::bad_magic);
}
TEST_F(BadFile, FutureVersion) {
  auto b = good;
  b[8] = static_cast<uint8_t>(mdt::kFormatVersion + 1);
  fix_header_crc(b);
  EXPECT_EQ(open_error(b), mdt::Error::unsupported_version);
  b[8] = 0;
  fix_header_crc(b);
  EXPECT_EQ(open_error(b), mdt::Error::unsupported_version);
}
TEST_F(BadFile, ReservedBits) {
  auto b = good;
  b[12] |= 0x80;
  fix_header_crc(b);
  EXPECT_EQ(open_error(b), mdt::Error::reserved_bits);
}
// Header flag 2 (a centred tree) exists from format version 2 on: in a version 1 file it is a
// reserved bit.
TEST_F(BadFile, CentredFlagInVersionOne) {
  auto b = good;
  b[12] |= 2;
  fix_header_crc(b);
  EXPECT_EQ(open_error(b), mdt::Error::reserved_bits);
}

TEST_F(BadFile, HeaderChecksum) {
  auto b = good;
  b[200] ^= 1;
  EXPECT_EQ(open_error(b), mdt::Error::checksum_mismatch);
}
TEST_F(BadFile, PageChecksum) {
  auto b = good;
  b[b.size() - 3] ^= 0x10;
  EXPECT_EQ(open_error(b), mdt::Error::checksum_mismatch);
}
TEST_F(BadFile, DimsProductOverflows) {
  auto b = good;
  put64(b, 32, uint64_t{1} << 31);
  put64(b, 40, uint64_t{1} << 31);
  put64(b, 48, uint64_t{1} << 31);
  fix_header_crc(b);
  mdt::DecodeLimits lim;
  lim.max_samples = UINT64_MAX;
  auto r = mdt::Reader::open_memory(b, lim);
  ASSERT_FALSE(r.is_ok());
  EXPECT_EQ(r.code(), mdt::Error::size_overflow) << r.status().to_string();
}
TEST_F(BadFile, SizeOverLimit) {
  mdt::DecodeLimits lim;
  lim.max_samples = 1000;
  auto r = mdt::Reader::open_memory(good, lim);
  ASSERT_FALSE(r.is_ok());
  EXPECT_EQ(r.code(), mdt::Error::limit_exceeded);
}
TEST_F(BadFile, LinkPointingBackwards) {
  // The first top record is the root; make its child link point at itself and fix the CRC
  // of the top-node section so only the structural check can catch it.
  auto b = good;
  uint64_t top_off;
  std::memcpy(&top_off, b.data() + 256 + 8, 8);
  uint64_t top_size;
  std::memcpy(&top_size, b.data() + 256 + 16, 8);
  put32(b, top_off, 0);
  put32(b, 256 + 24, crc(b.data() + top_off, top_size));
  // Section table CRC follows the entries.
  uint32_t nsec;
  std::memcpy(&nsec, b.data() + 240, 4);
  put32(b, 256 + nsec * 32, crc(b.data() + 256, nsec * 32));
  EXPECT_EQ(open_error(b), mdt::Error::bad_link);
}
// ---- format version 2 (format-spec §6.1, §6.2, §7.2): compressed top records, compact
// page index entries and sample block headers ----

// Both versions hold the same tree and samples: the same pages, the same decode (whole and
// region), the same page codecs; version 2 is smaller by its compact page index entries and
// sample block headers (at least 25 bytes a page). Versions outside 1..kFormatVersion are refused.
TEST(FormatVersions, BothDecodeTheSameAndVersionTwoIsSmaller) {
  const Volume v = make_blobs(SampleType::u8, {40, 36, 30});
  for (double err : {0.0, 0.05}) {
    SCOPED_TRACE(err);
    std::vector<uint8_t> file[3];
    for (int ver : {1, 2}) {
      mdt::EncodeOptions o = err > 0 ? mdt::EncodeOptions::max_error(err) : mdt::EncodeOptions::lossless();
      o.centred_tree = false;  // the paper's tree, which the expectations were worked out for
      o.page_height = 3;
      // Each page keeps its leaves: the unpruned candidate is kept by size, and the sizes of
      // the two versions differ, so it could be kept in one and not the other.
      o.try_unpruned_pages = false;
      o.format_version = static_cast<uint16_t>(ver);
      auto e = mdt::encode(v, o);
      ASSERT_TRUE(e.is_ok()) << e.status().to_string();
      file[ver] = e->bytes;
      EXPECT_EQ(mdt::Reader::open_memory(file[ver])->info().format_version, ver);
    }
    auto r1 = mdt::Reader::open_memory(file[1]);
    auto r2 = mdt::Reader::open_memory(file[2]);
    ASSERT_TRUE(r1.is_ok() && r2.is_ok());
    const uint64_t pages = r2->info().pages;
    ASSERT_EQ(r1->info().pages, pages);
    ASSERT_GE(pages, 60u);
    const auto d1 = decode_all(file[1]), d2 = decode_all(file[2]);
    ASSERT_EQ(d1.byte_size(), d2.byte_size());
    EXPECT_EQ(0, std::memcmp(d1.data(), d2.data(), d1.byte_size()));
    EXPECT_LE(compare(v, d2).max, static_cast<long double>(r2->info().eps));
    const auto s1 = r1->page_stats(), s2 = r2->page_stats();
    ASSERT_EQ(s1.size(), s2.size());
    for (std::size_t p = 0; p < s1.size(); ++p) {
      EXPECT_EQ(s1[p].codec, s2[p].codec) << p;
      EXPECT_EQ(s1[p].retained_samples, s2[p].retained_samples) << p;
      EXPECT_EQ(s1[p].record_bytes, s2[p].record_bytes) << p;
      // The block header: 16 bytes against the codec byte and three varints.
      EXPECT_GE(s1[p].sample_bytes, s2[p].sample_bytes + 8) << p;
    }
    mdt::DecodeOptions dop;
    dop.region = mdt::Region::parse("5:23,0:17,11:30", 3).value();
    const auto g1 = decode_all(file[1], dop), g2 = decode_all(file[2], dop);
    ASSERT_EQ(g1.byte_size(), g2.byte_size());
    EXPECT_EQ(0, std::memcmp(g1.data(), g2.data(), g1.byte_size()));
    EXPECT_GE(static_cast<double>(file[1].size() - file[2].size()), 25.0 * static_cast<double>(pages));
  }
  for (int bad : {0, mdt::kFormatVersion + 1}) {
    mdt::EncodeOptions o;
    o.format_version = static_cast<uint16_t>(bad);
    EXPECT_EQ(mdt::encode(v, o).code(), mdt::Error::invalid_argument) << bad;
  }
}

// Hand-built version 2 files: the sections of a valid file rewritten, every offset, size and
// checksum fixed, so that only the structural checks can object.
class CompactFile : public BadFile {
 protected:
  void SetUp() override {
    const Volume v = make_blobs(SampleType::u8, {20, 20, 20});
    auto o = mdt::EncodeOptions::lossless();
    o.page_height = 3;
    o.record_height = 2;  // pages with records and without
    o.centred_tree = false;  // version 1 holds the paper's tree: the same tree in both files
    good = mdt::encode(v, o).value().bytes;
    o.format_version = 1;
    v1 = mdt::encode(v, o).value().bytes;
    decoded = decode_all(good);
  }
  struct Sec { uint32_t type, flags; std::vector<uint8_t> bytes; };
  static std::vector<Sec> sections(const std::vector<uint8_t>& b) {
    uint32_t n;
    std::memcpy(&n, b.data() + 240, 4);
    std::vector<Sec> out;
    for (uint32_t i = 0; i < n; ++i) {
      const uint8_t* e = b.data() + 256 + i * 32;
      Sec s;
      uint64_t off, size;
      std::memcpy(&s.type, e, 4);
      std::memcpy(&s.flags, e + 4, 4);
      std::memcpy(&off, e + 8, 8);
      std::memcpy(&size, e + 16, 8);
      s.bytes.assign(b.begin() + static_cast<std::ptrdiff_t>(off), b.begin() + static_cast<std::ptrdiff_t>(off + size));
      out.push_back(std::move(s));
    }
    return out;
  }
  static std::vector<uint8_t>& section(std::vector<Sec>& s, uint32_t type) {
    for (auto& x : s)
      if (x.type == type) return x.bytes;
    throw std::runtime_error("no section");
  }
  // The file laid out again from `good`'s header and these sections (format-spec §5, §6).
  std::vector<uint8_t> assemble(const std::vector<Sec>& secs) const {
    std::vector<uint8_t> b(good.begin(), good.begin() + 256);
    const std::size_t n = secs.size();
    b.resize(256 + n * 32 + 4);
    uint64_t off = b.size();
    for (std::size_t i = 0; i < n; ++i) {
      uint8_t* e = b.data() + 256 + i * 32;
      const uint64_t size = secs[i].bytes.size();
      const uint32_t c = secs[i].type == 3 ? 0 : crc(secs[i].bytes.data(), size), zero = 0;
      std::memcpy(e, &secs[i].type, 4);
      std::memcpy(e + 4, &secs[i].flags, 4);
      std::memcpy(e + 8, &off, 8);
      std::memcpy(e + 16, &size, 8);
      std::memcpy(e + 24, &c, 4);
      std::memcpy(e + 28, &zero, 4);
      off += size;
    }
    put32(b, 256 + n * 32, crc(b.data() + 256, n * 32));
    for (const auto& s : secs) b.insert(b.end(), s.bytes.begin(), s.bytes.end());
    return b;
  }
  // A zlib stream (RFC 1950) of stored deflate blocks: written here, not by zlib.
  static std::vector<uint8_t> stored_zlib(const std::vector<uint8_t>& raw) {
    std::vector<uint8_t> z{0x78, 0x01};
    std::size_t at = 0;
    do {
      const std::size_t len = std::min<std::size_t>(raw.size() - at, 65535);
      z.push_back(at + len == raw.size() ? 1 : 0);
      z.push_back(static_cast<uint8_t>(len));
      z.push_back(static_cast<uint8_t>(len >> 8));
      z.push_back(static_cast<uint8_t>(~len));
      z.push_back(static_cast<uint8_t>(~len >> 8));
      z.insert(z.end(), raw.begin() + static_cast<std::ptrdiff_t>(at), raw.begin() + static_cast<std::ptrdiff_t>(at + len));
      at += len;
    } while (at < raw.size());
    uint32_t a = 1, bb = 0;
    for (uint8_t c : raw) { a = (a + c) % 65521; bb = (bb + a) % 65521; }
    const uint32_t adler = (bb << 16) | a;
    for (int i = 3; i >= 0; --i) z.push_back(static_cast<uint8_t>(adler >> (8 * i)));
    return z;
  }
  struct Entry { uint64_t rstored, sstored, count; uint32_t rcrc, scrc; };
  static uint64_t get_varint(const std::vector<uint8_t>& b, std::size_t& at) {
    uint64_t v = 0;
    for (int sh = 0;; sh += 7) {
      const uint8_t c = b.at(at++);
      v |= uint64_t{c & 0x7fu} << sh;
      if (!(c & 0x80)) return v;
    }
  }
  static void put_varint(std::vector<uint8_t>& b, uint64_t v) {
    for (; v >= 0x80; v >>= 7) b.push_back(static_cast<uint8_t>(v | 0x80));
    b.push_back(static_cast<uint8_t>(v));
  }
  static std::vector<Entry> entries(const std::vector<uint8_t>& idx) {
    std::vector<Entry> out;
    for (std::size_t at = 0; at < idx.size();) {
      Entry e{};
      e.rstored = get_varint(idx, at);
      e.sstored = get_varint(idx, at);
      e.count = get_varint(idx, at);
      if (e.rstored > 0) { std::memcpy(&e.rcrc, idx.data() + at, 4); at += 4; }
      std::memcpy(&e.scrc, idx.data() + at, 4);
      at += 4;
      out.push_back(e);
    }
    return out;
  }
  static std::vector<uint8_t> index_bytes(const std::vector<Entry>& es) {
    std::vector<uint8_t> b;
    for (const auto& e : es) {
      put_varint(b, e.rstored);
      put_varint(b, e.sstored);
      put_varint(b, e.count);
      auto put = [&](uint32_t v) { for (int i = 0; i < 4; ++i) b.push_back(static_cast<uint8_t>(v >> (8 * i))); };
      if (e.rstored > 0) put(e.rcrc);
      put(e.scrc);
    }
    return b;
  }
  std::vector<uint8_t> v1;
  Volume decoded;
};

// The version 2 top section is version 1's records as one zlib stream, and the index entries
// hold what this test reads from them: rebuilt from those readings the file is unchanged,
// and a top section of stored deflate blocks (not zlib's own output) decodes the same.
TEST_F(CompactFile, SectionsAreWhatTheSpecSays) {
  auto secs = sections(good);
  EXPECT_EQ(assemble(secs), good);
  auto idx = section(secs, 2);
  EXPECT_EQ(index_bytes(entries(idx)), idx);
  uint64_t pages;
  std::memcpy(&pages, good.data() + 224, 8);
  EXPECT_EQ(entries(idx).size(), pages);
  uint64_t covered = 0;
  for (const auto& e : entries(idx)) covered += e.rstored + e.sstored;
  EXPECT_EQ(covered, section(secs, 3).size());
  auto v1secs = sections(v1);
  section(secs, 1) = stored_zlib(section(v1secs, 1));
  const auto b = assemble(secs);
  ASSERT_TRUE(mdt::check_memory(b).is_ok()) << mdt::check_memory(b).to_string();
  const Volume d = decode_all(b);
  EXPECT_EQ(0, std::memcmp(d.data(), decoded.data(), d.byte_size()));
}

// A version 2 predictive payload is the version 1 payload without Sample_Type, Eps and
// Coded_Count (mdt-format.md §7.3), which version 1 files show to be the file's sample type,
// its Error_Bound (floored for integers) and the page's Retained_Count.
TEST_F(CompactFile, PredictivePayloadsLeaveOutWhatTheFileGives) {
  for (double err : {0.0, 0.03}) {
    SCOPED_TRACE(err);
    const Volume v = make_blobs(SampleType::i16, {20, 18, 16});
    mdt::EncodeOptions o = err > 0 ? mdt::EncodeOptions::max_error(err) : mdt::EncodeOptions::lossless();
    o.page_height = 3;
    o.codec = mdt::CodecChoice::predictive;
    o.try_unpruned_pages = false;
    o.format_version = 2;
    o.centred_tree = false;  // the tree of the version 1 file
    const auto f2 = mdt::encode(v, o).value().bytes;
    o.format_version = 1;
    const auto f1 = mdt::encode(v, o).value().bytes;
    auto s1 = sections(f1), s2 = sections(f2);
    const auto& idx1 = section(s1, 2);
    const auto es2 = entries(section(s2, 2));
    const auto& dat1 = section(s1, 3);
    const auto& dat2 = section(s2, 3);
    double eps;
    std::memcpy(&eps, f1.data() + 176, 8);
    ASSERT_EQ(idx1.size(), es2.size() * 32);
    uint64_t at2 = 0;
    int predictive = 0;
    for (std::size_t p = 0; p < es2.size(); ++p) {
      uint64_t off1;
      uint32_t rs1, ss1;
      std::memcpy(&off1, idx1.data() + p * 32, 8);
      std::memcpy(&rs1, idx1.data() + p * 32 + 8, 4);
      std::memcpy(&ss1, idx1.data() + p * 32 + 16, 4);
      const uint8_t* b1 = dat1.data() + off1 + rs1;
      uint32_t st1, retained;
      std::memcpy(&st1, b1 + 4, 4);
      std::memcpy(&retained, b1 + 12, 4);
      const std::vector<uint8_t> pay1(b1 + 16 + st1, b1 + ss1);
      std::size_t q = at2 + es2[p].rstored;
      const std::size_t block2 = q;
      ASSERT_EQ(dat2[q], b1[0]) << "page " << p << ": the same codec";
      ++q;
      const uint64_t st2 = get_varint(dat2, q);
      get_varint(dat2, q);
      EXPECT_EQ(get_varint(dat2, q), retained);
      q += st2;
      const std::vector<uint8_t> pay2(dat2.begin() + static_cast<std::ptrdiff_t>(q),
                                      dat2.begin() + static_cast<std::ptrdiff_t>(block2 + es2[p].sstored));
      at2 += es2[p].rstored + es2[p].sstored;
      if (b1[0] != 3) continue;
      ++predictive;
      ASSERT_GE(pay1.size(), 15u);
      EXPECT_EQ(pay1[2], 4) << "Sample_Type i16";
      double e;
      std::memcpy(&e, pay1.data() + 4, 8);
      EXPECT_EQ(e, std::floor(eps)) << p;
      std::size_t c = 14;
      EXPECT_EQ(get_varint(pay1, c), retained) << p;
      std::vector<uint8_t> want{pay1[0], pay1[1], pay1[3], pay1[12], pay1[13]};
      want.insert(want.end(), pay1.begin() + static_cast<std::ptrdiff_t>(c), pay1.end());
      EXPECT_EQ(pay2, want) << "page " << p;
    }
    EXPECT_GT(predictive, 0);
    EXPECT_EQ(0, std::memcmp(decode_all(f1).data(), decode_all(f2).data(), v.byte_size()));
  }
}

TEST_F(CompactFile, TopRecordsAreCheckedAfterInflating) {
  auto v1secs = sections(v1);
  const std::vector<uint8_t> raw = section(v1secs, 1);
  {  // the root's child link pointing at itself
    auto secs = sections(good);
    auto r = raw;
    put32(r, 0, 0);
    section(secs, 1) = stored_zlib(r);
    EXPECT_EQ(open_error(assemble(secs)), mdt::Error::bad_link);
  }
  {  // a record short, or a byte more
    auto secs = sections(good);
    section(secs, 1) = stored_zlib(std::vector<uint8_t>(raw.begin(), raw.end() - 13));
    EXPECT_EQ(open_error(assemble(secs)), mdt::Error::corrupt_data);
    auto longer = raw;
    longer.push_back(0);
    section(secs, 1) = stored_zlib(longer);
    EXPECT_EQ(open_error(assemble(secs)), mdt::Error::corrupt_data);
  }
  {  // bytes after the stream, or no zlib stream at all
    auto secs = sections(good);
    section(secs, 1).push_back(0);
    EXPECT_EQ(open_error(assemble(secs)), mdt::Error::corrupt_data);
    section(secs, 1) = raw;
    EXPECT_EQ(open_error(assemble(secs)), mdt::Error::corrupt_data);
  }
}

TEST_F(CompactFile, MalformedIndexEntriesAreRefused) {
  const auto secs0 = sections(good);
  auto with_index = [&](const std::vector<uint8_t>& idx) {
    auto secs = secs0;
    section(secs, 2) = idx;
    return open_error(assemble(secs));
  };
  const auto idx = section(const_cast<std::vector<Sec>&>(secs0), 2);
  const auto es = entries(idx);
  ASSERT_GE(es.size(), 8u);
  auto tail = idx;
  tail.push_back(0);
  EXPECT_EQ(with_index(tail), mdt::Error::corrupt_data);
  EXPECT_EQ(with_index(std::vector<uint8_t>(idx.begin(), idx.end() - 1)), mdt::Error::corrupt_data);
  EXPECT_EQ(with_index({}), mdt::Error::corrupt_data);
  {  // the same value spelled one byte longer: its last group gets 0x80 and a zero group follows
    auto b = idx;
    std::size_t at = 0;
    get_varint(b, at);  // records stored
    get_varint(b, at);  // samples stored: ends at `at`
    b[at - 1] |= 0x80;
    b.insert(b.begin() + static_cast<std::ptrdiff_t>(at), uint8_t{0});
    EXPECT_EQ(with_index(b), mdt::Error::corrupt_data);
  }
  {  // records without a size, and a size without records
    auto e = es;
    std::size_t with_records = 0;
    while (with_records < e.size() && e[with_records].rstored == 0) ++with_records;
    ASSERT_LT(with_records, e.size()) << "the test file needs a page with records";
    e[with_records].sstored += e[with_records].rstored;
    e[with_records].rstored = 0;
    EXPECT_EQ(with_index(index_bytes(e)), mdt::Error::corrupt_data);
    e = es;
    e[with_records].count = 0;
    EXPECT_EQ(with_index(index_bytes(e)), mdt::Error::corrupt_data);
  }
  {  // a page moved by a byte: it no longer matches its checksum
    auto e = es;
    e[0].sstored += 1;
    e[1].sstored -= 1;
    EXPECT_EQ(with_index(index_bytes(e)), mdt::Error::checksum_mismatch);
    e = es;
    e.back().sstored += 1;  // past the page data
    EXPECT_EQ(with_index(index_bytes(e)), mdt::Error::bad_link);
  }
  {  // a field beyond 32 bits
    auto e = es;
    e[0].count = uint64_t{1} << 33;
    EXPECT_EQ(with_index(index_bytes(e)), mdt::Error::corrupt_data);
  }
}

// A malformed version 2 sample block (mdt-format.md §7.3) is refused with an error that says
// what is wrong; each case replaces one page's block and fixes its size and checksum.
TEST_F(CompactFile, MalformedSampleBlocksSayWhatIsWrong) {
  const auto secs0 = sections(good);
  const auto es0 = entries(section(const_cast<std::vector<Sec>&>(secs0), 2));
  const auto dat0 = section(const_cast<std::vector<Sec>&>(secs0), 3);
  std::vector<std::vector<uint8_t>> blocks;
  for (uint64_t at = 0; const auto& e : es0) {
    const auto b = dat0.begin() + static_cast<std::ptrdiff_t>(at + e.rstored);
    blocks.emplace_back(b, b + static_cast<std::ptrdiff_t>(e.sstored));
    at += e.rstored + e.sstored;
  }
  auto with_block = [&](std::size_t p, const std::vector<uint8_t>& block) {
    auto secs = secs0;
    auto es = es0;
    std::vector<uint8_t> dat;
    for (uint64_t at = 0, i = 0; i < es.size(); ++i) {
      const auto r = dat0.begin() + static_cast<std::ptrdiff_t>(at);
      dat.insert(dat.end(), r, r + static_cast<std::ptrdiff_t>(es[i].rstored));
      const auto& b = i == p ? block : blocks[i];
      dat.insert(dat.end(), b.begin(), b.end());
      at += es[i].rstored + es[i].sstored;
      es[i].sstored = b.size();
      es[i].scrc = crc(b.data(), b.size());
    }
    section(secs, 2) = index_bytes(es);
    section(secs, 3) = dat;
    const auto f = assemble(secs);
    auto r = mdt::Reader::open_memory(f);
    if (!r) return r.status();
    return r->decode().status();
  };
  EXPECT_TRUE(with_block(0, blocks[0]).is_ok()) << "the file rebuilt unchanged decodes";
  std::size_t pred = 0;  // a page the predictive codec coded (codec 3), with a non-empty payload
  while (pred < blocks.size() && blocks[pred][0] != 3) ++pred;
  ASSERT_LT(pred, blocks.size()) << "the test file needs a predictive page";
  auto expect = [&](const std::vector<uint8_t>& block, mdt::Error code, const std::string& words) {
    const mdt::Status st = with_block(pred, block);
    EXPECT_EQ(st.code(), code) << st.to_string();
    EXPECT_NE(st.message().find(words), std::string::npos) << st.to_string();
  };
  const uint8_t codec = blocks[pred][0];
  expect({}, mdt::Error::truncated, "sample block is empty");
  expect({codec}, mdt::Error::truncated, "sample block header is cut off");
  expect({codec, 0, 0x80}, mdt::Error::truncated, "sample block header is cut off");
  std::vector<uint8_t> big{codec};
  put_varint(big, uint64_t{1} << 33);
  big.insert(big.end(), {0, 0});
  expect(big, mdt::Error::corrupt_data, "sample block header field exceeds 32 bits");
  // The header as it is, then only four payload bytes.
  std::size_t q = 1;
  const uint64_t st = get_varint(blocks[pred], q);
  get_varint(blocks[pred], q);
  get_varint(blocks[pred], q);
  std::vector<uint8_t> shortp(blocks[pred].begin(), blocks[pred].begin() + static_cast<std::ptrdiff_t>(q + st));
  ASSERT_GE(blocks[pred].size(), shortp.size() + 5);
  shortp.insert(shortp.end(), blocks[pred].begin() + static_cast<std::ptrdiff_t>(q + st),
                blocks[pred].begin() + static_cast<std::ptrdiff_t>(q + st + 4));
  expect(shortp, mdt::Error::truncated, "predictive payload is shorter than its 5-byte header");
}

// ---- the optional SPACE_FRAME section (format-spec §6.3) ----
class SpaceFrameFile : public BadFile {
 protected:
  void SetUp() override {
    v = make_blobs(SampleType::u8, {20, 12, 10});
    frame = mdt::SpaceFrame{"left-posterior-superior", 3, {1, 2, 3}, {{0.5, 0, 0}, {0, 0, -2}, {0, 1.5, 0}},
                            {{1, 0, 0}, {0, 0, 1}, {0, -1, 0}}};
    v.set_frame(frame);
    ASSERT_TRUE(v.set_spacing({0.5, 2, 1.5}).is_ok());
    auto o = mdt::EncodeOptions::lossless();
    o.page_height = 3;
    auto e = mdt::encode(v, o);
    ASSERT_TRUE(e.is_ok()) << e.status().to_string();
    good = e->bytes;
  }
  // Byte offset of the section table entry of `type`, or 0.
  std::size_t entry_of(const std::vector<uint8_t>& b, uint32_t type) const {
    uint32_t n;
    std::memcpy(&n, b.data() + 240, 4);
    for (uint32_t i = 0; i < n; ++i) {
      uint32_t t;
      std::memcpy(&t, b.data() + 256 + i * 32, 4);
      if (t == type) return 256 + i * 32;
    }
    return 0;
  }
  // `file` with byte `at` of its section of `type` rewritten, that section's CRC and the
  // table's fixed, so that only the section's own checks can catch it.
  std::vector<uint8_t> with_section_byte(std::vector<uint8_t> b, uint32_t type, std::size_t at, uint8_t value) const {
    const std::size_t e = entry_of(b, type);
    uint64_t off, size;
    std::memcpy(&off, b.data() + e + 8, 8);
    std::memcpy(&size, b.data() + e + 16, 8);
    b[off + at] = value;
    put32(b, e + 24, crc(b.data() + off, size));
    uint32_t n;
    std::memcpy(&n, b.data() + 240, 4);
    put32(b, 256 + n * 32, crc(b.data() + 256, n * 32));
    return b;
  }
  std::vector<uint8_t> with_frame_byte(std::size_t at, uint8_t value) const { return with_section_byte(good, 17, at, value); }
  // The section entry of `type` has the optional flag (bit 0) and nothing else.
  bool flagged_optional(const std::vector<uint8_t>& b, uint32_t type) const {
    const std::size_t e = entry_of(b, type);
    uint32_t flags = 0;
    if (e != 0) std::memcpy(&flags, b.data() + e + 4, 4);
    return e != 0 && flags == 1u;
  }
  Volume v;
  mdt::SpaceFrame frame;
};

TEST_F(SpaceFrameFile, IsKeptAndMovedWithRegionsAndSlices) {
  auto r = mdt::Reader::open_memory(good);
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  ASSERT_TRUE(r->info().frame.has_value());
  EXPECT_EQ(*r->info().frame, frame);
  EXPECT_EQ(r->info().spacing, (std::vector<double>{0.5, 2, 1.5}));
  Volume all = decode_all(good);
  EXPECT_EQ(all.frame(), frame);
  EXPECT_EQ(all.spacing(), (std::vector<double>{0.5, 2, 1.5}));

  // The region's first sample (4, 2, 5) lies at origin + 4 d0 + 2 d1 + 5 d2, worked by hand.
  mdt::DecodeOptions d;
  d.region = mdt::Region{{4, 2, 5}, {9, 12, 10}};
  Volume reg = decode_all(good, d);
  ASSERT_TRUE(reg.frame().has_value());
  EXPECT_EQ(reg.frame()->origin, (std::vector<double>{3, 9.5, -1}));
  EXPECT_EQ(reg.frame()->directions, frame.directions);
  EXPECT_EQ(reg.frame()->measurement_frame, frame.measurement_frame);

  // A slice drops the fixed axis' direction and moves the origin along it.
  mdt::DecodeOptions sl;
  sl.fixed = {{2, 5}};
  Volume s = decode_all(good, sl);
  ASSERT_EQ(s.rank(), 2);
  ASSERT_TRUE(s.frame().has_value());
  EXPECT_EQ(s.frame()->origin, (std::vector<double>{1, 9.5, 3}));
  EXPECT_EQ(s.frame()->directions, (std::vector<std::vector<double>>{{0.5, 0, 0}, {0, 0, -2}}));
  EXPECT_EQ(s.spacing(), (std::vector<double>{0.5, 2}));

  // No origin in the file: a region's origin is its offset alone.
  Volume w = v;
  mdt::SpaceFrame nf = frame;
  nf.origin.clear();
  w.set_frame(nf);
  auto e = mdt::encode(w, mdt::EncodeOptions::lossless());
  ASSERT_TRUE(e.is_ok());
  EXPECT_TRUE(decode_all(e->bytes).frame()->origin.empty());
  EXPECT_EQ(decode_all(e->bytes, d).frame()->origin, (std::vector<double>{2, 7.5, -4}));

  // A volume without a frame writes no section.
  Volume plain = make_blobs(SampleType::u8, {20, 12, 10});
  auto p = mdt::encode(plain, mdt::EncodeOptions::lossless());
  ASSERT_TRUE(p.is_ok());
  EXPECT_EQ(entry_of(p->bytes, 17), 0u);
  EXPECT_FALSE(mdt::Reader::open_memory(p->bytes)->info().frame.has_value());
}

TEST_F(SpaceFrameFile, IsOptionalAndChecked) {
  const std::size_t e = entry_of(good, 17);
  ASSERT_NE(e, 0u);
  EXPECT_TRUE(flagged_optional(good, 17));  // optional: a reader that does not know type 17 skips it
  {  // as such a reader sees it: an unknown optional type opens, without a frame
    auto b = good;
    put32(b, e, 99);
    uint32_t n;
    std::memcpy(&n, b.data() + 240, 4);
    put32(b, 256 + n * 32, crc(b.data() + 256, n * 32));
    auto r = mdt::Reader::open_memory(b);
    ASSERT_TRUE(r.is_ok()) << r.status().to_string();
    EXPECT_FALSE(r->info().frame.has_value());
    EXPECT_TRUE(r->decode().is_ok());
  }
  {  // a flipped byte fails the section's CRC
    auto b = good;
    uint64_t off;
    std::memcpy(&off, b.data() + e + 8, 8);
    b[off + 5] ^= 1;
    EXPECT_EQ(open_error(b), mdt::Error::checksum_mismatch);
  }
  EXPECT_EQ(open_error(with_frame_byte(0, 9)), mdt::Error::corrupt_data);     // dimension 9
  EXPECT_EQ(open_error(with_frame_byte(0, 2)), mdt::Error::corrupt_data);     // not the name's dimension
  EXPECT_EQ(open_error(with_frame_byte(1, 11)), mdt::Error::reserved_bits);   // reserved flag bit 3
  EXPECT_EQ(open_error(with_frame_byte(1, 7)), mdt::Error::corrupt_data);     // space units flagged, none there
  EXPECT_EQ(open_error(with_frame_byte(1, 1)), mdt::Error::corrupt_data);     // no measurement frame: bytes left over
  EXPECT_EQ(open_error(with_frame_byte(2, 0x0f)), mdt::Error::reserved_bits); // axis 3 of a 3-D file
  EXPECT_EQ(open_error(with_frame_byte(2, 0x03)), mdt::Error::corrupt_data);  // one direction short: bytes left over
  EXPECT_EQ(open_error(with_frame_byte(4, 'X')), mdt::Error::corrupt_data);   // not a NRRD space name

  // The encoder refuses a frame that does not fit the volume.
  Volume bad = v;
  mdt::SpaceFrame f = frame;
  f.directions[1] = {0, 0, 0};
  bad.set_frame(f);
  auto enc = mdt::encode(bad, mdt::EncodeOptions::lossless());
  ASSERT_FALSE(enc.is_ok());
  EXPECT_EQ(enc.code(), mdt::Error::invalid_argument);
  EXPECT_NE(enc.status().message().find("direction of axis 1 is zero"), std::string::npos) << enc.status().message();
}

// ---- the optional METADATA section (format-spec §6.4) ----
TEST_F(SpaceFrameFile, MetadataIsKeptThroughEncodeAndEveryDecode) {
  const std::vector<std::pair<std::string, std::string>> meta = {
      {"modality", "DWMRI"}, {"DWMRI_b-value", "1000"}, {"itk:key", ""}, {"unicode", "\xce\xbc" "m"}};
  Volume w = v;
  w.set_metadata(meta);
  auto e = mdt::encode(w, mdt::EncodeOptions::max_error(0.05));
  ASSERT_TRUE(e.is_ok()) << e.status().to_string();
  auto r = mdt::Reader::open_memory(e->bytes);
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  EXPECT_EQ(r->info().metadata, meta);
  EXPECT_EQ(decode_all(e->bytes).metadata(), meta);
  mdt::DecodeOptions d;
  d.region = mdt::Region{{1, 1, 1}, {5, 5, 5}};
  d.fixed = {{0, 2}};
  EXPECT_EQ(decode_all(e->bytes, d).metadata(), meta);
  EXPECT_TRUE(mdt::Reader::open_memory(good)->info().metadata.empty());  // none given: none stored
  EXPECT_EQ(entry_of(good, 18), 0u);

  // Optional, checksummed and checked.
  EXPECT_TRUE(flagged_optional(e->bytes, 18));
  auto mutate = [&](std::size_t at, uint8_t value) { return open_error(with_section_byte(e->bytes, 18, at, value)); };
  EXPECT_EQ(mutate(0, 200), mdt::Error::corrupt_data);   // more entries than bytes
  EXPECT_EQ(mutate(0, 3), mdt::Error::corrupt_data);     // bytes left after the third entry
  EXPECT_EQ(mutate(4, 0), mdt::Error::corrupt_data);     // first key empty: its bytes misread
  EXPECT_EQ(mutate(8, '\n'), mdt::Error::corrupt_data);  // a line break in a key
  {
    auto b = e->bytes;
    uint64_t off;
    std::memcpy(&off, b.data() + entry_of(b, 18) + 8, 8);
    b[off + 9] ^= 1;
    EXPECT_EQ(open_error(b), mdt::Error::checksum_mismatch);
  }
  // The encoder refuses entries the section cannot hold.
  Volume bad = v;
  bad.set_metadata({{"", "x"}});
  EXPECT_EQ(mdt::encode(bad, mdt::EncodeOptions::lossless()).code(), mdt::Error::invalid_argument);
}

// ---- the optional AXES section (format-spec §6.5) ----
TEST_F(SpaceFrameFile, AxisInfoIsKeptAndSlicesDropTheirAxes) {
  const std::vector<mdt::AxisInfo> axes = {{"domain", "x", "mm", "cell"}, {"", "depth \"z\"", "", ""}, {"time", "", "s", "node"}};
  Volume w = v;
  w.set_axes(axes);
  auto e = mdt::encode(w, mdt::EncodeOptions::lossless());
  ASSERT_TRUE(e.is_ok()) << e.status().to_string();
  EXPECT_EQ(mdt::Reader::open_memory(e->bytes)->info().axes, axes);
  mdt::DecodeOptions d;
  d.region = mdt::Region{{1, 1, 1}, {5, 5, 5}};
  EXPECT_EQ(decode_all(e->bytes, d).axes(), axes);
  d.fixed = {{1, 2}};
  EXPECT_EQ(decode_all(e->bytes, d).axes(), (std::vector<mdt::AxisInfo>{axes[0], axes[2]}));
  EXPECT_TRUE(mdt::Reader::open_memory(good)->info().axes.empty());
  EXPECT_EQ(entry_of(good, 19), 0u);

  EXPECT_TRUE(flagged_optional(e->bytes, 19));
  auto mutate = [&](std::size_t at, uint8_t value) { return open_error(with_section_byte(e->bytes, 19, at, value)); };
  EXPECT_EQ(mutate(0, 2), mdt::Error::corrupt_data);    // not the file's rank
  EXPECT_EQ(mutate(5, ' '), mdt::Error::corrupt_data);  // a space in a kind
  EXPECT_EQ(mutate(1, 7), mdt::Error::corrupt_data);    // a string length one too long
  Volume bad = v;
  bad.set_axes({{"domain", "", "", "middle"}, {}, {}});
  EXPECT_EQ(mdt::encode(bad, mdt::EncodeOptions::lossless()).code(), mdt::Error::invalid_argument);
  bad.set_axes({{}, {}});
  EXPECT_EQ(mdt::encode(bad, mdt::EncodeOptions::lossless()).code(), mdt::Error::invalid_argument);
}

// Space units (SPACE_FRAME flag bit 2), axis mins and thicknesses (the AXES extension): kept
// through encode and decode; a region moves each axis min to its first sample (min + lo x
// spacing, worked by hand below); a slice drops the fixed axis' entry.
TEST_F(SpaceFrameFile, SpaceUnitsAxisMinsAndThicknessesAreKept) {
  Volume w = v;
  mdt::SpaceFrame f = frame;
  f.units = {"mm", "mm", ""};
  w.set_frame(f);
  const std::vector<mdt::AxisInfo> axes = {{"domain", "x", "mm", "cell", 10.0, 1.5},
                                           {"", "", "", "", std::nullopt, 2.0},
                                           {"time", "", "s", "node", 0.25, std::nullopt}};
  w.set_axes(axes);
  auto e = mdt::encode(w, mdt::EncodeOptions::lossless());
  ASSERT_TRUE(e.is_ok()) << e.status().to_string();
  auto r = mdt::Reader::open_memory(e->bytes);
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  EXPECT_EQ(r->info().frame, f);
  EXPECT_EQ(r->info().axes, axes);
  EXPECT_EQ(decode_all(e->bytes).axes(), axes);
  mdt::DecodeOptions d;
  d.region = mdt::Region{{4, 2, 5}, {9, 12, 10}};  // spacing 0.5, 2, 1.5
  Volume reg = decode_all(e->bytes, d);
  ASSERT_EQ(reg.axes().size(), 3u);
  EXPECT_EQ(reg.axes()[0].min, 12.0);  // 10 + 4 x 0.5
  EXPECT_EQ(reg.axes()[1].min, std::nullopt);
  EXPECT_EQ(reg.axes()[2].min, 7.75);  // 0.25 + 5 x 1.5
  EXPECT_EQ(reg.axes()[0].thickness, 1.5);
  EXPECT_EQ(reg.axes()[1].thickness, 2.0);
  ASSERT_TRUE(reg.frame().has_value());
  EXPECT_EQ(reg.frame()->units, f.units);
  mdt::DecodeOptions sl;
  sl.fixed = {{0, 3}};
  Volume s = decode_all(e->bytes, sl);
  EXPECT_EQ(s.axes(), (std::vector<mdt::AxisInfo>{axes[1], axes[2]}));
  EXPECT_EQ(s.frame()->units, f.units);  // units belong to the space, not to an axis

  // Checked: extension flags zero or reserved, values cut short, a non-finite min.
  const uint64_t sec = [&] {
    uint64_t size;
    std::memcpy(&size, e->bytes.data() + entry_of(e->bytes, 19) + 16, 8);
    return size;
  }();
  const std::size_t ext = static_cast<std::size_t>(sec) - 1 - 2 * 3 * 8;  // flags byte, mins, thicknesses
  auto mutate = [&](std::size_t at, uint8_t value) { return open_error(with_section_byte(e->bytes, 19, at, value)); };
  EXPECT_EQ(mutate(ext, 0), mdt::Error::reserved_bits);
  EXPECT_EQ(mutate(ext, 7), mdt::Error::reserved_bits);
  EXPECT_EQ(mutate(ext, 1), mdt::Error::corrupt_data);                 // thicknesses' bytes left over
  // Axis 0's min made +inf (its two high bytes 0x7f 0xf0): not finite. A NaN means not given.
  EXPECT_EQ(open_error(with_section_byte(with_section_byte(e->bytes, 19, ext + 7, 0xf0), 19, ext + 8, 0x7f)),
            mdt::Error::corrupt_data);
  Volume bad = w;
  std::vector<mdt::AxisInfo> inf_axes = axes;
  inf_axes[1].thickness = std::numeric_limits<double>::infinity();
  bad.set_axes(inf_axes);
  EXPECT_EQ(mdt::encode(bad, mdt::EncodeOptions::lossless()).code(), mdt::Error::invalid_argument);
  mdt::SpaceFrame two_units = f;
  two_units.units = {"mm", "mm"};
  bad = w;
  bad.set_frame(two_units);
  EXPECT_EQ(mdt::encode(bad, mdt::EncodeOptions::lossless()).code(), mdt::Error::invalid_argument);
}

// ---- the optional SAMPLE_INFO section (format-spec §6.6) ----
TEST_F(SpaceFrameFile, SampleInfoIsKeptThroughEveryDecode) {
  const mdt::SampleInfo si{"HU", "CT, rescaled", -1024.0, std::nullopt};
  Volume w = v;
  w.set_sample_info(si);
  auto e = mdt::encode(w, mdt::EncodeOptions::max_error(0.05));
  ASSERT_TRUE(e.is_ok()) << e.status().to_string();
  EXPECT_EQ(mdt::Reader::open_memory(e->bytes)->info().sample_info, si);
  EXPECT_EQ(decode_all(e->bytes).sample_info(), si);
  mdt::DecodeOptions d;
  d.region = mdt::Region{{1, 1, 1}, {5, 5, 5}};
  d.fixed = {{0, 2}};
  EXPECT_EQ(decode_all(e->bytes, d).sample_info(), si);
  EXPECT_EQ(entry_of(good, 20), 0u);  // none given: none stored
  EXPECT_TRUE(mdt::Reader::open_memory(good)->info().sample_info.empty());

  EXPECT_TRUE(flagged_optional(e->bytes, 20));
  // Layout: u32 2, "HU", u32 12, "CT, rescaled", flags at 4 + 2 + 4 + 12 = 22, then old min.
  auto mutate = [&](std::size_t at, uint8_t value) { return open_error(with_section_byte(e->bytes, 20, at, value)); };
  EXPECT_EQ(mutate(22, 1 | 4), mdt::Error::reserved_bits);
  EXPECT_EQ(mutate(22, 3), mdt::Error::corrupt_data);   // old max flagged, not there
  EXPECT_EQ(mutate(22, 0), mdt::Error::corrupt_data);   // bytes left after the flags
  EXPECT_EQ(mutate(0, 3), mdt::Error::corrupt_data);    // units length one too long
  EXPECT_EQ(mutate(5, '\n'), mdt::Error::corrupt_data); // a line break in the units
  Volume bad = v;
  bad.set_sample_info({"", "", 2.0, 1.0});
  EXPECT_EQ(mdt::encode(bad, mdt::EncodeOptions::lossless()).code(), mdt::Error::invalid_argument);
}

TEST(BadFileIo, MissingFile) {
  auto r = mdt::Reader::open("/nonexistent/dir/x.mdt");
  ASSERT_FALSE(r.is_ok());
  EXPECT_EQ(r.code(), mdt::Error::io_open);
}
TEST(BadFileIo, OutputNotWritable) {
  Volume v = make_blobs(SampleType::u8, {8, 8, 8});
  auto r = mdt::encode_to_file(v, mdt::EncodeOptions::lossless(), "/proc/mdt-not-writable/x.mdt");
  ASSERT_FALSE(r.is_ok());
  EXPECT_EQ(r.code(), mdt::Error::io_write);
}
}  // namespace

namespace {
TEST(Codec, NodeBudgetIsRespectedAndReportsTheBoundItUsed) {
  Volume v = make_blobs(SampleType::f32, {32, 32, 32});
  auto full = mdt::encode(v, mdt::EncodeOptions::max_error(0.001));
  ASSERT_TRUE(full.is_ok());
  auto o = mdt::EncodeOptions::max_error(0.001);
  o.max_nodes = full->report.nodes / 4;
  auto e = mdt::encode(v, o);
  ASSERT_TRUE(e.is_ok()) << e.status().to_string();
  EXPECT_LE(e->report.nodes, o.max_nodes);
  EXPECT_GT(e->report.eps, full->report.eps);
  // The raised bound is a real L-infinity bound of the decoded file.
  Volume d = decode_all(e->bytes);
  EXPECT_LE(static_cast<double>(compare(v, d).max), e->report.eps);
  auto r = mdt::Reader::open_memory(e->bytes);
  EXPECT_DOUBLE_EQ(r->info().eps, e->report.eps);
  // The report's threshold is the raised one the file holds, not the requested 0.001.
  EXPECT_DOUBLE_EQ(e->report.error, r->info().error);
  EXPECT_GT(e->report.error, 0.001);
  EXPECT_EQ(full->report.error, 0.001);
}
}  // namespace

namespace {
TEST(Codec, ByteBudgetIsRespected) {
  Volume v = make_blobs(SampleType::f32, {32, 32, 32});
  auto full = mdt::encode(v, mdt::EncodeOptions::lossless());
  ASSERT_TRUE(full.is_ok());
  auto o = mdt::EncodeOptions::lossless();
  o.max_bytes = full->bytes.size() / 5;
  auto e = mdt::encode(v, o);
  ASSERT_TRUE(e.is_ok()) << e.status().to_string();
  EXPECT_LE(e->bytes.size(), o.max_bytes);
  EXPECT_GT(e->report.eps, 0.0);
  Volume d = decode_all(e->bytes);
  EXPECT_LE(static_cast<double>(compare(v, d).max), e->report.eps);
  // The report's threshold is the one the budget chose (the file's), not the requested 0.
  EXPECT_GT(e->report.error, 0.0);
  EXPECT_DOUBLE_EQ(e->report.error, mdt::Reader::open_memory(e->bytes)->info().error);
  EXPECT_DOUBLE_EQ(e->report.error * e->report.sigma, e->report.eps);
  // Below a header and section table (356 bytes): refused at once, whatever the volume.
  o.max_bytes = 100;
  int calls = 0;
  o.progress = [&](double) { ++calls; };
  auto bad = mdt::encode(v, o);
  ASSERT_FALSE(bad.is_ok());
  EXPECT_EQ(bad.code(), mdt::Error::invalid_argument);
  EXPECT_NE(bad.status().message().find("is below 356 bytes, the least any .mdt file takes"), std::string::npos)
      << bad.status().message();
  EXPECT_EQ(calls, 0);  // no encode ran
  // Above it but below this volume's smallest file: found by encoding.
  o.max_bytes = 360;
  auto small = mdt::encode(v, o);
  ASSERT_FALSE(small.is_ok());
  EXPECT_NE(small.status().message().find("is below the smallest file"), std::string::npos) << small.status().message();
  EXPECT_GT(calls, 0);
}
}  // namespace

namespace {

// The encoder's second candidate of every page, without leaves (EncodeOptions::
// try_unpruned_pages): never a larger file, the bound still holds on every sample, and it is
// off whenever the caller asked for pruning beyond the error bound (here: a region).
TEST(Codec, UnprunedPagesNeverGrowTheFileAndKeepTheBound) {
  const Volume v = make_ml({40, 36, 30});
  for (double err : {0.0, 0.02, 0.2}) {
    mdt::EncodeOptions o = err > 0 ? mdt::EncodeOptions::max_error(err) : mdt::EncodeOptions::lossless();
    o.page_height = 4;  // fixed, so both files have the same pages
    mdt::EncodeOptions pruned = o;
    pruned.try_unpruned_pages = false;
    auto a = mdt::encode(v, o), b = mdt::encode(v, pruned);
    ASSERT_TRUE(a.is_ok() && b.is_ok());
    EXPECT_LE(a->bytes.size(), b->bytes.size()) << "error " << err;
    EXPECT_LE(a->report.leaves, b->report.leaves);
    const Err e = compare(decode_all(a->bytes), v);
    EXPECT_LE(e.max, static_cast<long double>(err * a->report.sigma)) << "error " << err;
    if (err == 0.2) EXPECT_LT(a->bytes.size(), b->bytes.size()) << "smooth data: unpruned pages should win";
  }
  mdt::EncodeOptions r = mdt::EncodeOptions::max_error(0.2);
  r.page_height = 4;
  r.region = mdt::Region{{0, 0, 0}, {10, 10, 10}};
  mdt::EncodeOptions r2 = r;
  r2.try_unpruned_pages = false;
  EXPECT_EQ(mdt::encode(v, r)->bytes, mdt::encode(v, r2)->bytes);
}

// Label maps (few distinct values, piecewise constant): exact integer pages go to the context
// codec (Sample_Codec 5), bit-exact, well below what LZMA2 and zstd give them (--codec plain);
// fast uses it too. Where it does not apply (floats, lossy integer bounds) or loses (noise) it
// is absent, and forcing it there falls back to the automatic choice.
TEST(Codec, LabelMapsUseTheContextCodec) {
  auto labels = [](SampleType t, std::vector<uint64_t> dims) {
    mdt::SynthOptions so;
    so.dims = std::move(dims);
    so.type = t;
    so.seed = 7;
    return mdt::synthesize(mdt::SynthKind::labels, so).value();
  };
  auto pages_with = [](const std::vector<uint8_t>& bytes, mdt::SampleCodec c) {
    uint64_t n = 0, retained_pages = 0;
    for (const auto& ps : mdt::Reader::open_memory(bytes).value().page_stats()) {
      n += ps.codec == c;
      retained_pages += ps.retained_samples > 0;
    }
    return std::pair{n, retained_pages};
  };
  for (SampleType t : {SampleType::u8, SampleType::u16, SampleType::i32}) {
    SCOPED_TRACE(mdt::sample_type_name(t));
    const Volume v = labels(t, {96, 80, 70});
    mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
    auto a = mdt::encode(v, o);
    ASSERT_TRUE(a.is_ok()) << a.status().to_string();
    EXPECT_EQ(compare(decode_all(a->bytes), v).max, 0);
    const auto [ctx, with_samples] = pages_with(a->bytes, mdt::SampleCodec::context);
    EXPECT_GT(with_samples, 0u);
    EXPECT_EQ(ctx, with_samples) << "every page with retained samples should be context-coded";
    mdt::EncodeOptions plain = o;
    plain.codec = mdt::CodecChoice::plain;  // zstd and LZMA2
    auto b = mdt::encode(v, plain);
    ASSERT_TRUE(b.is_ok());
    EXPECT_LT(1.3 * static_cast<double>(a->bytes.size()), static_cast<double>(b->bytes.size()));
    mdt::EncodeOptions fast = o;
    fast.effort = mdt::Effort::fast;
    auto f = mdt::encode(v, fast);
    ASSERT_TRUE(f.is_ok());
    EXPECT_EQ(compare(decode_all(f->bytes), v).max, 0);
    EXPECT_GT(pages_with(f->bytes, mdt::SampleCodec::context).first, 0u);
    // fast also codes those pages unpruned (uniform regions cost less than their leaves).
    EXPECT_LE(static_cast<double>(f->bytes.size()), 1.05 * static_cast<double>(a->bytes.size()));
    // A bound below 1 is exact on integers: still the context codec. At 0.5 sigma it is not.
    mdt::EncodeOptions lossy = mdt::EncodeOptions::max_error(0.5);
    lossy.codec = mdt::CodecChoice::context;
    auto l = mdt::encode(v, lossy);
    ASSERT_TRUE(l.is_ok());
    ASSERT_GE(0.5 * l->report.sigma, 1.0);
    EXPECT_EQ(pages_with(l->bytes, mdt::SampleCodec::context).first, 0u);
    EXPECT_LE(compare(decode_all(l->bytes), v).max, static_cast<long double>(0.5 * l->report.sigma));
  }
  // Floats: forcing the codec falls back; noise: auto never keeps it (it loses).
  const Volume fl = labels(SampleType::f32, {40, 36, 30});
  mdt::EncodeOptions forced = mdt::EncodeOptions::lossless();
  forced.codec = mdt::CodecChoice::context;
  auto ff = mdt::encode(fl, forced);
  ASSERT_TRUE(ff.is_ok());
  EXPECT_EQ(pages_with(ff->bytes, mdt::SampleCodec::context).first, 0u);
  EXPECT_EQ(compare(decode_all(ff->bytes), fl).max, 0);
  mdt::SynthOptions no;
  no.dims = {40, 36, 30};
  no.type = SampleType::u8;
  const Volume noise = mdt::synthesize(mdt::SynthKind::noise, no).value();
  auto nn = mdt::encode(noise, mdt::EncodeOptions::lossless());
  ASSERT_TRUE(nn.is_ok());
  EXPECT_EQ(pages_with(nn->bytes, mdt::SampleCodec::context).first, 0u);
  mdt::EncodeOptions bad;
  bad.codec = static_cast<mdt::CodecChoice>(9);
  EXPECT_EQ(mdt::encode(noise, bad).code(), mdt::Error::invalid_argument);
}

// Effort::best also tries LZMA2's other settings (literal context bits, a shorter nice_len) on
// the pages LZMA2 wins: a volume of exactly repeated random 8^3 tiles (LZMA2's case: long
// matches, incompressible literals), in bytes and in 16-bit samples, decodes bit-exactly at
// every effort, and best is never the larger (the encoder keeps the smallest it tried; the
// u8 case is smaller by a few bytes with the Debian liblzma this was measured with, so only
// "never larger" is asserted).
TEST(Codec, BestTriesLzmaVariantsWhereLzmaWins) {
  for (SampleType t : {SampleType::u8, SampleType::i16}) {
    SCOPED_TRACE(mdt::sample_type_name(t));
    constexpr uint64_t n = 48;
    std::mt19937 rng(7);
    std::vector<std::vector<int>> tiles(6, std::vector<int>(512));
    for (auto& tile : tiles)
      for (int& x : tile) x = static_cast<int>(rng() % (t == SampleType::u8 ? 256u : 4000u));
    Volume v = Volume::create(t, std::vector<uint64_t>{n, n, n}).value();
    for (uint64_t bz = 0; bz < n / 8; ++bz)
      for (uint64_t by = 0; by < n / 8; ++by)
        for (uint64_t bx = 0; bx < n / 8; ++bx) {
          const auto& tile = tiles[rng() % tiles.size()];
          for (uint64_t z = 0; z < 8; ++z)
            for (uint64_t y = 0; y < 8; ++y)
              for (uint64_t x = 0; x < 8; ++x) {
                const uint64_t i = bx * 8 + x + n * (by * 8 + y + n * (bz * 8 + z));
                const int val = tile[x + 8 * (y + 8 * z)];
                if (t == SampleType::u8) v.as<uint8_t>()[i] = static_cast<uint8_t>(val);
                else v.as<int16_t>()[i] = static_cast<int16_t>(val);
              }
        }
    std::size_t size[3] = {};
    for (mdt::Effort e : {mdt::Effort::fast, mdt::Effort::balanced, mdt::Effort::best}) {
      SCOPED_TRACE(mdt::effort_name(e));
      mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
      o.effort = e;
      auto r = mdt::encode(v, o);
      ASSERT_TRUE(r.is_ok()) << r.status().to_string();
      EXPECT_EQ(compare(decode_all(r->bytes), v).max, 0);
      size[static_cast<int>(e)] = r->bytes.size();
      if (e != mdt::Effort::fast) {
        uint64_t lzma_pages = 0;
        for (const auto& ps : mdt::Reader::open_memory(r->bytes).value().page_stats())
          lzma_pages += ps.codec == mdt::SampleCodec::lzma;
        EXPECT_GT(lzma_pages, 0u) << "the tiles should be LZMA2's";
      }
    }
    EXPECT_LE(size[2], size[1]);
    EXPECT_LT(size[1], size[0]);
  }
}

// A page whose pruned form is leaves only (no retained sample) still gets its unpruned
// candidate: on a smooth float field the predictor codes a whole 16^3 page in a few hundred
// bytes where its leaves' records cost thousands. (Found on mandelbrot 256^3 at 0.01 sigma,
// where balanced and best wrote files 7 % larger than fast.) Every effort that tries unpruned
// pages must keep retained samples on every page here, and decode within the bound.
TEST(Codec, AllLeafPagesStillTryTheUnprunedCandidate) {
  Volume v = Volume::create(SampleType::f32, std::vector<uint64_t>{64, 64, 64}).value();
  for (uint64_t z = 0; z < 64; ++z)
    for (uint64_t y = 0; y < 64; ++y)
      for (uint64_t x = 0; x < 64; ++x) {
        const uint64_t at[3] = {x, y, z};
        v.set(v.index(at), std::sin(0.05 * static_cast<double>(x)) + std::cos(0.043 * static_cast<double>(y)) +
                               0.02 * static_cast<double>(z));
      }
  for (mdt::Effort eff : {mdt::Effort::balanced, mdt::Effort::best}) {
    SCOPED_TRACE(mdt::effort_name(eff));
    mdt::EncodeOptions o = mdt::EncodeOptions::max_error(0.05);
    o.page_height = 4;
    o.effort = eff;
    mdt::EncodeOptions pruned = o;
    pruned.try_unpruned_pages = false;
    auto a = mdt::encode(v, o), b = mdt::encode(v, pruned);
    ASSERT_TRUE(a.is_ok() && b.is_ok());
    auto rb = mdt::Reader::open_memory(b->bytes);
    ASSERT_TRUE(rb.is_ok());
    uint64_t all_leaf = 0;
    for (const auto& ps : rb->page_stats()) all_leaf += ps.retained_samples == 0;
    ASSERT_GT(all_leaf, 0u) << "the pruned encode should have pages of leaves only";
    auto ra = mdt::Reader::open_memory(a->bytes);
    ASSERT_TRUE(ra.is_ok());
    for (const auto& ps : ra->page_stats()) EXPECT_GT(ps.retained_samples, 0u) << "page " << ps.index;
    EXPECT_LT(2 * a->bytes.size(), b->bytes.size());
    const Err e = compare(decode_all(a->bytes), v);
    EXPECT_LE(e.max, static_cast<long double>(0.05 * a->report.sigma));
  }
}

}  // namespace

namespace {

// EncodeOptions::effort: every level decodes within the bound (bit-exact when lossless) with
// the same tree; best tries a superset of balanced's candidates on every page, so its file is
// never larger at a fixed page height; fast stays within 2.1x of best on these smooth and
// blobby volumes (measured: 1.23x on Marschner-Lobb lossless, 2.02x on u8 blobs at 0.2 sigma,
// whose integer pages fast keeps pruned: 6256 against 3104 bytes, where best gained 14 % from
// payload version 4's counted adaptation on these 16^3 pages and fast 5 %; the ratio grew as
// format version 2 took about 50 bytes off each page of both: 7458 against 4353, 1.71x, in
// version 1).
TEST(Codec, EffortLevelsKeepTheBoundAndOrderTheSizes) {
  const Volume ml = make_ml({40, 36, 30});
  const Volume blobs = make_blobs(SampleType::u8, {48, 40, 36});
  for (const Volume* v : {&ml, &blobs}) {
    for (double err : {0.0, 0.02, 0.2}) {
      std::size_t size[3] = {};
      for (mdt::Effort eff : {mdt::Effort::fast, mdt::Effort::balanced, mdt::Effort::best}) {
        mdt::EncodeOptions o = err > 0 ? mdt::EncodeOptions::max_error(err) : mdt::EncodeOptions::lossless();
        o.page_height = 4;
        o.effort = eff;
        auto r = mdt::encode(*v, o);
        ASSERT_TRUE(r.is_ok()) << r.status().to_string();
        size[static_cast<int>(eff)] = r->bytes.size();
        const Err e = compare(decode_all(r->bytes), *v);
        EXPECT_LE(e.max, static_cast<long double>(err * r->report.sigma))
            << mdt::effort_name(eff) << " error " << err;
      }
      EXPECT_LE(size[2], size[1]) << "error " << err;
      EXPECT_LE(static_cast<double>(size[0]), 2.1 * static_cast<double>(size[2])) << "error " << err;
    }
  }
  mdt::EncodeOptions bad;
  bad.effort = static_cast<mdt::Effort>(7);
  EXPECT_EQ(mdt::encode(blobs, bad).code(), mdt::Error::invalid_argument);
}

// best searches every candidate balanced does, so at one page height its pages are never the
// larger (here both take the same automatic height: 12 pages). balanced weighs the multi-axis
// order down (it decodes more slowly), so its classic winner, whose stencil the multi-axis
// attempt takes, can differ from best's: best tries both stencils. On this field best was 94
// bytes larger (243,750 against 243,656) when it tried only its own winner's stencil.
TEST(Codec, BestIsNotLargerThanBalanced) {
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0, 5);
  const std::vector<uint64_t> dims = {64, 64, 93};
  Volume v = Volume::create(SampleType::i16, dims).value();
  for (uint64_t z = 0, i = 0; z < 93; ++z)
    for (uint64_t y = 0; y < 64; ++y)
      for (uint64_t x = 0; x < 64; ++x, ++i)
        v.set(i, std::round(1000 * std::sin(0.09 * static_cast<double>(x)) * std::cos(0.07 * static_cast<double>(y)) +
                            8 * static_cast<double>(z) + noise(rng)));
  mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
  o.effort = mdt::Effort::balanced;
  auto bal = mdt::encode(v, o);
  o.effort = mdt::Effort::best;
  auto best = mdt::encode(v, o);
  ASSERT_TRUE(bal.is_ok() && best.is_ok());
  EXPECT_EQ(best->report.pages, bal->report.pages);
  EXPECT_LE(best->bytes.size(), bal->bytes.size());
  EXPECT_EQ(compare(decode_all(best->bytes), v).max, 0);
}

// Effort fast codes large pages as predictive mode 3 (symbol streams) unless they come out very
// compressible (then the range coder is tried too, or alone when the interpolation estimate
// already says so); balanced codes both and keeps the streams unless the range coder is more
// than 3 % smaller, so its file is at most 3 % larger than fast's. Smooth fields with
// measurement-like noise, as in scanned data. Every page decodes within the bound, and a region
// read equals the same region of the full decode.
TEST(Codec, FastEffortUsesSymbolStreamsOnLargePages) {
  auto noisy = [](Volume v, double amp) {
    std::mt19937 rng(17);
    std::normal_distribution<double> g(0, amp);
    for (uint64_t i = 0; i < v.sample_count(); ++i) v.set(i, v.get(i) + g(rng));
    return v;
  };
  const Volume ml = noisy(make_ml({80, 72, 64}), 0.01);
  const Volume blobs = noisy(make_blobs(SampleType::i16, {80, 70, 66}), 40);
  for (const Volume* v : {&ml, &blobs}) {
    for (double err : {0.0, 0.01, 0.1}) {
      SCOPED_TRACE(std::string(mdt::sample_type_name(v->type())) + " error " + std::to_string(err));
      mdt::EncodeOptions o = err > 0 ? mdt::EncodeOptions::max_error(err) : mdt::EncodeOptions::lossless();
      o.centred_tree = false;  // the paper's tree, which the expectations were worked out for
      o.page_height = 6;
      o.effort = mdt::Effort::fast;
      auto fast = mdt::encode(*v, o);
      ASSERT_TRUE(fast.is_ok()) << fast.status().to_string();
      o.effort = mdt::Effort::balanced;
      auto bal = mdt::encode(*v, o);
      ASSERT_TRUE(bal.is_ok());
      auto rd = mdt::Reader::open_memory(fast->bytes);
      ASSERT_TRUE(rd.is_ok());
      int streams = 0;
      for (const auto& ps : rd->page_stats()) streams += ps.predictive_mode == 3;
      // At 0.1 sigma the noise is below the bound and the pages very compressible: range coder.
      if (err < 0.1) EXPECT_GT(streams, 0) << "no page coded as symbol streams";
      // balanced keeps streams within 3 % of the range coder (kBalancedStreamSlack).
      EXPECT_LE(static_cast<double>(bal->bytes.size()), 1.03 * static_cast<double>(fast->bytes.size()));
      const Volume full = rd->decode().value();
      const Err e = compare(full, *v);
      EXPECT_LE(e.max, static_cast<long double>(err * fast->report.sigma));
      mdt::DecodeOptions reg;
      reg.region = mdt::Region{{5, 9, 13}, {70, 61, 60}};
      const Volume part = rd->decode(reg).value();
      for (uint64_t z = 13; z < 60; z += 7)
        for (uint64_t y = 9; y < 61; y += 5)
          for (uint64_t x = 5; x < 70; x += 3) {
            const uint64_t at[3] = {x, y, z}, sub[3] = {x - 5, y - 9, z - 13};
            ASSERT_EQ(part.get(part.index(sub)), full.get(full.index(at)));
          }
    }
  }
}

// EncodeOptions::entropy forces the predictive back end: range gives no mode 3 page, streams no
// mode 1 page (mode 2, the exact fallback, may appear under either); the bound holds under each.
TEST(Codec, EntropyOptionForcesTheBackEnd) {
  const Volume v = make_blobs(SampleType::u16, {40, 36, 30});
  for (double err : {0.0, 0.05}) {
    for (mdt::Entropy en : {mdt::Entropy::range, mdt::Entropy::streams}) {
      SCOPED_TRACE(std::string(mdt::entropy_name(en)) + " error " + std::to_string(err));
      mdt::EncodeOptions o = err > 0 ? mdt::EncodeOptions::max_error(err) : mdt::EncodeOptions::lossless();
      o.page_height = 4;
      o.entropy = en;
      o.codec = mdt::CodecChoice::predictive;
      auto r = mdt::encode(v, o);
      ASSERT_TRUE(r.is_ok()) << r.status().to_string();
      auto rd = mdt::Reader::open_memory(r->bytes);
      ASSERT_TRUE(rd.is_ok());
      int m1 = 0, m3 = 0;
      for (const auto& ps : rd->page_stats()) {
        m1 += ps.predictive_mode == 1;
        m3 += ps.predictive_mode == 3;
      }
      if (en == mdt::Entropy::range) {
        EXPECT_EQ(m3, 0);
        EXPECT_GT(m1, 0);
      } else {
        EXPECT_EQ(m1, 0);
        EXPECT_GT(m3, 0);
      }
      const Err e = compare(decode_all(r->bytes), v);
      EXPECT_LE(e.max, static_cast<long double>(err * r->report.sigma));
    }
  }
  mdt::EncodeOptions bad;
  bad.entropy = static_cast<mdt::Entropy>(9);
  EXPECT_EQ(mdt::encode(v, bad).code(), mdt::Error::invalid_argument);
}

// With the predictive codec forced, balanced still tries the exact fallback inside it (no plain
// codec or LZMA2 follows to catch an unpredictable page): lossless floats the predictor cannot
// model but zstd can (a row pattern repeating with a shift) stay within 2 % of best, and far
// below the raw samples.
TEST(Codec, ForcedPredictiveKeepsTheExactFallback) {
  auto vr = Volume::create(SampleType::f32, std::vector<uint64_t>{48, 40, 36});
  ASSERT_TRUE(vr.is_ok());
  Volume v = std::move(vr.value());
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-1e6f, 1e6f);
  std::vector<float> table(97);
  for (float& t : table) t = u(rng);
  for (uint64_t z = 0, i = 0; z < 36; ++z)
    for (uint64_t y = 0; y < 40; ++y)
      for (uint64_t x = 0; x < 48; ++x, ++i) v.as<float>()[i] = table[(x + 5 * y + 11 * z) % table.size()];
  std::size_t sizes[2] = {};
  for (mdt::Effort eff : {mdt::Effort::balanced, mdt::Effort::best}) {
    mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
    o.codec = mdt::CodecChoice::predictive;
    o.effort = eff;
    auto r = mdt::encode(v, o);
    ASSERT_TRUE(r.is_ok()) << r.status().to_string();
    EXPECT_EQ(compare(decode_all(r->bytes), v).max, 0.0L);
    sizes[eff == mdt::Effort::best] = r->bytes.size();
  }
  EXPECT_LE(static_cast<double>(sizes[0]), 1.02 * static_cast<double>(sizes[1]));
  EXPECT_LT(sizes[0], v.byte_size() / 4);
}

// Decoding twice from one Reader (pages are released and their buffers reused) and a region
// decode after a full one give the same samples as a fresh Reader.
TEST(Codec, RepeatedDecodesFromOneReaderAgree) {
  const Volume v = make_blobs(SampleType::i16, {50, 44, 38});
  mdt::EncodeOptions o = mdt::EncodeOptions::max_error(0.05);
  o.page_height = 4;
  auto r = mdt::encode(v, o);
  ASSERT_TRUE(r.is_ok());
  auto rd = mdt::Reader::open_memory(r->bytes);
  ASSERT_TRUE(rd.is_ok());
  const Volume a = rd->decode().value();
  const Volume b = rd->decode().value();
  ASSERT_EQ(a.byte_size(), b.byte_size());
  EXPECT_EQ(std::memcmp(a.data(), b.data(), a.byte_size()), 0);
  mdt::DecodeOptions reg;
  reg.region = mdt::Region{{3, 5, 7}, {41, 30, 33}};
  const Volume c = rd->decode(reg).value();
  const Volume fresh = decode_all(r->bytes, reg);
  ASSERT_EQ(c.byte_size(), fresh.byte_size());
  EXPECT_EQ(std::memcmp(c.data(), fresh.data(), c.byte_size()), 0);
  for (uint64_t z = 7; z < 33; z += 5)
    for (uint64_t y = 5; y < 30; y += 3)
      for (uint64_t x = 3; x < 41; x += 2) {
        const uint64_t full[3] = {x, y, z}, sub[3] = {x - 3, y - 5, z - 7};
        ASSERT_EQ(c.get(c.index(sub)), a.get(a.index(full)));
      }
}

}  // namespace

namespace {

// Pages are encoded by worker threads when asked: the file and the report are the same for
// every thread count (1, 2, 3, more threads than pages, one per hardware thread), across the
// effort levels (balanced and best try unpruned pages, fast unprunes float pages), bounds,
// sample types and a 4-D volume, and the decoded samples keep the bound.
TEST(Codec, ThreadCountDoesNotChangeTheFile) {
  const Volume ml = make_ml({40, 36, 30});
  const Volume blobs = make_blobs(SampleType::i16, {50, 44, 38});
  mdt::SynthOptions so;
  so.dims = {12, 10, 9, 7};
  so.type = SampleType::f32;
  const Volume four = mdt::synthesize(mdt::SynthKind::blobs4d, so).value();
  int compared = 0;
  for (const Volume* v : {&ml, &blobs, &four}) {
    for (double err : {0.0, 0.05}) {
      for (mdt::Effort eff : {mdt::Effort::fast, mdt::Effort::balanced, mdt::Effort::best}) {
        mdt::EncodeOptions o = err > 0 ? mdt::EncodeOptions::max_error(err) : mdt::EncodeOptions::lossless();
        o.page_height = v->rank() == 4 ? 2 : 3;
        o.record_height = 2;
        o.effort = eff;
        o.lzma_preset = -1;  // the slowest candidate; the thread split does not depend on it
        o.threads = 1;
        auto one = mdt::encode(*v, o);
        ASSERT_TRUE(one.is_ok()) << one.status().to_string();
        ASSERT_GT(one->report.pages, 8u);
        for (unsigned t : {2u, 3u, 0u, 1000u}) {
          o.threads = t;
          auto r = mdt::encode(*v, o);
          ASSERT_TRUE(r.is_ok()) << r.status().to_string();
          ASSERT_EQ(r->bytes, one->bytes) << "threads " << t << " effort " << mdt::effort_name(eff) << " error " << err;
          EXPECT_EQ(r->report.leaves, one->report.leaves);
          EXPECT_EQ(r->report.nodes, one->report.nodes);
          EXPECT_EQ(r->report.retained_samples, one->report.retained_samples);
          EXPECT_EQ(r->report.rmse, one->report.rmse);
          EXPECT_EQ(r->report.max_abs_error, one->report.max_abs_error);
          compared++;
        }
        const Err e = compare(decode_all(one->bytes), *v);
        EXPECT_LE(e.max, static_cast<long double>(err * one->report.sigma));
      }
    }
  }
  EXPECT_EQ(compared, 3 * 2 * 3 * 4);
}

// Trees of 2^16 nodes and more are built and pruned by subtrees side by side: the same file
// and report for every thread count, under every pruning control (L-infinity and L2 bounds,
// region, importance, depth limit, node budget) and for the linear models.
TEST(Codec, ThreadedTreeBuildAndPruneGiveTheSameFile) {
  const Volume blobs = make_blobs(SampleType::i16, {81, 77, 79});
  const Volume ml = make_ml({90, 83, 70});
  struct Variant { const char* name; const Volume* v; mdt::EncodeOptions o; };
  std::vector<Variant> variants;
  auto add = [&](const char* name, const Volume* v, mdt::EncodeOptions o) {
    o.lzma_preset = -1;
    o.effort = mdt::Effort::fast;
    o.try_unpruned_pages = false;  // the file keeps the pruned tree as pruned
    variants.push_back({name, v, std::move(o)});
  };
  add("linf", &blobs, mdt::EncodeOptions::max_error(0.02));
  add("lossless", &blobs, mdt::EncodeOptions::lossless());
  mdt::EncodeOptions l2 = mdt::EncodeOptions::max_error(0.05);
  l2.norm_q = 2;
  add("l2", &ml, l2);
  mdt::EncodeOptions region = mdt::EncodeOptions::max_error(0.01);
  region.region = mdt::Region{{7, 0, 13}, {61, 40, 79}};
  add("region", &blobs, region);
  mdt::EncodeOptions imp = mdt::EncodeOptions::max_error(0.02);
  imp.importance = mdt::ImportanceFunction::from_points({{0.0, 0.1}, {500.0, 1.0}}).value();
  add("importance", &blobs, imp);
  mdt::EncodeOptions depth = mdt::EncodeOptions::max_error(0.01);
  depth.max_depth = 4;
  add("max_depth", &ml, depth);
  mdt::EncodeOptions budget = mdt::EncodeOptions::max_error(0.001);
  budget.max_nodes = 5000;
  add("max_nodes", &blobs, budget);
  mdt::EncodeOptions vl = mdt::EncodeOptions::max_error(0.02);
  vl.model = mdt::Model::voxel_linear;
  add("voxel_linear", &ml, vl);
  mdt::EncodeOptions cl = mdt::EncodeOptions::max_error(0.02);
  cl.model = mdt::Model::cell_linear;
  add("cell_linear", &blobs, cl);
  for (Variant& x : variants) {
    SCOPED_TRACE(x.name);
    x.o.threads = 1;
    auto one = mdt::encode(*x.v, x.o);
    ASSERT_TRUE(one.is_ok()) << one.status().to_string();
    ASSERT_GE(one->report.leaves, 1u);
    for (unsigned t : {2u, 0u, 7u}) {
      x.o.threads = t;
      auto r = mdt::encode(*x.v, x.o);
      ASSERT_TRUE(r.is_ok()) << r.status().to_string();
      ASSERT_EQ(r->bytes, one->bytes) << "threads " << t;
      EXPECT_EQ(r->report.leaves, one->report.leaves);
      EXPECT_EQ(r->report.nodes, one->report.nodes);
      EXPECT_EQ(r->report.max_nodal_error, one->report.max_nodal_error);
      EXPECT_EQ(r->report.eps, one->report.eps);
    }
  }
}

}  // namespace

namespace {

// EncodeOptions::progress: called on the calling thread only, rising strictly within (0, 1],
// at least once per page on one thread, ending at exactly 1 on success and below 1 on
// failure; the file does not depend on it. Also over a byte-budget search (several encodes)
// and the page search of a small volume.
TEST(Codec, ProgressRisesToOneOnTheCallingThread) {
  const Volume v = make_blobs(SampleType::u16, {70, 66, 60});
  struct Case {
    const char* name;
    mdt::EncodeOptions o;
  };
  std::vector<Case> cases;
  {
    mdt::EncodeOptions o = mdt::EncodeOptions::max_error(0.01);
    o.page_height = 4;
    cases.push_back({"pages of 16^3", o});
    o.threads = 3;
    cases.push_back({"3 threads", o});
    o.threads = 1;
    o.page_height = 0;
    cases.push_back({"automatic pages (page search)", o});
    o.max_bytes = 60000;
    cases.push_back({"byte budget", o});
  }
  for (Case& c : cases) {
    auto plain = mdt::encode(v, c.o);
    ASSERT_TRUE(plain.is_ok()) << c.name << ": " << plain.status().to_string();
    std::vector<double> seen;
    bool other_thread = false;
    const auto caller = std::this_thread::get_id();
    c.o.progress = [&](double f) {
      seen.push_back(f);
      other_thread = other_thread || std::this_thread::get_id() != caller;
    };
    auto r = mdt::encode(v, c.o);
    ASSERT_TRUE(r.is_ok()) << c.name;
    EXPECT_EQ(r->bytes, plain->bytes) << c.name;
    EXPECT_FALSE(other_thread) << c.name;
    ASSERT_GE(seen.size(), 3u) << c.name;
    EXPECT_GT(seen.front(), 0.0) << c.name;
    for (std::size_t i = 1; i < seen.size(); ++i) EXPECT_LT(seen[i - 1], seen[i]) << c.name << " call " << i;
    EXPECT_EQ(seen.back(), 1.0) << c.name;
    if (c.o.threads == 1 && c.o.page_height == 4)
      EXPECT_GE(seen.size(), r->report.pages) << c.name;  // one call per page at least
  }
  // A budget below the smallest file fails: progress never reaches 1.
  mdt::EncodeOptions o = mdt::EncodeOptions::max_error(0.01);
  o.max_bytes = 360;
  double last = 0;
  o.progress = [&](double f) { last = f; };
  EXPECT_FALSE(mdt::encode(v, o).is_ok());
  EXPECT_GT(last, 0.0);
  EXPECT_LT(last, 1.0);
}

// DecodeOptions::progress: on the calling thread, strictly rising within (0, 1], ending at 1,
// for full, region, coarse and threaded decodes; the samples do not depend on it.
TEST(Codec, DecodeProgressRisesToOneOnTheCallingThread) {
  const Volume v = make_blobs(SampleType::f32, {70, 66, 60});
  mdt::EncodeOptions eo = mdt::EncodeOptions::max_error(0.01);
  eo.page_height = 4;
  auto enc = mdt::encode(v, eo);
  ASSERT_TRUE(enc.is_ok());
  std::vector<mdt::DecodeOptions> cases(4);
  cases[1].region = mdt::Region{{3, 10, 0}, {50, 66, 31}};
  cases[2].error = 0.1;
  cases[3].threads = 2;
  cases[3].error = 0.05;
  for (std::size_t c = 0; c < cases.size(); ++c) {
    auto r0 = mdt::Reader::open_memory(enc->bytes);
    ASSERT_TRUE(r0.is_ok());
    const Volume plain = r0->decode(cases[c]).value();
    std::vector<double> seen;
    bool other_thread = false;
    const auto caller = std::this_thread::get_id();
    mdt::DecodeOptions d = cases[c];
    d.progress = [&](double f) {
      seen.push_back(f);
      other_thread = other_thread || std::this_thread::get_id() != caller;
    };
    auto r1 = mdt::Reader::open_memory(enc->bytes);
    ASSERT_TRUE(r1.is_ok());
    auto got = r1->decode(d);
    ASSERT_TRUE(got.is_ok()) << "case " << c;
    ASSERT_EQ(got->byte_size(), plain.byte_size());
    EXPECT_EQ(std::memcmp(got->data(), plain.data(), plain.byte_size()), 0) << "case " << c;
    EXPECT_FALSE(other_thread) << "case " << c;
    ASSERT_GE(seen.size(), 10u) << "case " << c;
    EXPECT_GT(seen.front(), 0.0);
    for (std::size_t i = 1; i < seen.size(); ++i) EXPECT_LT(seen[i - 1], seen[i]) << "case " << c << " call " << i;
    EXPECT_EQ(seen.back(), 1.0) << "case " << c;
  }
}

// Page decodes on worker threads give the same samples, the same read counts and the same
// error as one thread: full, region and 4-D slice decodes, coarser ones (a threshold above the
// file's, a depth limit: their pages are listed by a dry run), with more threads than pages,
// and a file whose page in the middle fails its checksum.
TEST(Codec, DecodeThreadsGiveTheSameSamplesCountsAndErrors) {
  const Volume blobs = make_blobs(SampleType::i16, {50, 44, 38});
  mdt::SynthOptions so;
  so.dims = {12, 10, 9, 7};
  so.type = SampleType::f32;
  const Volume four = mdt::synthesize(mdt::SynthKind::blobs4d, so).value();
  for (const Volume* v : {&blobs, &four}) {
    mdt::EncodeOptions o = mdt::EncodeOptions::max_error(0.05);
    o.page_height = v->rank() == 4 ? 2 : 3;
    o.record_height = 2;
    auto enc = mdt::encode(*v, o);
    ASSERT_TRUE(enc.is_ok()) << enc.status().to_string();
    ASSERT_GT(enc->report.pages, 16u);
    std::vector<mdt::DecodeOptions> cases(7);
    cases[1].region = v->rank() == 4 ? mdt::Region{{1, 2, 0, 3}, {11, 7, 9, 6}} : mdt::Region{{3, 5, 7}, {41, 30, 33}};
    if (v->rank() == 4) cases[2].fixed = {{3, 4}};
    else cases[2].region = mdt::Region{{0, 0, 0}, {25, 22, 19}};
    cases[3].error = 0.2;
    cases[4].max_depth = 4;
    cases[5] = cases[1];
    cases[5].error = 0.12;
    cases[6].max_depth = 100;  // coarse only in name: the walk of a full decode, planned by a dry run
    for (const mdt::DecodeOptions& base : cases) {
      auto r1 = mdt::Reader::open_memory(enc->bytes);
      ASSERT_TRUE(r1.is_ok());
      const Volume a = r1->decode(base).value();
      const mdt::DecodeStats s1 = r1->stats();
      for (unsigned t : {2u, 3u, 0u, 1000u}) {
        mdt::DecodeOptions d = base;
        d.threads = t;
        auto rt = mdt::Reader::open_memory(enc->bytes);
        ASSERT_TRUE(rt.is_ok());
        auto b = rt->decode(d);
        ASSERT_TRUE(b.is_ok()) << b.status().to_string();
        ASSERT_EQ(b->byte_size(), a.byte_size());
        EXPECT_EQ(std::memcmp(b->data(), a.data(), a.byte_size()), 0) << "threads " << t;
        EXPECT_EQ(rt->stats().bytes_read, s1.bytes_read) << "threads " << t;
        EXPECT_EQ(rt->stats().pages_decoded, s1.pages_decoded) << "threads " << t;
        EXPECT_EQ(rt->stats().nodes_visited, s1.nodes_visited) << "threads " << t;
        // The same Reader again (cached records, reused page buffers).
        auto c = rt->decode(d);
        ASSERT_TRUE(c.is_ok());
        EXPECT_EQ(std::memcmp(c->data(), a.data(), a.byte_size()), 0) << "threads " << t;
      }
    }
    // One corrupt page in the middle of the file: the same error with and without threads.
    std::vector<uint8_t> bad = enc->bytes;
    auto rd = mdt::Reader::open_memory(enc->bytes);
    ASSERT_TRUE(rd.is_ok());
    const auto ps = rd->page_stats();
    ASSERT_GT(ps.size(), 16u);
    // Page data runs to the end of the file (no optional sections here), page after page.
    uint64_t at = bad.size();
    for (const auto& p : ps) at -= p.record_bytes + p.sample_bytes;
    std::size_t victim = ps.size() / 2;
    while (victim < ps.size() && ps[victim].sample_bytes < 8) ++victim;
    ASSERT_LT(victim, ps.size());
    for (std::size_t i = 0; i < victim; ++i) at += ps[i].record_bytes + ps[i].sample_bytes;
    bad[static_cast<std::size_t>(at + ps[victim].record_bytes + ps[victim].sample_bytes / 2)] ^= 0x40;
    auto first_error = [&](const std::vector<uint8_t>& file, int max_depth) {
      std::string message;
      for (unsigned t : {1u, 2u, 3u}) {
        auto rb = mdt::Reader::open_memory(file);
        EXPECT_TRUE(rb.is_ok());
        if (!rb) return message;
        mdt::DecodeOptions d;
        d.threads = t;
        d.max_depth = max_depth;
        auto r = rb->decode(d);
        EXPECT_FALSE(r.is_ok()) << "threads " << t;
        if (r) return message;
        EXPECT_EQ(r.code(), mdt::Error::checksum_mismatch);
        if (t == 1) message = r.status().to_string();
        EXPECT_EQ(r.status().to_string(), message) << "threads " << t << " max depth " << max_depth;
      }
      return message;
    };
    const std::string one_bad = first_error(bad, -1);
    EXPECT_EQ(first_error(bad, 100), one_bad);
    // A second fault further on, in a page's records, which a dry run meets first: the decode
    // still reports the samples of the earlier page, as on one thread.
    std::size_t later = victim + (ps.size() - victim) / 2;
    while (later < ps.size() && ps[later].record_bytes < 8) ++later;
    if (later < ps.size()) {
      uint64_t at2 = at;
      for (std::size_t i = victim; i < later; ++i) at2 += ps[i].record_bytes + ps[i].sample_bytes;
      bad[static_cast<std::size_t>(at2 + ps[later].record_bytes / 2)] ^= 0x40;
      EXPECT_EQ(first_error(bad, 100), one_bad);
    }
  }
}

}  // namespace
