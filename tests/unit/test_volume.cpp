// Volume: creation limits, typed get/set with rounding and clamping, indexing, statistics
// against an independent long-double two-pass reference, and check_finite messages.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "mdt/codec.hpp"
#include "mdt/volume.hpp"

namespace {

using mdt::Error;
using mdt::SampleType;
using mdt::Volume;

constexpr SampleType kAllTypes[] = {SampleType::u8,  SampleType::i8,  SampleType::u16, SampleType::i16,
                                    SampleType::u32, SampleType::i32, SampleType::f32, SampleType::f64};

Volume make(SampleType t, std::vector<uint64_t> dims) {
  auto r = Volume::create(t, dims);
  EXPECT_TRUE(r.is_ok()) << r.status().to_string();
  return std::move(r).value();
}

// Independent reference: two passes in long double over get().
struct RefStats {
  long double min, max, mean, stddev;
};
RefStats reference_stats(const Volume& v) {
  long double sum = 0, mn = INFINITY, mx = -INFINITY;
  for (uint64_t i = 0; i < v.sample_count(); ++i) {
    const long double x = v.get(i);
    sum += x;
    mn = std::min(mn, x);
    mx = std::max(mx, x);
  }
  const long double mean = sum / static_cast<long double>(v.sample_count());
  long double ss = 0;
  for (uint64_t i = 0; i < v.sample_count(); ++i) {
    const long double d = static_cast<long double>(v.get(i)) - mean;
    ss += d * d;
  }
  return {mn, mx, mean, std::sqrt(ss / static_cast<long double>(v.sample_count()))};
}

uint64_t splitmix(uint64_t& s) {
  uint64_t z = (s += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
double uniform01(uint64_t& s) { return static_cast<double>(splitmix(s) >> 11) * 0x1.0p-53; }

TEST(SampleTypeTest, SizesNamesAndRanges) {
  EXPECT_EQ(mdt::sample_size(SampleType::u8), 1u);
  EXPECT_EQ(mdt::sample_size(SampleType::i8), 1u);
  EXPECT_EQ(mdt::sample_size(SampleType::u16), 2u);
  EXPECT_EQ(mdt::sample_size(SampleType::i16), 2u);
  EXPECT_EQ(mdt::sample_size(SampleType::u32), 4u);
  EXPECT_EQ(mdt::sample_size(SampleType::i32), 4u);
  EXPECT_EQ(mdt::sample_size(SampleType::f32), 4u);
  EXPECT_EQ(mdt::sample_size(SampleType::f64), 8u);
  for (auto t : kAllTypes) {
    EXPECT_EQ(mdt::parse_sample_type(mdt::sample_type_name(t)), t);
    EXPECT_EQ(mdt::is_float(t), t == SampleType::f32 || t == SampleType::f64);
    EXPECT_LT(mdt::sample_type_min(t), mdt::sample_type_max(t));
  }
  EXPECT_EQ(mdt::sample_type_min(SampleType::i16), -32768.0);
  EXPECT_EQ(mdt::sample_type_max(SampleType::u32), 4294967295.0);
  EXPECT_EQ(mdt::sample_type_max(SampleType::f32), static_cast<double>(std::numeric_limits<float>::max()));
}

TEST(SampleTypeTest, TeemSpellings) {
  struct Case { const char* name; SampleType type; };
  const Case cases[] = {
      {"signed char", SampleType::i8}, {"int8", SampleType::i8}, {"int8_t", SampleType::i8},
      {"uchar", SampleType::u8}, {"unsigned char", SampleType::u8}, {"uint8", SampleType::u8},
      {"uint8_t", SampleType::u8}, {"short", SampleType::i16}, {"short int", SampleType::i16},
      {"signed short", SampleType::i16}, {"signed short int", SampleType::i16}, {"int16", SampleType::i16},
      {"int16_t", SampleType::i16}, {"ushort", SampleType::u16}, {"unsigned short", SampleType::u16},
      {"unsigned short int", SampleType::u16}, {"uint16", SampleType::u16}, {"uint16_t", SampleType::u16},
      {"int", SampleType::i32}, {"signed int", SampleType::i32}, {"int32", SampleType::i32},
      {"int32_t", SampleType::i32}, {"uint", SampleType::u32}, {"unsigned int", SampleType::u32},
      {"uint32", SampleType::u32}, {"uint32_t", SampleType::u32}, {"float", SampleType::f32},
      {"double", SampleType::f64}};
  for (const auto& c : cases) EXPECT_EQ(mdt::parse_sample_type(c.name), c.type) << c.name;
  EXPECT_FALSE(mdt::parse_sample_type("int64"));
  EXPECT_FALSE(mdt::parse_sample_type("long long"));
  EXPECT_FALSE(mdt::parse_sample_type("char"));
  EXPECT_FALSE(mdt::parse_sample_type(""));
}

TEST(VolumeCreate, RejectsBadRankAndZeroExtent) {
  std::vector<uint64_t> none;
  EXPECT_EQ(Volume::create(SampleType::u8, none).code(), Error::invalid_argument);
  std::vector<uint64_t> nine(9, 2);
  EXPECT_EQ(Volume::create(SampleType::u8, nine).code(), Error::invalid_argument);
  std::vector<uint64_t> zero = {4, 0, 4};
  EXPECT_EQ(Volume::create(SampleType::u8, zero).code(), Error::invalid_argument);
  std::vector<uint64_t> eight(8, 2);
  auto v = Volume::create(SampleType::u8, eight);
  ASSERT_TRUE(v.is_ok());
  EXPECT_EQ(v->rank(), 8);
  EXPECT_EQ(v->sample_count(), 256u);
}

// A moved-from volume is empty like a default one: the defaulted moves kept its sample count
// with no storage behind it, and compute_stats (noexcept) or check_finite read past the end.
TEST(VolumeCreate, MovedFromIsEmpty) {
  const std::vector<uint64_t> dims{16, 16, 16};
  for (int assign = 0; assign < 2; ++assign) {
    auto v = Volume::create(SampleType::f32, dims).value();
    v.set(7, 3.5);
    mdt::SampleInfo info;
    info.content = "moved";
    v.set_sample_info(info);
    Volume w;
    if (assign) w = std::move(v);
    else w = Volume(std::move(v));
    EXPECT_EQ(w.sample_count(), 4096u);
    EXPECT_EQ(w.get(7), 3.5);
    EXPECT_EQ(w.sample_info().content, "moved");
    EXPECT_EQ(v.rank(), 0);  // NOLINT(bugprone-use-after-move): the state a move leaves
    EXPECT_EQ(v.sample_count(), 0u);
    EXPECT_EQ(v.byte_size(), 0u);
    EXPECT_TRUE(v.sample_info().empty());
    EXPECT_EQ(mdt::compute_stats(v).count, 0u);
    EXPECT_TRUE(mdt::check_finite(v).is_ok());
    EXPECT_EQ(mdt::encode(v, mdt::EncodeOptions::lossless()).code(), mdt::Error::invalid_argument);
    w = std::move(w);  // self-move leaves it whole
    EXPECT_EQ(w.sample_count(), 4096u);
  }
}

TEST(VolumeCreate, OverflowAndLimits) {
  mdt::VolumeLimits open;
  open.max_samples = std::numeric_limits<uint64_t>::max();
  open.max_extent = std::numeric_limits<uint64_t>::max();
  std::vector<uint64_t> huge = {uint64_t{1} << 32, uint64_t{1} << 32, 2};  // 2^65 samples
  EXPECT_EQ(Volume::create(SampleType::u8, huge, open).code(), Error::size_overflow);
  std::vector<uint64_t> bytes_overflow = {uint64_t{1} << 31, uint64_t{1} << 31};  // 2^62 * 8 bytes
  EXPECT_EQ(Volume::create(SampleType::f64, bytes_overflow, open).code(), Error::size_overflow);

  mdt::VolumeLimits small;
  small.max_samples = 1000;
  small.max_extent = 100;
  std::vector<uint64_t> wide = {101};
  auto r = Volume::create(SampleType::u8, wide, small);
  EXPECT_EQ(r.code(), Error::limit_exceeded);
  std::vector<uint64_t> many = {100, 11};
  EXPECT_EQ(Volume::create(SampleType::u8, many, small).code(), Error::limit_exceeded);
  std::vector<uint64_t> ok = {100, 10};
  EXPECT_TRUE(Volume::create(SampleType::u8, ok, small).is_ok());
  // Default limits refuse a declared 2^40-sample volume before allocating anything.
  std::vector<uint64_t> big = {1u << 20, 1u << 20};
  EXPECT_EQ(Volume::create(SampleType::u8, big).code(), Error::limit_exceeded);
  // volume_byte_size gives the same answers without allocating.
  EXPECT_EQ(mdt::volume_byte_size(SampleType::u8, huge, open).code(), Error::size_overflow);
  EXPECT_EQ(mdt::volume_byte_size(SampleType::u8, many, small).code(), Error::limit_exceeded);
  EXPECT_EQ(mdt::volume_byte_size(SampleType::u8, big).code(), Error::limit_exceeded);
  EXPECT_EQ(mdt::volume_byte_size(SampleType::f64, ok, small).value(), 8000u);
}

TEST(VolumeCreate, ZeroFilledWithUnitSpacing) {
  for (auto t : kAllTypes) {
    Volume v = make(t, {3, 4, 5});
    EXPECT_EQ(v.type(), t);
    EXPECT_EQ(v.sample_count(), 60u);
    EXPECT_EQ(v.byte_size(), 60u * mdt::sample_size(t));
    EXPECT_EQ(v.spacing(), (std::vector<double>{1, 1, 1}));
    for (uint64_t i = 0; i < v.sample_count(); ++i) ASSERT_EQ(v.get(i), 0.0);
  }
}

TEST(VolumeAccess, IndexIsXFastest) {
  Volume v = make(SampleType::u16, {3, 4, 5});
  std::vector<uint64_t> c = {2, 3, 4};
  EXPECT_EQ(v.index(c), 2u + 3u * 3u + 4u * 12u);
  std::vector<uint64_t> origin = {0, 0, 0};
  EXPECT_EQ(v.index(origin), 0u);
  std::vector<uint64_t> y1 = {0, 1, 0};
  EXPECT_EQ(v.index(y1), 3u);
}

TEST(VolumeAccess, RoundsHalfAwayFromZeroAndClamps) {
  struct Case { SampleType t; double in; double out; };
  const Case cases[] = {
      {SampleType::u8, 2.5, 3},       {SampleType::u8, 2.4999, 2},   {SampleType::u8, 0.5, 1},
      {SampleType::u8, -0.4, 0},      {SampleType::u8, -7, 0},       {SampleType::u8, 255.4, 255},
      {SampleType::u8, 1e30, 255},    {SampleType::u8, -INFINITY, 0}, {SampleType::u8, INFINITY, 255},
      {SampleType::i8, -2.5, -3},     {SampleType::i8, 2.5, 3},      {SampleType::i8, -0.5, -1},
      {SampleType::i8, -200, -128},   {SampleType::i8, 127.6, 127},  {SampleType::i8, -128.4, -128},
      {SampleType::u16, 65535.5, 65535}, {SampleType::u16, 1234.5, 1235}, {SampleType::u16, -1, 0},
      {SampleType::i16, -32768.5, -32768}, {SampleType::i16, 32767.49, 32767}, {SampleType::i16, -1.5, -2},
      {SampleType::u32, 5e9, 4294967295.0}, {SampleType::u32, 4294967294.5, 4294967295.0},
      {SampleType::u32, 3.5, 4},      {SampleType::i32, -3e9, -2147483648.0},
      {SampleType::i32, 2147483646.5, 2147483647.0}, {SampleType::i32, -10.5, -11},
      {SampleType::f32, 0.1, static_cast<double>(0.1f)}, {SampleType::f32, -2.5, -2.5},
      {SampleType::f64, 0.1, 0.1},    {SampleType::f64, -1e300, -1e300},
  };
  for (const auto& c : cases) {
    Volume v = make(c.t, {4});
    v.set(2, c.in);
    EXPECT_EQ(v.get(2), c.out) << mdt::sample_type_name(c.t) << " set(" << c.in << ")";
    EXPECT_EQ(v.get(1), 0.0);
    EXPECT_EQ(v.get(3), 0.0);
  }
  for (auto t : kAllTypes) {
    if (mdt::is_float(t)) continue;
    Volume v = make(t, {1});
    v.set(0, std::nan(""));
    EXPECT_EQ(v.get(0), 0.0) << "NaN stores 0 in " << mdt::sample_type_name(t);
  }
  Volume f = make(SampleType::f32, {1});
  f.set(0, std::nan(""));
  EXPECT_TRUE(std::isnan(f.get(0)));
}

TEST(VolumeAccess, NativeLayoutMatchesAs) {
  Volume v = make(SampleType::i16, {5});
  for (int i = 0; i < 5; ++i) v.set(static_cast<uint64_t>(i), -100 * i);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(v.as<int16_t>()[i], -100 * i);
  Volume d = make(SampleType::f64, {3});
  d.as<double>()[1] = 3.25;
  EXPECT_EQ(d.get(1), 3.25);
}

void expect_stats_match(const Volume& v, double rel_tol) {
  const auto s = mdt::compute_stats(v);
  const auto r = reference_stats(v);
  EXPECT_EQ(s.count, v.sample_count());
  EXPECT_EQ(s.min, static_cast<double>(r.min));
  EXPECT_EQ(s.max, static_cast<double>(r.max));
  const double scale = std::max(1e-300, std::fabs(static_cast<double>(r.mean)));
  EXPECT_LE(std::fabs(s.mean - static_cast<double>(r.mean)) / scale, rel_tol);
  EXPECT_LE(std::fabs(s.stddev - static_cast<double>(r.stddev)),
            rel_tol * std::max(static_cast<double>(r.stddev), 1e-300))
      << "stddev " << s.stddev << " vs reference " << static_cast<double>(r.stddev);
}

TEST(VolumeStats, MatchesLongDoubleTwoPassForEveryType) {
  uint64_t seed = 42;
  for (auto t : kAllTypes) {
    Volume v = make(t, {37, 29, 11});  // not a multiple of any block size
    const double lo = mdt::is_float(t) ? -1000.0 : mdt::sample_type_min(t);
    const double hi = mdt::is_float(t) ? 1000.0 : mdt::sample_type_max(t);
    for (uint64_t i = 0; i < v.sample_count(); ++i) v.set(i, lo + (hi - lo) * uniform01(seed));
    SCOPED_TRACE(mdt::sample_type_name(t));
    expect_stats_match(v, 1e-12);
  }
}

TEST(VolumeStats, LargeOffsetTinyNoiseIsStable) {
  // 1e6 + noise of amplitude 1e-3: a naive sum of squares loses every digit of the variance
  // (E[x^2] - E[x]^2 cancels 1e12 against 1e12 at double precision ~1e-4).
  Volume v = make(SampleType::f64, {1000, 1000});
  uint64_t seed = 7;
  for (uint64_t i = 0; i < v.sample_count(); ++i) v.set(i, 1e6 + 1e-3 * (uniform01(seed) - 0.5));
  const auto s = mdt::compute_stats(v);
  const auto r = reference_stats(v);
  EXPECT_NEAR(s.mean, static_cast<double>(r.mean), 1e-9);
  // stddev ~ 2.9e-4; ask for 1e-6 relative agreement.
  EXPECT_NEAR(s.stddev, static_cast<double>(r.stddev), 1e-6 * static_cast<double>(r.stddev));
  EXPECT_NEAR(s.stddev, 1e-3 / std::sqrt(12.0), 1e-6);
}

TEST(VolumeStats, ConstantHasZeroStddevAndSingleSample) {
  Volume v = make(SampleType::f32, {100, 100, 3});
  for (uint64_t i = 0; i < v.sample_count(); ++i) v.set(i, 0.1);
  const auto s = mdt::compute_stats(v);
  EXPECT_EQ(s.stddev, 0.0);
  EXPECT_EQ(s.mean, static_cast<double>(0.1f));
  EXPECT_EQ(s.min, s.max);

  Volume one = make(SampleType::i16, {1});
  one.set(0, -5);
  const auto s1 = mdt::compute_stats(one);
  EXPECT_EQ(s1.count, 1u);
  EXPECT_EQ(s1.mean, -5.0);
  EXPECT_EQ(s1.stddev, 0.0);
  EXPECT_EQ(s1.min, -5.0);
  EXPECT_EQ(s1.max, -5.0);
}

// Integers of up to 16 bits are summed exactly: extremes over several 2^16-sample blocks.
TEST(VolumeStats, SixteenBitExtremesAreExactAcrossBlocks) {
  Volume v = make(SampleType::u16, {300, 300, 3});  // 270,000 samples: five blocks
  for (uint64_t i = 0; i < v.sample_count(); ++i) v.set(i, 65535);
  auto s = mdt::compute_stats(v);
  EXPECT_EQ(s.mean, 65535.0);
  EXPECT_EQ(s.stddev, 0.0);
  for (uint64_t i = 0; i < v.sample_count(); ++i) v.set(i, i % 2 ? 65535 : 0);
  s = mdt::compute_stats(v);
  EXPECT_EQ(s.mean, 32767.5);
  EXPECT_EQ(s.stddev, 32767.5);
  EXPECT_EQ(s.min, 0.0);
  EXPECT_EQ(s.max, 65535.0);
  Volume w = make(SampleType::i16, {300, 300, 3});
  uint64_t seed = 5;
  for (uint64_t i = 0; i < w.sample_count(); ++i) w.set(i, -32768.0 + 65535.0 * uniform01(seed));
  expect_stats_match(w, 1e-15);
}

// 8-bit samples are summed in 32-bit lanes over 2^15-sample blocks: the largest |d| = 255 in
// every sample of several blocks (first sample at one extreme, the rest at the other).
TEST(VolumeStats, EightBitExtremesAreExactAcrossBlocks) {
  for (SampleType t : {SampleType::u8, SampleType::i8}) {
    SCOPED_TRACE(mdt::sample_type_name(t));
    const double lo = mdt::sample_type_min(t), hi = mdt::sample_type_max(t);
    Volume v = make(t, {300, 300, 3});  // 270,000 samples: nine blocks
    for (uint64_t i = 0; i < v.sample_count(); ++i) v.set(i, i == 0 ? lo : hi);
    // The sums are exact; the one-pass variance then cancels 255^2 n against 255^2 (n - 1)
    // in long double (64-bit mantissa), about 1e-14 relative here.
    expect_stats_match(v, 1e-13);
    for (uint64_t i = 0; i < v.sample_count(); ++i) v.set(i, i % 2 ? hi : lo);
    const auto s = mdt::compute_stats(v);
    EXPECT_EQ(s.mean, (lo + hi) / 2);
    EXPECT_EQ(s.stddev, (hi - lo) / 2);
  }
}

// Extreme f64 samples with full 53-bit significands: x = k * 2^80, k an integer of up to 50
// bits, so the exact statistics follow from integer sums in 128 bits (n * sum k^2 - (sum k)^2),
// an independent reference. Double sums of squares were up to ~1e-13 off here (the shared
// sigma of ±1e30 data about 900 ulps); the result must be within 4 ulps.
TEST(VolumeStats, ExtremeDoublesMatchExactIntegerSums) {
  for (const uint64_t n : {uint64_t{1}, uint64_t{1023}, uint64_t{8415}, uint64_t{70001}}) {
    Volume v = make(SampleType::f64, {n});
    uint64_t seed = 11 + n;
    __int128 s1 = 0;
    unsigned __int128 s2 = 0;
    for (uint64_t i = 0; i < n; ++i) {
      // k in [2^48, 2^50): a mean far from zero, so E[x^2] - E[x]^2 cancels.
      const int64_t k = (int64_t{1} << 48) + static_cast<int64_t>(uniform01(seed) * 3.0 * 0x1p48);
      v.set(i, std::ldexp(static_cast<double>(k), 80));
      ASSERT_EQ(v.get(i), std::ldexp(static_cast<double>(k), 80));
      s1 += k;
      s2 += static_cast<unsigned __int128>(static_cast<__int128>(k) * k);
    }
    const unsigned __int128 us1 = static_cast<unsigned __int128>(s1);
    const unsigned __int128 num = n * s2 - us1 * us1;  // n^2 * variance / 2^160, exact
    const long double sd = std::sqrt(static_cast<long double>(num)) / static_cast<long double>(n);
    const double want_sd = static_cast<double>(std::ldexp(sd, 80));
    const double want_mean = static_cast<double>(std::ldexp(static_cast<long double>(s1) / n, 80));
    const auto st = mdt::compute_stats(v);
    SCOPED_TRACE(n);
    EXPECT_LE(std::fabs(st.mean - want_mean), 4 * std::ldexp(1.0, std::ilogb(want_mean) - 52));
    if (n == 1) {
      EXPECT_EQ(st.stddev, 0.0);
    } else {
      EXPECT_LE(std::fabs(st.stddev - want_sd), 4 * std::ldexp(1.0, std::ilogb(want_sd) - 52))
          << st.stddev << " vs exact " << want_sd;
    }
  }
}

TEST(VolumeStats, KnownSmallCase) {
  Volume v = make(SampleType::u8, {8});
  const double x[] = {2, 4, 4, 4, 5, 5, 7, 9};  // population stddev exactly 2
  for (int i = 0; i < 8; ++i) v.set(static_cast<uint64_t>(i), x[i]);
  const auto s = mdt::compute_stats(v);
  EXPECT_DOUBLE_EQ(s.mean, 5.0);
  EXPECT_DOUBLE_EQ(s.stddev, 2.0);
}

TEST(CheckFinite, NamesFirstNonFiniteByIndexAndCoordinate) {
  Volume v = make(SampleType::f32, {68, 19, 3});
  std::vector<uint64_t> c = {2, 18, 0};
  const uint64_t i = v.index(c);
  ASSERT_EQ(i, 2u + 18u * 68u);
  EXPECT_TRUE(mdt::check_finite(v).is_ok());
  v.set(i, std::nan(""));
  std::vector<uint64_t> later = {5, 5, 2};
  v.set(v.index(later), INFINITY);
  auto st = mdt::check_finite(v);
  EXPECT_EQ(st.code(), Error::non_finite_sample);
  EXPECT_EQ(st.message(), "sample 1226 at (2, 18, 0) is NaN");
  EXPECT_EQ(st.to_string(), "non_finite_sample: sample 1226 at (2, 18, 0) is NaN");

  Volume d = make(SampleType::f64, {4, 4});
  d.set(13, -INFINITY);
  d.set(14, INFINITY);
  auto sd = mdt::check_finite(d);
  EXPECT_EQ(sd.code(), Error::non_finite_sample);
  EXPECT_EQ(sd.message(), "sample 13 at (1, 3) is -Inf");
  d.set(13, 0);
  EXPECT_EQ(mdt::check_finite(d).message(), "sample 14 at (2, 3) is +Inf");
}

TEST(CheckFinite, IntegerVolumesAlwaysPass) {
  for (auto t : kAllTypes) {
    if (mdt::is_float(t)) continue;
    Volume v = make(t, {10});
    v.set(3, mdt::sample_type_max(t));
    EXPECT_TRUE(mdt::check_finite(v).is_ok());
  }
}

}  // namespace
