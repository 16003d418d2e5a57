// Predictive sample codec (format-spec/predictive-codec.md): round trips, error bounds on the
// shared volumes, extreme values, and hostile payloads.
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cfloat>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "internal/predictive.hpp"
#include "internal/range_coder.hpp"
#include "test_support.hpp"

using mdt::Error;
using mdt::SampleType;
using mdt::detail::PredictiveParams;
using mdt::detail::predictive_decode;
using mdt::detail::predictive_encode;

namespace {

std::size_t tsize(SampleType t) {
  switch (t) {
    case SampleType::u8: case SampleType::i8: return 1;
    case SampleType::u16: case SampleType::i16: return 2;
    case SampleType::f64: return 8;
    default: return 4;
  }
}

double get(SampleType t, const std::vector<uint8_t>& b, std::size_t i) {
  const uint8_t* p = b.data() + i * tsize(t);
  switch (t) {
    case SampleType::u8: return *p;
    case SampleType::i8: { int8_t v; std::memcpy(&v, p, 1); return v; }
    case SampleType::u16: { uint16_t v; std::memcpy(&v, p, 2); return v; }
    case SampleType::i16: { int16_t v; std::memcpy(&v, p, 2); return v; }
    case SampleType::u32: { uint32_t v; std::memcpy(&v, p, 4); return v; }
    case SampleType::i32: { int32_t v; std::memcpy(&v, p, 4); return v; }
    case SampleType::f32: { float v; std::memcpy(&v, p, 4); return v; }
    case SampleType::f64: { double v; std::memcpy(&v, p, 8); return v; }
  }
  return 0;
}

void set(SampleType t, std::vector<uint8_t>& b, std::size_t i, double x) {
  uint8_t* p = b.data() + i * tsize(t);
  auto clampr = [&](double lo, double hi) { return std::round(std::min(hi, std::max(lo, x))); };
  switch (t) {
    case SampleType::u8: { auto v = static_cast<uint8_t>(clampr(0, 255)); std::memcpy(p, &v, 1); break; }
    case SampleType::i8: { auto v = static_cast<int8_t>(clampr(-128, 127)); std::memcpy(p, &v, 1); break; }
    case SampleType::u16: { auto v = static_cast<uint16_t>(clampr(0, 65535)); std::memcpy(p, &v, 2); break; }
    case SampleType::i16: { auto v = static_cast<int16_t>(clampr(-32768, 32767)); std::memcpy(p, &v, 2); break; }
    case SampleType::u32: { auto v = static_cast<uint32_t>(clampr(0, 4294967295.0)); std::memcpy(p, &v, 4); break; }
    case SampleType::i32: { auto v = static_cast<int32_t>(clampr(-2147483648.0, 2147483647.0)); std::memcpy(p, &v, 4); break; }
    case SampleType::f32: { auto v = static_cast<float>(x); std::memcpy(p, &v, 4); break; }
    case SampleType::f64: std::memcpy(p, &x, 8); break;
  }
}

// Encodes, decodes into a buffer pre-filled with the known values only, and checks that the decode
// equals the encoder's closed-loop output and that every unknown sample is within the bound.
// Returns the payload size.
std::size_t round_trip(SampleType t, const std::vector<uint32_t>& dims, const std::vector<uint8_t>& original,
                       const uint8_t* known, double eps, const PredictiveParams& p = {}) {
  std::vector<uint8_t> work = original;
  const std::vector<uint8_t> payload = predictive_encode(t, dims, work.data(), known, eps, p);
  EXPECT_FALSE(payload.empty());
  std::size_t n = 1;
  for (uint32_t d : dims) n *= d;
  const std::size_t sz = tsize(t);
  std::vector<uint8_t> out(original.size(), 0xA5);
  for (std::size_t i = 0; i < n; ++i)
    if (known && known[i]) std::memcpy(&out[i * sz], &original[i * sz], sz);
  const mdt::Status st = predictive_decode(t, dims, payload, out.data(), known);
  EXPECT_TRUE(st.is_ok()) << st.to_string();
  EXPECT_EQ(out, work) << "decoder differs from the encoder's closed-loop reconstruction";
  const bool is_f = t == SampleType::f32 || t == SampleType::f64;
  const double bound = is_f ? (eps > 0 ? eps : 0) : (eps >= 1 ? std::floor(eps) : 0);
  std::size_t bad = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (known && known[i]) {
      if (std::memcmp(&out[i * sz], &original[i * sz], sz) != 0) ++bad;
      continue;
    }
    if (bound == 0) {
      if (std::memcmp(&out[i * sz], &original[i * sz], sz) != 0) ++bad;
    } else if (!(std::fabs(get(t, out, i) - get(t, original, i)) <= bound)) {
      ++bad;
    }
  }
  EXPECT_EQ(bad, 0u) << "samples outside the bound " << bound;
  return payload.size();
}

// Smooth field plus noise, scaled to a fraction of the type's range.
std::vector<uint8_t> synth(SampleType t, const std::vector<uint32_t>& dims, double amp, double noise, uint32_t seed) {
  std::size_t n = 1;
  for (uint32_t d : dims) n *= d;
  std::vector<uint8_t> b(n * tsize(t));
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0, 1);
  for (std::size_t i = 0; i < n; ++i) {
    std::size_t r = i;
    double f = 0;
    for (std::size_t d = 0; d < dims.size(); ++d) {
      const double c = static_cast<double>(r % dims[d]);
      r /= dims[d];
      f += std::sin(0.3 * c + static_cast<double>(d));
    }
    set(t, b, i, amp * f + noise * g(rng));
  }
  return b;
}

const SampleType kAllTypes[] = {SampleType::u8, SampleType::i8, SampleType::u16, SampleType::i16,
                                SampleType::u32, SampleType::i32, SampleType::f32, SampleType::f64};

double type_amp(SampleType t) {
  switch (t) {
    case SampleType::u8: return 30;
    case SampleType::i8: return 20;
    case SampleType::u16: case SampleType::i16: return 3000;
    case SampleType::u32: case SampleType::i32: return 1e8;
    default: return 1.5;
  }
}

TEST(Predictive, RoundTripEveryTypeAndRank) {
  const std::vector<std::vector<uint32_t>> shapes = {{1}, {2}, {37}, {5, 7}, {1, 9}, {13, 3, 9}, {4, 1, 5}, {3, 5, 2, 7}};
  for (SampleType t : kAllTypes) {
    for (const auto& dims : shapes) {
      std::size_t n = 1;
      for (uint32_t d : dims) n *= d;
      const double amp = type_amp(t);
      const auto data = synth(t, dims, amp, amp * 0.05, static_cast<uint32_t>(n));
      std::vector<uint8_t> known(n);
      for (std::size_t i = 0; i < n; ++i) known[i] = (i * 7 + 3) % 5 == 0;
      for (double eps : {0.0, 0.5, amp * 0.01, amp * 0.2}) {
        for (int interp : {1, 3, 4, 5}) {  // 4, 5: the multi-axis order (§5.2)
          SCOPED_TRACE(std::string(mdt::sample_type_name(t)) + " rank " + std::to_string(dims.size()) +
                       " n " + std::to_string(n) + " eps " + std::to_string(eps) + " interp " + std::to_string(interp));
          PredictiveParams p;
          p.interpolation = interp;
          p.try_both_interpolations = false;
          p.try_stored_fallback = false;
          round_trip(t, dims, data, nullptr, eps, p);
          round_trip(t, dims, data, known.data(), eps, p);
          round_trip(t, dims, data, known.data(), eps);  // default search
          p.entropy = 1;  // mode 3, symbol streams
          round_trip(t, dims, data, nullptr, eps, p);
          round_trip(t, dims, data, known.data(), eps, p);
        }
      }
    }
  }
}

// Known runs at the ends of x-rows and fully known rows (leaf boxes make these): the coder
// visits only each row's unknown span, so spans of every length around the 8-byte scan width
// and both mask values the API allows (1 and other nonzero bytes) must round-trip.
TEST(Predictive, KnownRowEndsAndFullRowsRoundTrip) {
  const std::vector<std::vector<uint32_t>> shapes = {{19}, {8, 5}, {17, 6, 5}, {24, 3, 4, 3}, {33, 9, 2}};
  for (const auto& dims : shapes) {
    std::size_t n = 1;
    for (uint32_t d : dims) n *= d;
    const std::size_t n0 = dims[0];
    std::vector<uint8_t> known(n, 0);
    for (std::size_t r = 0; r < n / n0; ++r) {
      const std::size_t pre = (r * 3) % (n0 + 1), suf = (r * 5 + 1) % (n0 + 1);
      const uint8_t mark = (r % 3 == 2) ? 7 : 1;
      for (std::size_t x = 0; x < n0; ++x) {
        const bool full = r % 4 == 1;
        const bool k = full || x < pre || x + suf >= n0 || (x * 11 + r) % 9 == 0;
        known[r * n0 + x] = k ? mark : 0;
      }
    }
    for (SampleType t : {SampleType::u8, SampleType::i16, SampleType::f32}) {
      const double amp = type_amp(t);
      const auto data = synth(t, dims, amp, amp * 0.05, static_cast<uint32_t>(n));
      for (double eps : {0.0, amp * 0.01}) {
        for (int entropy : {0, 1}) {
          SCOPED_TRACE(std::string(mdt::sample_type_name(t)) + " n0 " + std::to_string(n0) + " rank " +
                       std::to_string(dims.size()) + " eps " + std::to_string(eps) + " entropy " + std::to_string(entropy));
          PredictiveParams p;
          p.entropy = entropy;
          p.try_stored_fallback = false;
          round_trip(t, dims, data, known.data(), eps, p);
        }
      }
    }
  }
}

TEST(Predictive, AllKnownAndNoneKnown) {
  const std::vector<uint32_t> dims = {6, 5, 4};
  const auto data = synth(SampleType::i16, dims, 100, 3, 1);
  std::vector<uint8_t> all(120, 1);
  std::vector<uint8_t> work = data;
  const auto payload = predictive_encode(SampleType::i16, dims, work.data(), all.data(), 2.0);
  EXPECT_LT(payload.size(), 20u);
  EXPECT_EQ(work, data);
  std::vector<uint8_t> out = data;
  EXPECT_TRUE(predictive_decode(SampleType::i16, dims, payload, out.data(), all.data()).is_ok());
  EXPECT_EQ(out, data);
  // A payload made for "all known" does not decode against a mask with unknown samples.
  EXPECT_EQ(predictive_decode(SampleType::i16, dims, payload, out.data(), nullptr).code(), Error::corrupt_data);
}

TEST(Predictive, LosslessIsBitExactAndDeterministic) {
  const std::vector<uint32_t> dims = {17, 11, 9};
  for (SampleType t : kAllTypes) {
    const auto data = synth(t, dims, type_amp(t), type_amp(t) * 0.1, 7);
    std::vector<uint8_t> a = data, b = data;
    const auto pa = predictive_encode(t, dims, a.data(), nullptr, 0.0);
    const auto pb = predictive_encode(t, dims, b.data(), nullptr, 0.0);
    EXPECT_EQ(pa, pb) << mdt::sample_type_name(t);
    EXPECT_EQ(a, data) << "lossless encode must leave the samples unchanged";
    round_trip(t, dims, data, nullptr, 0.0);
    round_trip(t, dims, data, nullptr, -1.0);  // negative eps means lossless
    round_trip(t, dims, data, nullptr, std::nan(""));
  }
}

TEST(Predictive, ExtremeValues) {
  const std::vector<uint32_t> dims = {9, 7, 5};
  const std::size_t n = 9 * 7 * 5;
  std::mt19937 rng(3);
  for (SampleType t : kAllTypes) {
    const double lo = t == SampleType::f32 ? -FLT_MAX : t == SampleType::f64 ? -DBL_MAX : mdt::sample_type_min(t);
    const double hi = t == SampleType::f32 ? FLT_MAX : t == SampleType::f64 ? DBL_MAX : mdt::sample_type_max(t);
    std::vector<uint8_t> b(n * tsize(t));
    for (std::size_t i = 0; i < n; ++i) {
      const unsigned r = rng() % 6;
      double x = r == 0 ? lo : r == 1 ? hi : r == 2 ? 0 : r == 3 ? (rng() & 1 ? lo : hi) * 0.5 : (double)(rng() % 7);
      if (t == SampleType::f32 && r == 5) x = (rng() & 1 ? 1 : -1) * FLT_MIN / 8;   // denormals
      if (t == SampleType::f64 && r == 5) x = (rng() & 1 ? 1 : -1) * DBL_MIN / 8;
      set(t, b, i, x);
    }
    SCOPED_TRACE(mdt::sample_type_name(t));
    for (double eps : {0.0, 1e-300, 1e-40, 0.25, 3.0, 1e6, 1e30, 1e300, DBL_MAX,
                       std::numeric_limits<double>::infinity()}) {
      SCOPED_TRACE(eps);
      round_trip(t, dims, b, nullptr, eps);
      PredictiveParams streams;
      streams.entropy = 1;  // huge codes take the extra-bits path, the rest escapes
      round_trip(t, dims, b, nullptr, eps, streams);
    }
  }
}

TEST(Predictive, HugeEpsOnIntegersStaysInRange) {
  // Decoded values must be clamped into the type: a u8 decode never wraps.
  const std::vector<uint32_t> dims = {31, 3};
  std::vector<uint8_t> b(93);
  for (std::size_t i = 0; i < b.size(); ++i) b[i] = (i % 3 == 0) ? 255 : (i % 3 == 1 ? 0 : 250);
  for (double eps : {1.0, 100.0, 254.0, 255.0, 1e9}) round_trip(SampleType::u8, dims, b, nullptr, eps);
}

TEST(Predictive, PiecewiseConstantCompressesWell) {
  const std::vector<uint32_t> dims = {64, 64, 64};
  std::vector<uint8_t> b(64 * 64 * 64);
  for (int z = 0; z < 64; ++z)
    for (int y = 0; y < 64; ++y)
      for (int x = 0; x < 64; ++x) {
        const int dx = x - 30, dy = y - 34, dz = z - 31;
        b[(z * 64 + y) * 64 + x] = static_cast<uint8_t>(dx * dx + dy * dy + dz * dz < 400 ? 7 : (x > 50 ? 3 : 0));
      }
  const std::size_t bytes = round_trip(SampleType::u8, dims, b, nullptr, 0.0);
  EXPECT_LT(bytes, b.size() / 100);
}

// The one-pass interpolation choice (PredictiveParams::interpolation = 0) against the exhaustive
// one (code with each predictor, keep the smaller), on a smooth field and on a triangle wave
// whose kinks the cubic stencil straddles, for a float and an integer type, lossy and lossless.
// Wherever the two predictors differ by more than 5 % the estimate must pick the smaller (a
// near tie may go either way: the estimate is a proxy on a subsample); most cases must be
// such clear ones, with cubic winning lossy smooth data and linear the triangle wave; and every
// estimated payload round trips within the bound.
TEST(Predictive, InterpolationEstimateMatchesTheExhaustiveChoice) {
  const std::vector<uint32_t> dims = {40, 36, 28};
  const std::size_t n = 40 * 36 * 28;
  int clear = 0;
  for (SampleType t : {SampleType::f32, SampleType::i16}) {
    for (int field = 0; field < 2; ++field) {
      std::vector<uint8_t> b(n * tsize(t));
      for (std::size_t i = 0; i < n; ++i) {
        const double x = static_cast<double>(i % 40), y = static_cast<double>(i / 40 % 36), z = static_cast<double>(i / 1440);
        const double f = field == 0 ? std::sin(0.21 * x) * std::cos(0.17 * y) + 0.5 * std::sin(0.13 * z)
                                    : std::fabs(std::fmod(x + y + z, 6.0) - 3.0) / 3.0;
        set(t, b, i, (t == SampleType::f32 ? 1.0 : 2000.0) * f);
      }
      for (double eps : {0.0, t == SampleType::f32 ? 1e-3 : 2.0}) {
        auto coded = [&](int interp, bool both) {
          PredictiveParams p;
          p.interpolation = interp;
          p.try_both_interpolations = both;
          p.try_multi = false;  // the estimate chooses within the classic order
          p.try_stored_fallback = false;
          std::vector<uint8_t> w = b;
          return predictive_encode(t, dims, w.data(), nullptr, eps, p);
        };
        const double lin = static_cast<double>(coded(1, false).size()), cub = static_cast<double>(coded(3, false).size());
        const int best = lin < cub ? 1 : 3;
        const std::string what = "field " + std::to_string(field) + " type " + std::to_string(static_cast<int>(t)) +
                                 " eps " + std::to_string(eps) + ": linear " + std::to_string(lin) + " cubic " +
                                 std::to_string(cub);
        if (eps > 0 || t == SampleType::i16) EXPECT_EQ(best, field == 0 ? 3 : 1) << what;
        auto info = mdt::detail::predictive_peek(coded(0, true));
        ASSERT_TRUE(info.is_ok());
        if (std::max(lin, cub) > 1.05 * std::min(lin, cub)) {
          ++clear;
          EXPECT_EQ(info->interpolation, best) << what;
        }
        PredictiveParams p;
        p.interpolation = 0;
        round_trip(t, dims, b, nullptr, eps, p);
      }
    }
  }
  EXPECT_GE(clear, 6) << "the fields no longer separate the predictors";
}

// ---- hostile payloads ----------------------------------------------------------------------------

// interpolation 5: the multi-axis order (payload version 3).
std::vector<uint8_t> small_payload(SampleType t, std::vector<uint32_t> dims, double eps, std::vector<uint8_t>* data,
                                   int entropy = 0, int interpolation = 3) {
  *data = synth(t, dims, type_amp(t), type_amp(t) * 0.3, 11);
  std::vector<uint8_t> work = *data;
  PredictiveParams p;
  p.try_stored_fallback = false;
  p.try_multi = false;
  p.interpolation = interpolation;
  p.entropy = entropy;
  return predictive_encode(t, dims, work.data(), nullptr, eps, p);
}

TEST(Predictive, EveryTruncationFails) {
  for (SampleType t : {SampleType::u8, SampleType::i16, SampleType::f32, SampleType::f64})
  for (int entropy : {0, 1})
  for (int interp : {3, 5}) {
    for (double eps : {0.0, type_amp(t) * 0.01}) {
      SCOPED_TRACE(std::string(mdt::sample_type_name(t)) + " mode " + (entropy ? "3" : "1") + " interp " + std::to_string(interp));
      const std::vector<uint32_t> dims = {7, 6, 5};
      std::vector<uint8_t> data;
      const auto payload = small_payload(t, dims, eps, &data, entropy, interp);
      std::vector<uint8_t> out(data.size());
      ASSERT_TRUE(predictive_decode(t, dims, payload, out.data(), nullptr).is_ok());
      for (std::size_t len = 0; len < payload.size(); ++len) {
        const std::vector<uint8_t> cut(payload.begin(), payload.begin() + static_cast<std::ptrdiff_t>(len));
        const mdt::Status st = predictive_decode(t, dims, cut, out.data(), nullptr);
        EXPECT_FALSE(st.is_ok()) << "truncated to " << len << " of " << payload.size();
        EXPECT_FALSE(st.message().empty());
      }
      std::vector<uint8_t> longer = payload;
      longer.push_back(0);
      EXPECT_EQ(predictive_decode(t, dims, longer, out.data(), nullptr).code(), Error::corrupt_data);
    }
  }
}

TEST(Predictive, ByteFlipsNeverCrash) {
  for (SampleType t : {SampleType::u8, SampleType::i32, SampleType::f32, SampleType::f64})
  for (int entropy : {0, 1})
  for (int interp : {3, 5}) {
    for (double eps : {0.0, type_amp(t) * 0.05}) {
      const std::vector<uint32_t> dims = {9, 5, 4};
      std::vector<uint8_t> data;
      const auto payload = small_payload(t, dims, eps, &data, entropy, interp);
      std::vector<uint8_t> out(data.size());
      int failures = 0;
      for (std::size_t i = 0; i < payload.size(); ++i) {
        for (uint8_t mask : {uint8_t{0x01}, uint8_t{0x80}, uint8_t{0xff}, uint8_t{0x10}}) {
          std::vector<uint8_t> bad = payload;
          bad[i] ^= mask;
          const mdt::Status st = predictive_decode(t, dims, bad, out.data(), nullptr);
          if (!st.is_ok()) {
            ++failures;
            EXPECT_FALSE(st.message().empty());
          } else if (t != SampleType::f32 && t != SampleType::f64) {
            // A flip that slips through still yields in-range integers (nothing to check: the type
            // itself bounds them); floats may decode to any value.
          }
        }
      }
      EXPECT_GT(failures, 0);
    }
  }
}

TEST(Predictive, HeaderErrorsAreNamed) {
  const std::vector<uint32_t> dims = {8, 8};
  std::vector<uint8_t> data;
  const auto payload = small_payload(SampleType::u16, dims, 0.0, &data);
  std::vector<uint8_t> out(data.size());
  auto with = [&](std::size_t i, uint8_t v) {
    std::vector<uint8_t> b = payload;
    b[i] = v;
    return predictive_decode(SampleType::u16, dims, b, out.data(), nullptr).code();
  };
  ASSERT_EQ(payload[0], 4);  // mode 1: counted adaptation
  EXPECT_EQ(with(0, 3), Error::corrupt_data);         // version 3 requires the Multi flag
  EXPECT_EQ(with(0, 5), Error::unsupported_version);
  EXPECT_EQ(with(0, 0), Error::unsupported_version);
  {
    std::vector<uint8_t> b = payload;  // Multi in a version 1 or 2 payload
    b[3] |= 8;
    for (uint8_t ver : {uint8_t{1}, uint8_t{2}}) {
      b[0] = ver;
      EXPECT_EQ(predictive_decode(SampleType::u16, dims, b, out.data(), nullptr).code(), Error::corrupt_data);
    }
  }
  EXPECT_EQ(with(1, 9), Error::corrupt_data);                 // mode
  EXPECT_EQ(with(2, 1), Error::corrupt_data);                 // sample type differs
  EXPECT_EQ(with(3, payload[3] | 0x80), Error::reserved_bits);
  EXPECT_EQ(predictive_decode(SampleType::u16, std::vector<uint32_t>{8, 9}, payload, out.data(), nullptr).code(),
            Error::corrupt_data);  // coded count differs from the page
  EXPECT_EQ(predictive_decode(SampleType::u16, std::vector<uint32_t>{}, payload, out.data(), nullptr).code(),
            Error::invalid_argument);
  EXPECT_EQ(predictive_decode(SampleType::u16, dims, std::span<const uint8_t>(), out.data(), nullptr).code(),
            Error::truncated);
  auto info = mdt::detail::predictive_peek(payload);
  ASSERT_TRUE(info.is_ok());
  EXPECT_EQ(info->version, 4);
  EXPECT_EQ(info->coded, 64u);
  // A multi-axis payload in mode 1 is version 4 too; as version 1 or 2 it is refused.
  const auto multi = small_payload(SampleType::u16, dims, 0.0, &data, 0, 5);
  auto minfo = mdt::detail::predictive_peek(multi);
  ASSERT_TRUE(minfo.is_ok());
  EXPECT_EQ(minfo->version, 4);
  EXPECT_TRUE(minfo->multi);
  ASSERT_TRUE(predictive_decode(SampleType::u16, dims, multi, out.data(), nullptr).is_ok());
  for (uint8_t ver : {uint8_t{1}, uint8_t{2}}) {
    std::vector<uint8_t> b = multi;
    b[0] = ver;
    EXPECT_EQ(predictive_decode(SampleType::u16, dims, b, out.data(), nullptr).code(), Error::corrupt_data);
  }
}

// ---- the multi-axis order (§5.2, flag Multi) ------------------------------------------------------

// An implementation of §5.2 and §6.2 written from the spec, on a block whose even lattice is known:
// only level 1 is coded, each unknown sample's original is set to the spec's prediction, and a
// lossy bound keeps the code at 0 wherever the codec predicts the same value. So the decode
// equals the original exactly iff every prediction is the spec's (a different one within the
// bound decodes to itself, a farther one to another value).
struct SpecBlock {
  std::vector<uint32_t> n;
  std::vector<double> v;  // the block, row-major, dimension 0 fastest
  std::vector<uint8_t> known;
};

double spec_axis(const SpecBlock& b, std::vector<int64_t> c, int d, bool cubic, bool is_int, bool& two_sided,
                 double& gap) {
  const int64_t x = c[std::size_t(d)], nd = b.n[std::size_t(d)];
  auto at = [&](int64_t off) {
    std::vector<int64_t> q = c;
    q[std::size_t(d)] = x + off;
    std::size_t i = 0, st = 1;
    for (std::size_t e = 0; e < b.n.size(); ++e) { i += static_cast<std::size_t>(q[e]) * st; st *= b.n[e]; }
    return b.v[i];
  };
  const bool hasA = x >= 3, hasC = x + 1 < nd, hasD = x + 3 < nd;
  const double B = at(-1);
  two_sided = hasC;
  if (!hasC) return B;
  const double C = at(1);
  gap = std::fabs(C - B);
  double num, den;
  if (cubic && hasA && hasD) { num = -at(-3) + 9 * B + 9 * C - at(3); den = 16; }
  else if (cubic && hasD) { num = 3 * B + 6 * C - at(3); den = 8; }
  else if (cubic && hasA) { num = -at(-3) + 6 * B + 3 * C; den = 8; }
  else { num = B + C; den = 2; }
  if (!is_int) {  // the float path's binary64 expressions, in the spec's order
    const double a = hasA ? at(-3) : 0, dd = hasD ? at(3) : 0;
    if (cubic && hasA && hasD) return (((9.0 * B - a) + 9.0 * C) - dd) * 0.0625;
    if (cubic && hasD) return ((3.0 * B + 6.0 * C) - dd) * 0.125;
    if (cubic && hasA) return ((6.0 * B - a) + 3.0 * C) * 0.125;
    return (B + C) * 0.5;
  }
  // round_half_away(num / den) on exact integers
  const double r = num >= 0 ? std::floor((num + den / 2) / den) : -std::floor((-num + den / 2) / den);
  return std::clamp(r, 0.0, 65535.0);
}

// w: the bin width (integer path 2h + 1, float path binw); hw: the weights' offset (spec: w / 2).
SpecBlock spec_block(const std::vector<uint32_t>& n, bool cubic, bool is_int, double w, double hw) {
  SpecBlock b;
  b.n = n;
  std::size_t total = 1;
  for (uint32_t e : n) total *= e;
  b.v.assign(total, 0);
  b.known.assign(total, 0);
  const int k = static_cast<int>(n.size());
  std::vector<int64_t> c(n.size());
  for (std::size_t i = 0; i < total; ++i) {  // the known even lattice: uneven gradients per axis
    std::size_t r = i;
    bool even = true;
    for (int d = 0; d < k; ++d) { c[std::size_t(d)] = static_cast<int64_t>(r % n[std::size_t(d)]); r /= n[std::size_t(d)]; even &= c[std::size_t(d)] % 2 == 0; }
    if (!even) continue;
    b.known[i] = 1;
    const double x = static_cast<double>(c[0]), y = static_cast<double>(c[1]), z = k > 2 ? static_cast<double>(c[2]) : 0;
    // a pseudo-random part, so that the axes disagree and the weights matter
    const int64_t h = c[0] * 13 + c[1] * 7 + (k > 2 ? c[2] * 5 : 0);
    const double rnd = static_cast<double>(h * h % 17);
    b.v[i] = is_int ? 1000 + 310 * x + 23 * y * y + 700 * z * (x > 1 ? 1 : 0) + rnd * 60
                    : 0.37 + 0.11 * x - 0.013 * y * y + 0.6 * z * (x > 1 ? 1 : 0) + 0.02 * rnd;
  }
  // Level 1 (every coarser position is even, so known): sets M by size, then bitmask.
  for (int m = 1; m <= k; ++m)
    for (unsigned M = 1; M < (1u << k); ++M) {
      if (std::popcount(M) != m) continue;
      for (std::size_t i = 0; i < total; ++i) {  // index order = the spec's lexicographic order
        std::size_t r = i;
        bool in = true;
        for (int d = 0; d < k; ++d) {
          c[std::size_t(d)] = static_cast<int64_t>(r % n[std::size_t(d)]);
          r /= n[std::size_t(d)];
          in &= (c[std::size_t(d)] % 2 == 1) == ((M >> d & 1) != 0);
        }
        if (!in) continue;
        double P1 = 0, num = 0, den = 0, lo = 0, hi = 0, first_two = 0;
        int two = 0, j = 0;
        for (int d = 0; d < k; ++d) {
          if (!(M >> d & 1)) continue;
          bool ts = false;
          double gap = 0;
          const double P = spec_axis(b, c, d, cubic, is_int, ts, gap);
          if (j++ == 0) P1 = P;
          if (!ts) continue;
          const double wt = 1.0 / (gap + hw);
          num = num + wt * P;
          den = den + wt;
          if (two++ == 0) { lo = hi = first_two = P; } else { lo = std::min(lo, P); hi = std::max(hi, P); }
        }
        double P = two == 0 ? P1 : first_two;
        if (two >= 2) {
          const double q = num / den;
          if (!is_int) P = q;
          else if (!(q > lo)) P = lo;
          else if (!(q < hi)) P = hi;
          else P = std::clamp(std::copysign(std::floor(std::fabs(q) + 0.5), q), lo, hi);
        }
        // The original: the prediction plus a small nonzero code now and then, which the codec
        // reconstructs exactly (P + q * w), so that the axes of later sets disagree.
        const int64_t q = static_cast<int64_t>((i * 2654435761u) >> 7 & 0xffff) % 5 - 2;
        b.v[i] = is_int ? std::clamp(P + static_cast<double>(q) * w, 0.0, 65535.0) : P + static_cast<double>(q) * w;
      }
    }
  return b;
}

TEST(PredictiveMulti, PredictionsFollowTheSpec) {
  // {4, 5, 3}: x = 3 has no C (one-sided), every other axis both kinds; 3-D: sets of 1, 2, 3 axes.
  for (const auto& dims : {std::vector<uint32_t>{4, 5, 3}, std::vector<uint32_t>{7, 6}, std::vector<uint32_t>{5, 3, 3, 3}}) {
    for (bool cubic : {false, true}) {
      for (int entropy : {0, 1}) {
        SCOPED_TRACE("rank " + std::to_string(dims.size()) + (cubic ? " cubic" : " linear") + " entropy " + std::to_string(entropy));
        PredictiveParams p;
        p.interpolation = cubic ? 5 : 4;
        p.try_both_interpolations = false;
        p.try_multi = false;
        p.try_stored_fallback = false;
        p.entropy = entropy;
        p.alpha_code = 0;
        // u16, bound 40: w = 81, hw = 40.5.
        {
          const SpecBlock b = spec_block(dims, cubic, true, 81, 40.5);
          std::vector<uint8_t> data(b.v.size() * 2);
          for (std::size_t i = 0; i < b.v.size(); ++i) set(SampleType::u16, data, i, b.v[i]);
          std::vector<uint8_t> work = data;
          const auto payload = predictive_encode(SampleType::u16, dims, work.data(), b.known.data(), 40.0, p);
          auto info = mdt::detail::predictive_peek(payload);
          ASSERT_TRUE(info.is_ok());
          EXPECT_EQ(info->mode, entropy == 0 ? 1 : 3);
          EXPECT_TRUE(info->multi);
          EXPECT_EQ(info->version, entropy == 0 ? 4 : 3);
          std::vector<uint8_t> out(data.size(), 0);
          for (std::size_t i = 0; i < b.v.size(); ++i) if (b.known[i]) std::memcpy(&out[i * 2], &data[i * 2], 2);
          ASSERT_TRUE(predictive_decode(SampleType::u16, dims, payload, out.data(), b.known.data()).is_ok());
          EXPECT_EQ(out, data) << "a u16 prediction differs from the spec's";
          EXPECT_EQ(work, data);
        }
        // f64, bound 0.5: binw = 1, hw = 0.5; the decode is P + 0 * binw, bit for bit.
        {
          const SpecBlock b = spec_block(dims, cubic, false, 1.0, 0.5);
          std::vector<uint8_t> data(b.v.size() * 8);
          std::memcpy(data.data(), b.v.data(), data.size());
          std::vector<uint8_t> work = data;
          const auto payload = predictive_encode(SampleType::f64, dims, work.data(), b.known.data(), 0.5, p);
          std::vector<uint8_t> out(data.size(), 0);
          for (std::size_t i = 0; i < b.v.size(); ++i) if (b.known[i]) std::memcpy(&out[i * 8], &data[i * 8], 8);
          ASSERT_TRUE(predictive_decode(SampleType::f64, dims, payload, out.data(), b.known.data()).is_ok());
          EXPECT_EQ(out, data) << "an f64 prediction differs from the spec's";
        }
      }
    }
  }
}

// The weights matter: with plain averaging (hw huge) the same block's predictions differ, so the
// test above would notice an unweighted implementation.
TEST(PredictiveMulti, TheSpecBlockDependsOnTheWeights) {
  const SpecBlock a = spec_block({4, 5, 3}, true, true, 81, 40.5), b = spec_block({4, 5, 3}, true, true, 81, 1e12);
  std::size_t differ = 0;
  for (std::size_t i = 0; i < a.v.size(); ++i) differ += a.v[i] != b.v[i];
  EXPECT_GT(differ, 3u);
}

// The encoder keeps the multi-axis order only where it is smaller, and a forced one round-trips
// within the bound on every type (RoundTripEveryTypeAndRank). On a noise-dominated 3-D field it
// wins: the mean of two or three one-axis predictions has less noise than any one of them.
TEST(PredictiveMulti, DefaultSearchKeepsTheSmallerOrder) {
  const std::vector<uint32_t> dims = {40, 36, 30};
  for (SampleType t : {SampleType::u16, SampleType::f32}) {
    const double amp = type_amp(t);
    const auto data = synth(t, dims, amp, amp * 0.2, 7);  // noise-dominated, as in MRI
    for (double eps : {amp * 0.001, amp * 0.02}) {
      SCOPED_TRACE(std::string(mdt::sample_type_name(t)) + " eps " + std::to_string(eps));
      PredictiveParams classic;
      classic.try_multi = false;
      classic.try_stored_fallback = false;
      PredictiveParams any = classic;
      any.try_multi = true;
      const std::size_t c = round_trip(t, dims, data, nullptr, eps, classic);
      const std::size_t m = round_trip(t, dims, data, nullptr, eps, any);
      EXPECT_LE(m, c);
      EXPECT_LT(m, c) << "the multi-axis order should win on this field";
    }
  }
}

// ---- mode 3 (symbol streams) ----------------------------------------------------------------------

// The payload of format-spec/predictive-codec.md §9.2, written by hand from the spec: u8, extents
// {2}, values 200 10, lossless, linear. The origin (group 1, bucket 15: stream 31) has P = 0,
// q = 200, u = 400 = 2^8 + 144: symbol 185 + 8, extra bits 0x90. Index 1 (group 0, activity 0:
// stream 0) has P = 200, q = -190, u = 379 = 2^8 + 123: symbol 193, extra bits 0x7b.
const std::vector<uint8_t> kHandStreams = {
    0x02, 0x03, 0x01, 0x00, 0, 0, 0, 0, 0, 0, 0, 0, 0x00, 0x00, 0x02,  // header
    0x81, 0x80, 0x80, 0x80, 0x08,                                       // Stream_Mask bits 0, 31
    0x00, 0x01, 0xc1,                                                   // stream 0
    0x00, 0x01, 0xc1,                                                   // stream 31
    0x00, 0x02, 0x90, 0x7b,                                             // Extra_Bits
    0x00, 0x00};                                                        // Escapes

TEST(PredictiveStreams, HandWrittenPayloadFromTheSpec) {
  const std::vector<uint32_t> dims = {2};
  std::vector<uint8_t> out(2, 0);
  const mdt::Status st = predictive_decode(SampleType::u8, dims, kHandStreams, out.data(), nullptr);
  ASSERT_TRUE(st.is_ok()) << st.to_string();
  EXPECT_EQ(out, (std::vector<uint8_t>{200, 10}));
  // The encoder, restricted to linear prediction and symbol streams, writes exactly these bytes.
  std::vector<uint8_t> in = {200, 10};
  PredictiveParams p;
  p.interpolation = 1;
  p.try_both_interpolations = false;
  p.try_stored_fallback = false;
  p.entropy = 1;
  EXPECT_EQ(predictive_encode(SampleType::u8, dims, in.data(), nullptr, 0.0, p), kHandStreams);
  auto info = mdt::detail::predictive_peek(kHandStreams);
  ASSERT_TRUE(info.is_ok());
  EXPECT_EQ(info->version, 2);
  EXPECT_EQ(info->mode, 3);
}

TEST(PredictiveStreams, MalformedStreamsAreNamed) {
  const std::vector<uint32_t> dims = {2};
  std::vector<uint8_t> out(2);
  auto code = [&](std::vector<uint8_t> b) { return predictive_decode(SampleType::u8, dims, b, out.data(), nullptr); };
  auto edit = [&](std::size_t i, uint8_t v) {
    std::vector<uint8_t> b = kHandStreams;
    b[i] = v;
    return code(b).code();
  };
  EXPECT_EQ(edit(0, 1), Error::corrupt_data);   // mode 3 needs payload version 2
  EXPECT_EQ(edit(0, 4), Error::corrupt_data);   // version 4 is for mode 1 only
  EXPECT_EQ(edit(3, 4), Error::corrupt_data);   // candidate mode is not allowed in mode 3
  EXPECT_EQ(edit(22, 250), Error::corrupt_data);  // symbol 250 is invalid
  EXPECT_EQ(edit(22, 0xff), Error::corrupt_data);  // an escape with no escape bytes
  EXPECT_EQ(edit(20, 3), Error::corrupt_data);  // unknown section codec
  EXPECT_FALSE(code([&] { auto b = kHandStreams; b[21] = 2; return b; }()).is_ok());  // stream 0 claims 2 symbols
  {
    std::vector<uint8_t> b = kHandStreams;
    // The mask now reads 81 00 = stream 0 only, and stream 0's section (00 00) holds no symbol.
    b[16] = 0x00, b[17] = 0x00, b[18] = 0x00, b[19] = 0x00;
    EXPECT_EQ(code(b).code(), Error::corrupt_data);
  }
  {
    std::vector<uint8_t> b = kHandStreams;  // mask with bit 48: 7 varint bytes
    b.erase(b.begin() + 15, b.begin() + 20);
    const uint8_t mask48[] = {0x81, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x01};
    b.insert(b.begin() + 15, std::begin(mask48), std::end(mask48));
    EXPECT_EQ(code(b).code(), Error::corrupt_data);
  }
  {
    std::vector<uint8_t> b = kHandStreams;  // an extra-bits byte too many
    b[27] = 0x03;
    b.insert(b.begin() + 30, uint8_t{0});
    EXPECT_EQ(code(b).code(), Error::corrupt_data);
  }
}

TEST(PredictiveStreams, UnusedExtraBitsMustBeZero) {
  // u16 {3}, lossless: the codes carry 16, 15 and 11 extra bits (42 in all), so the last
  // extra-bits byte has unused high bits, which the spec requires to be zero.
  const std::vector<uint32_t> dims = {3};
  std::vector<uint16_t> in = {50000, 1000, 2000};
  PredictiveParams p;
  p.interpolation = 1;
  p.try_both_interpolations = false;
  p.try_stored_fallback = false;
  p.entropy = 1;
  std::vector<uint16_t> work = in;
  auto payload = predictive_encode(SampleType::u16, dims, work.data(), nullptr, 0.0, p);
  std::vector<uint16_t> out(3);
  ASSERT_TRUE(predictive_decode(SampleType::u16, dims, payload, out.data(), nullptr).is_ok());
  EXPECT_EQ(out, in);
  // The Extra_Bits section (stored) is the one before Escapes (00 00): set each unused high bit
  // of its last byte in turn.
  const std::size_t esc_at = payload.size() - 2;
  ASSERT_EQ(payload[esc_at], 0);
  ASSERT_EQ(payload[esc_at + 1], 0);
  int rejected = 0;
  for (int bit = 7; bit >= 1; --bit) {
    std::vector<uint8_t> b = payload;
    if (b[esc_at - 1] & (1u << bit)) break;  // a used bit: stop
    b[esc_at - 1] = static_cast<uint8_t>(b[esc_at - 1] | (1u << bit));
    EXPECT_EQ(predictive_decode(SampleType::u16, dims, b, out.data(), nullptr).code(), Error::corrupt_data);
    ++rejected;
  }
  EXPECT_GT(rejected, 0) << "the test volume must leave unused bits in the last extra byte";
}

// Large blocks: mode 3 stays within 1.6x of mode 1 even on these highly compressible smooth
// fields (0.3-0.6 bits per sample, where the range coder's neighbour contexts gain most; on the
// shared volumes' large pages the two are within a few percent), its rANS sections compress
// well below a byte per sample, and the default search (entropy = 2) never does worse than
// either back end alone.
TEST(PredictiveStreams, LargeBlocksStayCloseToTheRangeCoder) {
  const std::vector<uint32_t> dims = {64, 64, 48};
  for (SampleType t : {SampleType::u8, SampleType::i16, SampleType::f32}) {
    const double amp = type_amp(t);
    const auto data = synth(t, dims, amp, amp * 0.02, 5);
    for (double eps : {0.0, amp * 0.01, amp * 0.1}) {
      if (t == SampleType::f32 && eps == 0) continue;  // float images: compared elsewhere
      SCOPED_TRACE(std::string(mdt::sample_type_name(t)) + " eps " + std::to_string(eps));
      PredictiveParams p;
      p.try_stored_fallback = false;
      p.entropy = 0;
      const std::size_t rc = round_trip(t, dims, data, nullptr, eps, p);
      p.entropy = 1;
      const std::size_t st = round_trip(t, dims, data, nullptr, eps, p);
      p.entropy = 2;
      const std::size_t both = round_trip(t, dims, data, nullptr, eps, p);
      EXPECT_LT(static_cast<double>(st), 1.6 * static_cast<double>(rc));
      EXPECT_LE(both, std::min(st, rc));
      std::vector<uint8_t> work = data;
      p.entropy = 1;
      const auto payload = predictive_encode(t, dims, work.data(), nullptr, eps, p);
      auto info = mdt::detail::predictive_peek(payload);
      ASSERT_TRUE(info.is_ok());
      EXPECT_EQ(info->mode, 3);
      // 1 symbol per sample uncompressed: the streams must be entropy coded well below that.
      if (eps > 0) EXPECT_LT(payload.size(), data.size() / tsize(t) / 2);
    }
  }
}

// PredictiveParams::screen_order1 (effort fast) skips order-1 rANS where its entropy estimate says
// it cannot pay. It must still let order 1 through where it wins, as on lossless float images: a
// screen that pooled every symbol above 63 came out 1.3 % larger on the f32 blocks here and failed.
// Screened payloads round-trip exactly, within 0.5 % of the unscreened size.
TEST(PredictiveStreams, OrderOneScreenLosesAlmostNothing) {
  const std::vector<uint32_t> dims = {48, 40, 36};
  for (SampleType t : {SampleType::u8, SampleType::i16, SampleType::f32, SampleType::f64}) {
    const double amp = type_amp(t);
    for (double noise : {0.0, 0.02}) {
      const auto data = synth(t, dims, amp, amp * noise, 9);
      for (double eps : {0.0, amp * 0.01}) {
        SCOPED_TRACE(std::string(mdt::sample_type_name(t)) + " noise " + std::to_string(noise) + " eps " +
                     std::to_string(eps));
        PredictiveParams p;
        p.try_stored_fallback = false;
        p.try_both_interpolations = false;
        p.entropy = 1;
        const std::size_t plain = round_trip(t, dims, data, nullptr, eps, p);
        p.screen_order1 = true;
        const std::size_t screened = round_trip(t, dims, data, nullptr, eps, p);
        EXPECT_LE(static_cast<double>(screened), 1.005 * static_cast<double>(plain));
      }
    }
  }
}

// ---- shared volumes -----------------------------------------------------------------------------

struct SharedVolume {
  const char* name;
  SampleType type;
  uint32_t dims[3];
  double stddev;
};
const SharedVolume kVolumes[] = {
    {"ironProt", SampleType::u8, {68, 68, 68}, 39.6846},
    {"neghip", SampleType::u8, {66, 66, 66}, 43.0719},
    {"bolt", SampleType::u8, {70, 123, 66}, 81.4176},
    {"embryo", SampleType::u8, {256, 256, 256}, 15.2715},
    {"headsq_quarter", SampleType::i16, {64, 64, 93}, 579.966},
    {"HeadMRVolume", SampleType::u8, {48, 62, 42}, 35.6058},
    {"hydrogen", SampleType::f32, {64, 64, 64}, 0.0655666},
    {"frogtissue_crop", SampleType::u8, {256, 256, 128}, 3.44597},
};

bool load(const SharedVolume& v, std::vector<uint8_t>& raw) {
  const std::string path = mdt_test::shared_data_dir() + "/" + v.name + ".raw";
  FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return false;
  raw.resize(std::size_t{v.dims[0]} * v.dims[1] * v.dims[2] * tsize(v.type));
  const bool ok = std::fread(raw.data(), 1, raw.size(), f) == raw.size();
  std::fclose(f);
  return ok;
}

// Codes the volume in independent 64^3 tiles and asserts the bound on every sample.
TEST(Predictive, SharedVolumesHonourTheBound) {
  MDT_REQUIRE_SHARED_DATA();
  for (const SharedVolume& v : kVolumes) {
    std::vector<uint8_t> raw;
    ASSERT_TRUE(load(v, raw)) << v.name;
    const std::size_t sz = tsize(v.type);
    for (double frac : {0.0, 0.001, 0.01, 0.1}) {
      SCOPED_TRACE(std::string(v.name) + " eps " + std::to_string(frac) + " sigma");
      std::size_t total = 0;
      const uint32_t B = 64;
      for (uint32_t z0 = 0; z0 < v.dims[2]; z0 += B)
        for (uint32_t y0 = 0; y0 < v.dims[1]; y0 += B)
          for (uint32_t x0 = 0; x0 < v.dims[0]; x0 += B) {
            const std::vector<uint32_t> bd = {std::min(B, v.dims[0] - x0), std::min(B, v.dims[1] - y0),
                                              std::min(B, v.dims[2] - z0)};
            std::vector<uint8_t> blk(std::size_t{bd[0]} * bd[1] * bd[2] * sz);
            for (uint32_t z = 0; z < bd[2]; ++z)
              for (uint32_t y = 0; y < bd[1]; ++y)
                std::memcpy(&blk[(std::size_t{z} * bd[1] + y) * bd[0] * sz],
                            &raw[((std::size_t{z0 + z} * v.dims[1] + y0 + y) * v.dims[0] + x0) * sz], bd[0] * sz);
            total += round_trip(v.type, bd, blk, nullptr, frac * v.stddev);
            if (::testing::Test::HasFailure()) return;
          }
      EXPECT_LT(total, raw.size());
    }
  }
}

}  // namespace

// ---- counted adaptation (§7.1, payload version 4) -------------------------------------------------
namespace {

// §9.1's payload in version 4: header, range coder (stored, 11 bytes), escapes (stored, empty).
const std::vector<uint8_t> kAnnotatedV4 = {0x04, 0x01, 0x01, 0x05, 0, 0, 0, 0, 0, 0, 0, 0, 0x00, 0x00, 0x05, 0x00, 0x0b,
                                           0x00, 0xf1, 0x7c, 0xf6, 0xc8, 0xc8, 0xed, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00};

// The range encoder of predictive-codec.md §7.1, written from the text: one probability and use
// count per context; version 4's shift r = min(5, floor(log2(n + 2))), then the clamp to
// [31, 65505]; versions 1-3 shift by 5.
struct SpecCoder {
  std::vector<uint8_t> out;
  uint64_t low = 0;
  uint32_t range = 0xFFFFFFFFu;
  uint32_t cache = 0;
  uint64_t cache_size = 1;
  void shift_low() {
    if ((low % (uint64_t{1} << 32)) < 0xFF000000u || low >= (uint64_t{1} << 32)) {
      out.push_back(static_cast<uint8_t>((cache + (low >> 32)) % 256));
      for (uint64_t i = 1; i < cache_size; ++i) out.push_back(static_cast<uint8_t>((0xFF + (low >> 32)) % 256));
      cache_size = 0;
      cache = static_cast<uint32_t>((low >> 24) & 0xFF);
    }
    cache_size += 1;
    low = (low & 0x00FFFFFFu) << 8;
  }
  static int shift_of(bool counted, uint64_t n) {
    if (!counted) return 5;
    int log2 = 0;
    while ((uint64_t{2} << log2) <= n + 2) ++log2;  // floor(log2(n + 2))
    return std::min(5, log2);
  }
  void bit(uint32_t& p, uint64_t& n, int y, bool counted) {
    const uint32_t bound = (range >> 16) * p;
    if (y == 0) range = bound;
    else low += bound, range -= bound;
    const int r = shift_of(counted, n);
    p = y == 0 ? p + ((65536 - p) >> r) : p - (p >> r);
    p = std::clamp<uint32_t>(p, 31, 65505);
    n += 1;
    while (range < (1u << 24)) {
      range <<= 8;
      shift_low();
    }
  }
  void finish() {
    for (int k = 0; k < 5; ++k) shift_low();
  }
};

}  // namespace

TEST(PredictiveAdaptation, CountedScheduleMatchesTheSpec) {
  // The schedule itself: 2 updates at shift 1, 4 at 2, 8 at 3, 16 at 4, then 5.
  const std::vector<int> expect = {1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 3, 3, 3, 3, 4, 4};
  for (std::size_t n = 0; n < expect.size(); ++n) EXPECT_EQ(mdt::detail::kCountedShifts[n], expect[n]) << n;
  for (int n = 30; n < mdt::detail::kUseCap; ++n) EXPECT_EQ(mdt::detail::kCountedShifts[std::size_t(n)], 5) << n;
  EXPECT_EQ(mdt::detail::kCountedShifts[29], 4);
  // Skewed bits over a few contexts, some of them used thousands of times (counts past the cap,
  // probabilities at the clamp): the library's coder writes the spec coder's bytes and reads its
  // bits back, in both schedules.
  std::mt19937_64 rng(11);
  for (bool counted : {false, true}) {
    SCOPED_TRACE(counted ? "counted" : "fixed");
    constexpr int kContexts = 7;
    std::vector<int> ctx, bits;
    for (int i = 0; i < 20000; ++i) {
      const int c = static_cast<int>(rng() % 97) % kContexts;  // context 0 most frequent
      const double p1 = c == 0 ? 0.0005 : (c == 1 ? 0.9995 : 0.1 * c);
      ctx.push_back(c);
      bits.push_back(std::uniform_real_distribution<double>(0, 1)(rng) < p1 ? 1 : 0);
    }
    SpecCoder spec;
    std::vector<uint32_t> sp(kContexts, 32768);
    std::vector<uint64_t> sn(kContexts, 0);
    mdt::detail::RangeEncoder enc;
    std::vector<uint16_t> lp(kContexts, 32768);
    std::vector<uint8_t> ln(kContexts, 0);
    const uint8_t* shifts = counted ? mdt::detail::kCountedShifts.data() : mdt::detail::kFixedShifts.data();
    for (std::size_t i = 0; i < bits.size(); ++i) {
      spec.bit(sp[std::size_t(ctx[i])], sn[std::size_t(ctx[i])], bits[i], counted);
      mdt::detail::bit_counted(enc, lp[std::size_t(ctx[i])], ln[std::size_t(ctx[i])], bits[i], shifts);
    }
    spec.finish();
    enc.finish();
    EXPECT_EQ(enc.out, spec.out);
    mdt::detail::RangeDecoder dec;
    ASSERT_TRUE(dec.init(spec.out));
    std::vector<uint16_t> dp(kContexts, 32768);
    std::vector<uint8_t> dn(kContexts, 0);
    int wrong = 0;
    for (std::size_t i = 0; i < bits.size(); ++i)
      wrong += mdt::detail::bit_counted(dec, dp[std::size_t(ctx[i])], dn[std::size_t(ctx[i])], shifts) != bits[i];
    EXPECT_EQ(wrong, 0);
    EXPECT_FALSE(dec.bad);
    EXPECT_EQ(dp[0], 65505) << "a run of zeros ends at the clamp";
  }
}

// The mode 1 payload of §9.1 (u8, extents {5}, values 10 12 13 40 41, lossless, cubic, no
// search) as version 4 writes it, and as version 1 wrote it before: both decode to the values,
// each with its own schedule, and the encoder writes the version 4 bytes.
TEST(PredictiveAdaptation, AnnotatedPayloadsOfBothSchedules) {
  const std::vector<uint8_t> v1 = {0x01, 0x01, 0x01, 0x05, 0, 0, 0, 0, 0, 0, 0, 0, 0x00, 0x00, 0x05, 0x00, 0x0b,
                                   0x00, 0xf1, 0x7c, 0x81, 0xaa, 0x0a, 0x22, 0xf0, 0x00, 0x00, 0x00, 0x00, 0x00};
  const std::vector<uint8_t> v4 = kAnnotatedV4;
  const std::vector<uint32_t> dims = {5};
  const std::vector<uint8_t> values = {10, 12, 13, 40, 41};
  for (const auto* b : {&v1, &v4}) {
    std::vector<uint8_t> out(5, 0);
    const mdt::Status st = predictive_decode(SampleType::u8, dims, *b, out.data(), nullptr);
    ASSERT_TRUE(st.is_ok()) << st.to_string();
    EXPECT_EQ(out, values) << "version " << int((*b)[0]);
  }
  PredictiveParams p;
  p.interpolation = 3;
  p.try_both_interpolations = false;
  p.try_multi = false;
  p.try_stored_fallback = false;
  p.entropy = 0;
  std::vector<uint8_t> in = values;
  EXPECT_EQ(predictive_encode(SampleType::u8, dims, in.data(), nullptr, 0.0, p), v4);
  // The same range-coder bytes under the other schedule do not decode to the values.
  std::vector<uint8_t> swapped = v4;
  swapped[0] = 1;
  std::vector<uint8_t> out(5, 0);
  const mdt::Status st = predictive_decode(SampleType::u8, dims, swapped, out.data(), nullptr);
  EXPECT_TRUE(!st.is_ok() || out != values);
}
