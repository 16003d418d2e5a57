// The error guarantees on every real volume in ../shared/data, through the public API:
// L-infinity (every decoded sample within t*sigma) and L2 (RMSE <= t*sigma), for
// t = 0.001, 0.01, 0.1, with the default (auto: plain or predictive per page) codec; and the
// same of decodes of each file at the coarser thresholds 3t and 10t.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "mdt/mdt.hpp"
#include "test_support.hpp"

namespace {

class SharedBounds : public ::testing::TestWithParam<const char*> {};

TEST_P(SharedBounds, BoundsHoldOnEveryDecodedSample) {
  MDT_REQUIRE_SHARED_DATA();
  auto v = mdt::read_nrrd(mdt_test::shared_data_dir() + "/" + GetParam() + ".nhdr");
  ASSERT_TRUE(v.is_ok()) << v.status().to_string();
  const double sigma = mdt::compute_stats(v.value()).stddev;
  for (double q : {std::numeric_limits<double>::infinity(), 2.0}) {
    for (double t : {0.001, 0.01, 0.1}) {
      mdt::EncodeOptions o;
      o.error = t;
      o.norm_q = q;
      auto e = mdt::encode(v.value(), o);
      ASSERT_TRUE(e.is_ok()) << e.status().to_string();
      auto r = mdt::Reader::open_memory(e->bytes);
      ASSERT_TRUE(r.is_ok()) << r.status().to_string();
      // The file's own bound, then coarser cuts of it (DecodeOptions::error): each holds the
      // same norm's guarantee at its own threshold, against the original samples.
      for (double cut : {0.0, 3 * t, 10 * t}) {
        mdt::DecodeOptions dopt;
        if (cut > 0) dopt.error = cut;
        auto d = r->decode(dopt);
        ASSERT_TRUE(d.is_ok()) << d.status().to_string();
        long double sse = 0, mx = 0;
        for (uint64_t i = 0; i < v->sample_count(); ++i) {
          const long double diff = static_cast<long double>(d->get(i)) - static_cast<long double>(v->get(i));
          sse += diff * diff;
          mx = std::max(mx, std::fabs(diff));
        }
        const double eps = (cut > 0 ? cut : t) * sigma;
        if (std::isinf(q)) {
          EXPECT_LE(static_cast<double>(mx), eps) << GetParam() << " t=" << t << " cut=" << cut;
        } else {
          EXPECT_LE(static_cast<double>(std::sqrt(sse / static_cast<long double>(v->sample_count()))), eps)
              << GetParam() << " t=" << t << " cut=" << cut;
        }
        if (cut == 0 && std::isinf(q) && !mdt::is_float(v->type()) && eps < 1)
          EXPECT_EQ(mx, 0) << "integer bound below 1 must be exact";
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Volumes, SharedBounds,
                         ::testing::Values("ironProt", "neghip", "bolt", "embryo", "headsq_quarter",
                                           "HeadMRVolume", "hydrogen", "foot", "frogtissue_crop"));

// The automatic record height: bolt's eight 64^3 pages cost more than the 15 % page budget
// with records inside them (H = 4: 25,787 bytes against 21,849 as one page), so it used to be
// one page, which a 1/8 region decode reads whole. With records only above the pages (H = P)
// the eight pages fit the budget; an explicit --record-height 4 keeps the old layout.
TEST(SharedData, AutomaticRecordHeightLetsBoltHavePages) {
  MDT_REQUIRE_SHARED_DATA();
  auto v = mdt::read_nrrd(mdt_test::shared_data_dir() + "/bolt.nhdr");
  ASSERT_TRUE(v.is_ok()) << v.status().to_string();
  mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
  auto a = mdt::encode(v.value(), o);
  o.page_height = 30;
  auto one = mdt::encode(v.value(), o);
  o.page_height = 0;
  o.record_height = 4;
  auto four = mdt::encode(v.value(), o);
  ASSERT_TRUE(a.is_ok() && one.is_ok() && four.is_ok());
  const mdt::FileInfo fa = mdt::Reader::open_memory(a->bytes)->info();
  EXPECT_EQ(a->report.pages, 8u);
  EXPECT_EQ(fa.record_height, fa.page_height);
  EXPECT_LE(static_cast<double>(a->bytes.size()), 1.15 * static_cast<double>(one->bytes.size()));
  EXPECT_EQ(four->report.pages, 1u);
  EXPECT_EQ(mdt::Reader::open_memory(four->bytes)->info().record_height, 4);
  auto d = mdt::Reader::open_memory(a->bytes)->decode();
  ASSERT_TRUE(d.is_ok()) << d.status().to_string();
  EXPECT_EQ(std::memcmp(d->data(), v->data(), v->byte_size()), 0);
  // A 1/8 region reads one page, not the file.
  mdt::DecodeOptions r;
  r.region = mdt::Region{{0, 0, 0}, {35, 61, 33}};  // [0, n/2) on every axis
  auto rd = mdt::Reader::open_memory(a->bytes);
  ASSERT_TRUE(rd->decode(r).is_ok());
  EXPECT_LT(static_cast<double>(rd->stats().bytes_read), 0.3 * static_cast<double>(a->bytes.size()));
}

// The one step finer that a layout of few pages also tries may have records only above its
// pages too: headsq_quarter at 0.3 sigma got 2 pages (a 1/8 region read 51-62 % of the file);
// it gets 16, within the 15 % of one page.
TEST(SharedData, AutomaticRecordHeightAlsoServesTheFinerStep) {
  MDT_REQUIRE_SHARED_DATA();
  auto v = mdt::read_nrrd(mdt_test::shared_data_dir() + "/headsq_quarter.nhdr");
  ASSERT_TRUE(v.is_ok()) << v.status().to_string();
  mdt::EncodeOptions o = mdt::EncodeOptions::max_error(0.3);
  auto a = mdt::encode(v.value(), o);
  o.page_height = 30;
  auto one = mdt::encode(v.value(), o);
  ASSERT_TRUE(a.is_ok() && one.is_ok());
  EXPECT_GE(a->report.pages, 8u);
  EXPECT_LE(static_cast<double>(a->bytes.size()), 1.15 * static_cast<double>(one->bytes.size()));
  const auto& d = v->dims();
  mdt::DecodeOptions r;
  r.region = mdt::Region{{0, 0, 0}, {d[0] / 2, d[1] / 2, d[2] / 2}};
  auto rd = mdt::Reader::open_memory(a->bytes);
  auto part = rd->decode(r);
  ASSERT_TRUE(part.is_ok()) << part.status().to_string();
  EXPECT_LT(static_cast<double>(rd->stats().bytes_read), 0.3 * static_cast<double>(a->bytes.size()));
}

// A bound that saves little costs no more than about the lossless file: lossy integer pages
// also try their exact samples in LZMA2, as lossless pages do. bolt at 0.02 sigma (a bin of
// 3 on a piecewise-constant volume, where LZMA2's matches beat the predictor) was 25,862
// bytes with the mean model and 27,997 voxel-linear, against 24,582 and 24,879 lossless.
TEST(SharedData, LooserBoundsCostAboutTheLosslessFileAtMost) {
  MDT_REQUIRE_SHARED_DATA();
  auto v = mdt::read_nrrd(mdt_test::shared_data_dir() + "/bolt.nhdr");
  ASSERT_TRUE(v.is_ok()) << v.status().to_string();
  for (mdt::Model model : {mdt::Model::voxel_mean, mdt::Model::voxel_linear}) {
    SCOPED_TRACE(mdt::model_name(model));
    mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
    o.model = model;
    auto lossless = mdt::encode(v.value(), o);
    ASSERT_TRUE(lossless.is_ok()) << lossless.status().to_string();
    o.error = 0.02;
    auto lossy = mdt::encode(v.value(), o);
    ASSERT_TRUE(lossy.is_ok()) << lossy.status().to_string();
    ASSERT_GE(lossy->report.eps, 1.0);  // a lossy bound for these integers
    EXPECT_LE(static_cast<double>(lossy->bytes.size()), 1.03 * static_cast<double>(lossless->bytes.size()));
    auto d = mdt::Reader::open_memory(lossy->bytes)->decode();
    ASSERT_TRUE(d.is_ok()) << d.status().to_string();
    double mx = 0;
    for (uint64_t i = 0; i < v->sample_count(); ++i) mx = std::max(mx, std::fabs(d->get(i) - v->get(i)));
    EXPECT_LE(mx, lossy->report.eps);
  }
}

// best codes balanced's page layout (its own search kept 40 pages of neghip voxel-linear at
// 0.1 sigma, 14,630 bytes, where balanced's 8 pages take 13,199).
TEST(SharedData, BestIsNoLargerThanBalancedOnNeghip) {
  MDT_REQUIRE_SHARED_DATA();
  auto v = mdt::read_nrrd(mdt_test::shared_data_dir() + "/neghip.nhdr");
  ASSERT_TRUE(v.is_ok()) << v.status().to_string();
  mdt::EncodeOptions o = mdt::EncodeOptions::max_error(0.1, mdt::Model::voxel_linear);
  auto bal = mdt::encode(v.value(), o);
  o.effort = mdt::Effort::best;
  auto best = mdt::encode(v.value(), o);
  ASSERT_TRUE(bal.is_ok() && best.is_ok());
  EXPECT_EQ(best->report.pages, bal->report.pages);
  EXPECT_LE(best->bytes.size(), bal->bytes.size());
}

// The decode-oriented setting (symbol streams, no LZMA2) keeps the context codec only where
// few samples are new values: on the noisy embryo scan, where balanced picks it for most
// pages (and decodes about 2x slower for it), it leaves those pages to the faster decoders;
// on the frog tissue label map it keeps it on every page and the file stays the same.
TEST(SharedData, DecodeOrientedSettingKeepsTheContextCodecForLabelMaps) {
  MDT_REQUIRE_SHARED_DATA();
  auto context_pages = [](const std::vector<uint8_t>& bytes) {
    auto r = mdt::Reader::open_memory(bytes);
    EXPECT_TRUE(r.is_ok()) << r.status().to_string();
    if (!r) return uint64_t{0};
    uint64_t n = 0;
    for (const auto& ps : r->page_stats()) n += ps.codec == mdt::SampleCodec::context;
    return n;
  };
  for (const char* name : {"embryo", "frogtissue_crop"}) {
    SCOPED_TRACE(name);
    auto v = mdt::read_nrrd(mdt_test::shared_data_dir() + "/" + name + ".nhdr");
    ASSERT_TRUE(v.is_ok()) << v.status().to_string();
    mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
    o.lzma_preset = -1;
    o.threads = 0;
    auto a = mdt::encode(v.value(), o);
    ASSERT_TRUE(a.is_ok()) << a.status().to_string();
    o.entropy = mdt::Entropy::streams;
    auto s = mdt::encode(v.value(), o);
    ASSERT_TRUE(s.is_ok()) << s.status().to_string();
    auto sr = mdt::Reader::open_memory(s->bytes);
    ASSERT_TRUE(sr.is_ok()) << sr.status().to_string();
    auto d = sr->decode();
    ASSERT_TRUE(d.is_ok()) << d.status().to_string();
    ASSERT_EQ(d->byte_size(), v->byte_size());
    EXPECT_EQ(std::memcmp(d->data(), v->data(), v->byte_size()), 0);
    const uint64_t pages = a->report.pages;
    if (std::string(name) == "embryo") {
      EXPECT_GT(context_pages(a->bytes), pages / 2);
      EXPECT_LT(context_pages(s->bytes), pages / 8);
      EXPECT_LT(static_cast<double>(s->bytes.size()), 1.2 * static_cast<double>(a->bytes.size()));
    } else {
      EXPECT_EQ(context_pages(s->bytes), context_pages(a->bytes));
      EXPECT_EQ(s->bytes.size(), a->bytes.size());
    }
  }
}

}  // namespace
