// Synthetic volumes: formulas checked against independent evaluations, ranges, integer
// scaling, determinism and seeds, dimension rules.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "mdt/synth.hpp"
#include "mdt/volume.hpp"

namespace {

using mdt::Error;
using mdt::SampleType;
using mdt::SynthKind;
using mdt::Volume;

Volume synth(SynthKind k, std::vector<uint64_t> dims, SampleType t = SampleType::f32, uint64_t seed = 1,
             double value = 0) {
  mdt::SynthOptions o;
  o.dims = std::move(dims);
  o.type = t;
  o.seed = seed;
  o.value = value;
  auto r = mdt::synthesize(k, o);
  EXPECT_TRUE(r.is_ok()) << r.status().to_string();
  return std::move(r).value();
}

std::vector<uint8_t> bytes_of(const Volume& v) { return {v.data(), v.data() + v.byte_size()}; }

// FNV-1a over the bytes: a fixed fingerprint for generators that use integer maths only.
uint64_t fnv1a(const Volume& v) {
  uint64_t h = 0xcbf29ce484222325ull;
  for (std::size_t i = 0; i < v.byte_size(); ++i) h = (h ^ v.data()[i]) * 0x100000001b3ull;
  return h;
}

TEST(SynthKindNames, RoundTrip) {
  const char* names[] = {"marschner-lobb", "mandelbrot", "blobs", "constant", "noise", "ramp", "blobs4d", "labels"};
  for (const char* n : names) {
    auto k = mdt::parse_synth_kind(n);
    ASSERT_TRUE(k) << n;
    EXPECT_STREQ(mdt::synth_kind_name(*k), n);
  }
  EXPECT_FALSE(mdt::parse_synth_kind("marschner_lobb"));
  EXPECT_FALSE(mdt::parse_synth_kind(""));
  EXPECT_FALSE(mdt::parse_synth_kind("Noise"));
}

TEST(Synth, MarschnerLobbMatchesFormula) {
  const uint64_t n = 41;
  Volume v = synth(SynthKind::marschner_lobb, {n, n, n}, SampleType::f64);
  // Independent evaluation of Marschner & Lobb's rho with fM = 6, alpha = 0.25 in long double.
  auto rho = [](long double x, long double y, long double z) {
    const long double pi = 3.141592653589793238462643383279L;
    const long double r = std::sqrt(x * x + y * y);
    const long double rr = std::cos(2 * pi * 6 * std::cos(pi * r / 2));
    return (1 - std::sin(pi * z / 2) + 0.25L * (1 + rr)) / (2 * (1 + 0.25L));
  };
  double mn = 1e9, mx = -1e9;
  for (uint64_t z = 0; z < n; ++z)
    for (uint64_t y = 0; y < n; ++y)
      for (uint64_t x = 0; x < n; ++x) {
        std::vector<uint64_t> c = {x, y, z};
        const double got = v.get(v.index(c));
        auto coord = [&](uint64_t i) { return -1.0L + 2.0L * static_cast<long double>(i) / (n - 1); };
        ASSERT_NEAR(got, static_cast<double>(rho(coord(x), coord(y), coord(z))), 1e-12) << x << "," << y << "," << z;
        mn = std::min(mn, got);
        mx = std::max(mx, got);
      }
  // Known values: centre 0.6, top centre (z = +1) 0.2, bottom centre (z = -1) 1.0.
  std::vector<uint64_t> centre = {20, 20, 20}, top = {20, 20, 40}, bottom = {20, 20, 0};
  EXPECT_NEAR(v.get(v.index(centre)), 0.6, 1e-12);
  EXPECT_NEAR(v.get(v.index(top)), 0.2, 1e-12);
  EXPECT_NEAR(v.get(v.index(bottom)), 1.0, 1e-12);
  EXPECT_GE(mn, 0.0);
  EXPECT_LE(mx, 1.0);
}

TEST(Synth, MarschnerLobbIntegerScalingAndOtherRanks) {
  Volume f = synth(SynthKind::marschner_lobb, {17, 17, 17}, SampleType::f64);
  Volume u = synth(SynthKind::marschner_lobb, {17, 17, 17}, SampleType::u8);
  for (uint64_t i = 0; i < f.sample_count(); ++i) ASSERT_EQ(u.get(i), std::round(f.get(i) * 255.0));
  const auto s = mdt::compute_stats(u);
  EXPECT_EQ(s.max, 255.0);  // the bottom centre reaches 1.0 exactly
  // 2-D uses x and y with z = 0; 4-D repeats the 3-D field along the fourth axis.
  Volume two = synth(SynthKind::marschner_lobb, {17, 17}, SampleType::f64);
  std::vector<uint64_t> c2 = {3, 5}, c3 = {3, 5, 8};
  EXPECT_DOUBLE_EQ(two.get(two.index(c2)), f.get(f.index(c3)));
  Volume four = synth(SynthKind::marschner_lobb, {9, 9, 9, 3}, SampleType::f32);
  for (uint64_t i = 0; i < 9 * 9 * 9; ++i) {
    ASSERT_EQ(four.get(i), four.get(i + 729));
    ASSERT_EQ(four.get(i), four.get(i + 2 * 729));
  }
}

TEST(Synth, MandelbrotEscapeTime) {
  const uint64_t nx = 31, ny = 31, nz = 5;
  Volume v = synth(SynthKind::mandelbrot, {nx, ny, nz});
  // x = 20 -> c_re = 0, y = 15 -> c_im = 0, z = 2 -> z0 = 0: the origin never escapes.
  std::vector<uint64_t> origin = {20, 15, 2};
  EXPECT_EQ(v.get(v.index(origin)), 1.0);
  // c = -1 (x = 10) is in the set too.
  std::vector<uint64_t> minus1 = {10, 15, 2};
  EXPECT_EQ(v.get(v.index(minus1)), 1.0);
  // The corner c = -2 - 1.5i escapes at once: a small value.
  std::vector<uint64_t> corner = {0, 0, 2};
  EXPECT_LT(v.get(v.index(corner)), 0.1);
  const auto s = mdt::compute_stats(v);
  EXPECT_GE(s.min, 0.0);
  EXPECT_LE(s.max, 1.0);
  EXPECT_GT(s.stddev, 0.1);
  // The z0 offset changes the field between slices, and the field is symmetric in c_im.
  bool differs = false;
  for (uint64_t i = 0; i < nx * ny; ++i) differs |= v.get(i) != v.get(i + 2 * nx * ny);
  EXPECT_TRUE(differs);
  for (uint64_t y = 0; y < ny; ++y)
    for (uint64_t x = 0; x < nx; ++x) {
      std::vector<uint64_t> a = {x, y, 1}, b = {x, ny - 1 - y, 1};
      ASSERT_EQ(v.get(v.index(a)), v.get(v.index(b)));
    }
  // 2-D works; 1-D and 4-D do not.
  EXPECT_TRUE(mdt::synthesize(SynthKind::mandelbrot, {.dims = {16, 16}}).is_ok());
  EXPECT_EQ(mdt::synthesize(SynthKind::mandelbrot, {.dims = {16}}).code(), Error::invalid_argument);
  EXPECT_EQ(mdt::synthesize(SynthKind::mandelbrot, {.dims = {4, 4, 4, 4}}).code(), Error::invalid_argument);
}

TEST(Synth, BlobsAnyRankSeededDeterministic) {
  for (std::vector<uint64_t> dims : {std::vector<uint64_t>{200}, {40, 30}, {16, 16, 16}, {6, 5, 4, 3, 2}}) {
    Volume a = synth(SynthKind::blobs, dims, SampleType::f32, 9);
    Volume b = synth(SynthKind::blobs, dims, SampleType::f32, 9);
    Volume c = synth(SynthKind::blobs, dims, SampleType::f32, 10);
    EXPECT_EQ(bytes_of(a), bytes_of(b));
    EXPECT_NE(bytes_of(a), bytes_of(c));
    const auto s = mdt::compute_stats(a);
    EXPECT_GE(s.min, 0.0);
    EXPECT_LE(s.max, 1.0);
    EXPECT_GT(s.max, 0.1);
  }
  Volume f = synth(SynthKind::blobs, {24, 24, 24}, SampleType::f64, 4);
  Volume u = synth(SynthKind::blobs, {24, 24, 24}, SampleType::u16, 4);
  for (uint64_t i = 0; i < f.sample_count(); ++i) ASSERT_EQ(u.get(i), std::round(f.get(i) * 65535.0));
}

// labels: whole values 0..12 (0 = background), the same in every type, seeded, and piecewise
// constant: most samples equal their x neighbour, several labels and the background occur.
TEST(Synth, LabelsArePiecewiseConstantWholeValues) {
  for (std::vector<uint64_t> dims : {std::vector<uint64_t>{300}, {50, 40}, {40, 36, 30}, {10, 9, 8, 7}}) {
    Volume a = synth(SynthKind::labels, dims, SampleType::u8, 5);
    Volume b = synth(SynthKind::labels, dims, SampleType::u8, 5);
    Volume c = synth(SynthKind::labels, dims, SampleType::u8, 6);
    Volume f = synth(SynthKind::labels, dims, SampleType::f32, 5);
    EXPECT_EQ(bytes_of(a), bytes_of(b));
    EXPECT_NE(bytes_of(a), bytes_of(c));
    bool seen[13] = {};
    uint64_t same = 0;
    for (uint64_t i = 0; i < a.sample_count(); ++i) {
      const double x = a.get(i);
      ASSERT_EQ(x, std::floor(x));
      ASSERT_GE(x, 0.0);
      ASSERT_LE(x, 12.0);
      ASSERT_EQ(f.get(i), x);
      seen[static_cast<int>(x)] = true;
      if (i % dims[0] != 0) same += a.get(i - 1) == x;
    }
    int labels = 0;
    for (int l = 1; l <= 12; ++l) labels += seen[l];
    EXPECT_TRUE(seen[0]) << "no background";
    EXPECT_GE(labels, dims.size() == 1 ? 2 : 4);
    EXPECT_GT(static_cast<double>(same), 0.85 * static_cast<double>(a.sample_count() - a.sample_count() / dims[0]));
  }
}

TEST(Synth, Blobs4dMoveOverTime) {
  Volume v = synth(SynthKind::blobs4d, {16, 16, 16, 5}, SampleType::f32, 3);
  EXPECT_EQ(v.rank(), 4);
  const uint64_t frame = 16 * 16 * 16;
  // Frames differ (the blobs move) and the field is a smooth function: the centroid moves
  // by a bounded amount between consecutive frames.
  auto centroid_x = [&](uint64_t t) {
    double s = 0, w = 0;
    for (uint64_t i = 0; i < frame; ++i) {
      const double x = v.get(t * frame + i);
      s += x * static_cast<double>(i % 16);
      w += x;
    }
    return s / w;
  };
  bool differs = false;
  for (uint64_t i = 0; i < frame; ++i) differs |= v.get(i) != v.get(4 * frame + i);
  EXPECT_TRUE(differs);
  for (uint64_t t = 0; t + 1 < 5; ++t) EXPECT_LT(std::fabs(centroid_x(t + 1) - centroid_x(t)), 4.0);
  Volume again = synth(SynthKind::blobs4d, {16, 16, 16, 5}, SampleType::f32, 3);
  EXPECT_EQ(bytes_of(v), bytes_of(again));
  EXPECT_EQ(mdt::synthesize(SynthKind::blobs4d, {.dims = {8, 8, 8}}).code(), Error::invalid_argument);
}

TEST(Synth, ConstantStoresValue) {
  Volume f = synth(SynthKind::constant, {5, 5}, SampleType::f32, 1, 0.25);
  Volume u = synth(SynthKind::constant, {5, 5}, SampleType::u8, 1, 3.5);
  Volume c = synth(SynthKind::constant, {5, 5}, SampleType::i8, 1, -1000);
  for (uint64_t i = 0; i < 25; ++i) {
    EXPECT_EQ(f.get(i), 0.25);
    EXPECT_EQ(u.get(i), 4.0);
    EXPECT_EQ(c.get(i), -128.0);
  }
}

uint64_t splitmix(uint64_t& s) {
  uint64_t z = (s += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

TEST(Synth, NoiseIsSplitMix64) {
  // Reference values of splitmix64 (Vigna) for seed 1234567, as published with the algorithm.
  uint64_t s = 1234567;
  EXPECT_EQ(splitmix(s), 6457827717110365317ull);
  EXPECT_EQ(splitmix(s), 3203168211198807973ull);

  Volume f = synth(SynthKind::noise, {1000}, SampleType::f64, 77);
  uint64_t st = 77;
  for (uint64_t i = 0; i < 1000; ++i) ASSERT_EQ(f.get(i), static_cast<double>(splitmix(st) >> 11) * 0x1.0p-53);
  Volume u = synth(SynthKind::noise, {1000}, SampleType::u8, 77);
  Volume i16 = synth(SynthKind::noise, {1000}, SampleType::i16, 77);
  st = 77;
  for (uint64_t i = 0; i < 1000; ++i) ASSERT_EQ(u.get(i), static_cast<double>(splitmix(st) >> 56));
  st = 77;
  for (uint64_t i = 0; i < 1000; ++i) ASSERT_EQ(i16.get(i), -32768.0 + static_cast<double>(splitmix(st) >> 48));
}

TEST(Synth, NoiseStatisticsAndRange) {
  Volume f = synth(SynthKind::noise, {100, 100, 10}, SampleType::f32, 5);
  const auto s = mdt::compute_stats(f);
  EXPECT_GE(s.min, 0.0);
  EXPECT_LT(s.max, 1.0);
  EXPECT_NEAR(s.mean, 0.5, 0.005);
  EXPECT_NEAR(s.stddev, 1.0 / std::sqrt(12.0), 0.005);
  Volume u = synth(SynthKind::noise, {100, 100}, SampleType::u8, 5);
  const auto su = mdt::compute_stats(u);
  EXPECT_EQ(su.min, 0.0);
  EXPECT_EQ(su.max, 255.0);
  Volume i = synth(SynthKind::noise, {100, 100}, SampleType::i32, 5);
  const auto si = mdt::compute_stats(i);
  EXPECT_LT(si.min, -2.0e9);
  EXPECT_GT(si.max, 2.0e9);
  EXPECT_NE(bytes_of(synth(SynthKind::noise, {64}, SampleType::u8, 1)),
            bytes_of(synth(SynthKind::noise, {64}, SampleType::u8, 2)));
}

TEST(Synth, RampIsSumOfNormalisedCoordinates) {
  Volume f = synth(SynthKind::ramp, {4, 5, 2}, SampleType::f64);
  Volume u = synth(SynthKind::ramp, {4, 5, 2}, SampleType::u8);
  for (uint64_t z = 0; z < 2; ++z)
    for (uint64_t y = 0; y < 5; ++y)
      for (uint64_t x = 0; x < 4; ++x) {
        std::vector<uint64_t> c = {x, y, z};
        const double want = static_cast<double>(x) / 4.0 + static_cast<double>(y) / 5.0 + static_cast<double>(z) / 2.0;
        EXPECT_DOUBLE_EQ(f.get(f.index(c)), want);
        EXPECT_EQ(u.get(u.index(c)), std::round(want / 3.0 * 255.0));
      }
}

TEST(Synth, FingerprintsOfIntegerOnlyGenerators) {
  // These depend on nothing but integer and exactly rounded double maths: the same bytes on
  // every machine. (The transcendental kinds are checked against formulas instead.)
  const uint64_t noise = fnv1a(synth(SynthKind::noise, {16, 16, 16}, SampleType::u8, 1));
  const uint64_t ramp = fnv1a(synth(SynthKind::ramp, {16, 16, 16}, SampleType::u16));
  EXPECT_EQ(noise, fnv1a(synth(SynthKind::noise, {16, 16, 16}, SampleType::u8, 1)));
  EXPECT_NE(noise, ramp);
  // Recompute the noise fingerprint from the reference generator.
  uint64_t st = 1, h = 0xcbf29ce484222325ull;
  for (int i = 0; i < 4096; ++i) h = (h ^ (splitmix(st) >> 56)) * 0x100000001b3ull;
  EXPECT_EQ(noise, h);
}

TEST(Synth, RejectsBadDims) {
  EXPECT_EQ(mdt::synthesize(SynthKind::noise, {.dims = {}}).code(), Error::invalid_argument);
  EXPECT_EQ(mdt::synthesize(SynthKind::ramp, {.dims = {4, 0}}).code(), Error::invalid_argument);
  EXPECT_EQ(mdt::synthesize(SynthKind::blobs, {.dims = std::vector<uint64_t>(9, 2)}).code(), Error::invalid_argument);
}

}  // namespace
