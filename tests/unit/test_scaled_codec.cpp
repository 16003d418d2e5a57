// The scaled sample codec (format-spec/mdt-format.md §7.6): float samples that are whole
// multiples of one step, coded as integers. White-box: the step search on hand-made samples
// (checked against the spec's definition, T(k * step) bit for bit, recomputed here); through
// the public API: bit-exact round trips of every kind of stepped data, in 3-D and 4-D, f32 and
// f64, at lossless and tight bounds, files close to the integer volume's own, the choices that
// keep it out, and hostile payload heads.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <optional>
#include <random>
#include <vector>

#include "internal/scaled_codec.hpp"
#include "mdt/mdt.hpp"

namespace {

using mdt::SampleType;
using mdt::detail::find_scaled_step;

template <class T>
std::optional<mdt::detail::ScaledStep> step_of(const std::vector<T>& v) {
  std::vector<uint8_t> raw(v.size() * sizeof(T));
  std::memcpy(raw.data(), v.data(), raw.size());
  return find_scaled_step(sizeof(T) == 4 ? SampleType::f32 : SampleType::f64, raw, v.size());
}

// The spec's condition, recomputed: every sample is T((k * scale) / divisor), bit for bit, with
// k an integer of the inner type's range (found here in long double).
template <class T>
bool every_sample_is_a_multiple(const std::vector<T>& v, const mdt::detail::ScaledStep& s) {
  double lo = 0, hi = 0;
  switch (s.inner) {
    case SampleType::u8: lo = 0, hi = 255; break;
    case SampleType::i8: lo = -128, hi = 127; break;
    case SampleType::u16: lo = 0, hi = 65535; break;
    case SampleType::i16: lo = -32768, hi = 32767; break;
    case SampleType::u32: lo = 0, hi = 4294967295.0; break;
    case SampleType::i32: lo = -2147483648.0, hi = 2147483647.0; break;
    default: return false;
  }
  for (T x : v) {
    if (x == 0) continue;  // +0 and -0: k = 0 (-0 with signed_zero, checked by the caller)
    const long double kq = std::roundl(static_cast<long double>(x) * s.divisor / s.scale);
    if (kq < lo || kq > hi) return false;
    const double p = static_cast<double>(static_cast<int64_t>(kq)) * s.scale / s.divisor;  // binary64, spec §7.6
    const T y = static_cast<T>(p);
    if (std::memcmp(&x, &y, sizeof(T)) != 0) return false;
  }
  return true;
}

TEST(ScaledCodec, FindsTheCoarsestStepThatGivesEverySample) {
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> small(0, 300), sgn(-100, 100), big(0, 1000000);
  // Whole numbers: step 1 in the narrowest type.
  std::vector<float> ints(5000);
  for (float& x : ints) x = static_cast<float>(small(rng));
  auto s = step_of(ints);
  ASSERT_TRUE(s);
  EXPECT_EQ(s->scale, 1.0);
  EXPECT_EQ(s->divisor, 1.0);
  EXPECT_EQ(s->inner, SampleType::u16);
  EXPECT_TRUE(every_sample_is_a_multiple(ints, *s));
  for (float& x : ints) x = static_cast<float>(small(rng) % 200);
  EXPECT_EQ(step_of(ints)->inner, SampleType::u8);
  for (float& x : ints) x = static_cast<float>(sgn(rng));
  s = step_of(ints);
  ASSERT_TRUE(s);
  EXPECT_EQ(s->inner, SampleType::i8);
  EXPECT_EQ(s->scale, 1.0);
  // A common factor: all multiples of 6 (the gcd of the k).
  for (float& x : ints) x = static_cast<float>(6 * small(rng));
  s = step_of(ints);
  ASSERT_TRUE(s);
  EXPECT_EQ(s->scale, 6.0);
  EXPECT_EQ(s->divisor, 1.0);
  EXPECT_TRUE(every_sample_is_a_multiple(ints, *s));
  // Decimal text: hundredths, f32 as a parser would round them (k / 100 in float).
  std::vector<float> cents(5000);
  for (float& x : cents) x = static_cast<float>(sgn(rng) * 37 + 1) / 100.0f;
  s = step_of(cents);
  ASSERT_TRUE(s);
  EXPECT_EQ(s->scale, 1.0);
  EXPECT_EQ(s->divisor, 100.0);
  EXPECT_EQ(s->inner, SampleType::i16);
  EXPECT_TRUE(every_sample_is_a_multiple(cents, *s));
  // Fixed point, quarters: a binary step.
  for (float& x : cents) x = static_cast<float>(small(rng)) * 0.25f;
  s = step_of(cents);
  ASSERT_TRUE(s);
  EXPECT_EQ(s->scale, 0.25);
  EXPECT_EQ(s->divisor, 1.0);
  // f64 as text parses (k / 10^6, which k * 1e-6 often misses by an ulp), multiples of 10^-6
  // as the hydrogen volume's values are: u32 integers.
  std::vector<double> micro(5000);
  int off_by_an_ulp = 0;
  for (double& x : micro) {
    const int k = big(rng);
    x = static_cast<double>(k) / 1e6;
    off_by_an_ulp += x != static_cast<double>(k) * 1e-6;
  }
  EXPECT_GT(off_by_an_ulp, 0);  // the case the divisor is for
  auto d = step_of(micro);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->scale, 1.0);
  EXPECT_EQ(d->divisor, 1e6);
  EXPECT_EQ(d->inner, SampleType::u32);
  EXPECT_TRUE(every_sample_is_a_multiple(micro, *d));
  // Multiples of 0.05 in f64: tenths fail, hundredths hold, and the k's common factor 5 makes
  // the step 5 / 100.
  for (double& x : micro) x = static_cast<double>(5 * (big(rng) % 3000) - 2000) / 100.0;
  d = step_of(micro);
  ASSERT_TRUE(d);
  EXPECT_EQ(d->scale, 5.0);
  EXPECT_EQ(d->divisor, 100.0);
  EXPECT_EQ(d->inner, SampleType::i16);
  EXPECT_TRUE(every_sample_is_a_multiple(micro, *d));
  EXPECT_FALSE(s->signed_zero);
  // A -0 among them (T(0 * step) is +0): Signed_Zero, whose stored integers go down to -1 (-0),
  // so the k of 0..1800 / 6 need i16 where u16 held them.
  ints[4321] = -0.0f;
  s = step_of(ints);
  ASSERT_TRUE(s);
  EXPECT_EQ(s->scale, 6.0);
  EXPECT_TRUE(s->signed_zero);
  EXPECT_EQ(s->inner, SampleType::i16);
  // Negated whole numbers 0..99 (a scan times -1: its zeros become -0): stored k - 1, -100 .. -1,
  // i8; and a page of -0 alone: stored -1, i8.
  std::vector<float> neg(5000);
  for (float& x : neg) x = -static_cast<float>(small(rng) % 100);
  neg[3] = -0.0f;
  s = step_of(neg);
  ASSERT_TRUE(s);
  EXPECT_TRUE(s->signed_zero);
  EXPECT_EQ(s->inner, SampleType::i8);  // stored -100 .. -1
  std::vector<float> zeros(100, -0.0f);
  s = step_of(zeros);
  ASSERT_TRUE(s);
  EXPECT_TRUE(s->signed_zero);
  EXPECT_EQ(s->inner, SampleType::i8);
  // No step: smooth floats, huge integers.
  std::vector<float> smooth(5000);
  for (std::size_t i = 0; i < smooth.size(); ++i) smooth[i] = static_cast<float>(std::sin(0.01 * static_cast<double>(i)) * 1e-3);
  EXPECT_FALSE(step_of(smooth));
  // Every f32 of [1, 2.72] is T(k / 10^7) for some k (the lattice is finer than the floats'
  // spacing there): no step is taken that is not wider than that spacing.
  std::vector<float> binade(5000);
  std::uniform_real_distribution<float> unit(1.0f, 2.7f);
  for (float& x : binade) x = unit(rng);
  EXPECT_FALSE(step_of(binade));
  for (float& x : binade) x = std::round(x * 1000.0f) / 1000.0f;  // thousandths are a step
  s = step_of(binade);
  ASSERT_TRUE(s);
  EXPECT_EQ(s->divisor, 1000.0);
  std::vector<double> huge(100, 1e12);
  huge[7] = 1e12 + 1;  // whole numbers, but their k exceed 32 bits
  EXPECT_FALSE(step_of(huge));
  // A single stray sample late in a page (past the screen's samples) is found by the full check.
  std::vector<float> late(100000, 3.0f);
  late[99999] = 3.5f;
  s = step_of(late);
  ASSERT_TRUE(s);
  EXPECT_EQ(s->scale, 0.5);
  EXPECT_TRUE(every_sample_is_a_multiple(late, *s));
}

std::vector<uint8_t> bytes_of(const mdt::Volume& v) { return {v.data(), v.data() + v.byte_size()}; }

uint64_t pages_with(const std::vector<uint8_t>& file, mdt::SampleCodec c) {
  uint64_t n = 0;
  for (const auto& ps : mdt::Reader::open_memory(file).value().page_stats()) n += ps.codec == c;
  return n;
}

// A float copy of an integer volume (what a pipeline converting to float32 hands us).
mdt::Volume as_float(const mdt::Volume& src, SampleType t, double scale = 1.0) {
  mdt::Volume out = mdt::Volume::create(t, src.dims()).value();
  for (uint64_t i = 0; i < src.sample_count(); ++i) out.set(i, src.get(i) * scale);
  return out;
}

TEST(ScaledCodec, FloatCopiesOfIntegerVolumesRoundTripExactlyAndCostAboutTheIntegerFile) {
  mdt::SynthOptions so;
  so.dims = {40, 36, 30};
  so.type = SampleType::u8;
  const mdt::Volume blobs = mdt::synthesize(mdt::SynthKind::blobs, so).value();
  so.type = SampleType::i16;
  const mdt::Volume ml = mdt::synthesize(mdt::SynthKind::marschner_lobb, so).value();
  so.type = SampleType::u8;
  so.seed = 3;
  const mdt::Volume labels = mdt::synthesize(mdt::SynthKind::labels, so).value();
  so.dims = {16, 14, 12, 6};
  so.type = SampleType::u16;
  const mdt::Volume series = mdt::synthesize(mdt::SynthKind::blobs4d, so).value();
  for (const mdt::Volume* src : {&blobs, &ml, &labels, &series}) {
    for (SampleType t : {SampleType::f32, SampleType::f64}) {
      SCOPED_TRACE(std::string(mdt::sample_type_name(src->type())) + " as " + mdt::sample_type_name(t));
      const mdt::Volume f = as_float(*src, t);
      const auto int_file = mdt::encode(*src, mdt::EncodeOptions::lossless()).value().bytes;
      for (mdt::Effort e : {mdt::Effort::fast, mdt::Effort::balanced, mdt::Effort::best}) {
        SCOPED_TRACE(mdt::effort_name(e));
        mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
        o.effort = e;
        auto a = mdt::encode(f, o);
        ASSERT_TRUE(a.is_ok()) << a.status().to_string();
        EXPECT_GT(pages_with(a->bytes, mdt::SampleCodec::scaled), 0u);
        EXPECT_GT(a->report.pages_by_codec[static_cast<std::size_t>(mdt::SampleCodec::scaled)], 0u);
        auto d = mdt::Reader::open_memory(a->bytes).value().decode();
        ASSERT_TRUE(d.is_ok()) << d.status().to_string();
        EXPECT_EQ(bytes_of(*d), bytes_of(f));
        EXPECT_TRUE(mdt::check_memory(a->bytes).is_ok());
        // The integers cost what the integer volume's file does (within 3 % and 64 bytes: the
        // trees may prune differently), far less than the float codecs alone.
        if (e == mdt::Effort::balanced)
          EXPECT_LE(static_cast<double>(a->bytes.size()), 1.03 * static_cast<double>(int_file.size()) + 64);
      }
      mdt::EncodeOptions plain = mdt::EncodeOptions::lossless();
      plain.codec = mdt::CodecChoice::plain;  // the general-purpose codecs only
      const auto p = mdt::encode(f, plain).value().bytes;
      EXPECT_EQ(pages_with(p, mdt::SampleCodec::scaled), 0u);
      mdt::EncodeOptions pred = mdt::EncodeOptions::lossless();
      pred.codec = mdt::CodecChoice::predictive;
      EXPECT_EQ(pages_with(mdt::encode(f, pred).value().bytes, mdt::SampleCodec::scaled), 0u);
      EXPECT_LT(mdt::encode(f, mdt::EncodeOptions::lossless()).value().bytes.size(), p.size());
      // A version 1 file has no codec 7.
      mdt::EncodeOptions v1 = mdt::EncodeOptions::lossless();
      v1.format_version = 1;
      const auto old = mdt::encode(f, v1).value().bytes;
      EXPECT_EQ(pages_with(old, mdt::SampleCodec::scaled), 0u);
      EXPECT_EQ(bytes_of(mdt::Reader::open_memory(old).value().decode().value()), bytes_of(f));
    }
  }
}

TEST(ScaledCodec, DecimalDataAtTightBoundsIsStoredExactlyAndLooseBoundsLeaveIt) {
  mdt::SynthOptions so;
  so.dims = {36, 30, 28};
  so.type = SampleType::f32;
  mdt::Volume v = mdt::synthesize(mdt::SynthKind::blobs, so).value();
  // Thousandths, negative ones included, as text with three decimals parses: a small negative
  // rounds to -0 ("-0.000"), which Signed_Zero stores.
  uint64_t negative_zeros = 0;
  for (uint64_t i = 0; i < v.sample_count(); ++i) {
    float& x = v.as<float>()[i];
    x = std::round(x * 1000.0f - 400.0f) / 1000.0f;
    negative_zeros += x == 0 && std::signbit(x);
  }
  ASSERT_GT(negative_zeros, 0u);
  const auto original = bytes_of(v);
  const double sigma = mdt::compute_stats(v).stddev;
  const auto lossless = mdt::encode(v, mdt::EncodeOptions::lossless()).value().bytes;
  EXPECT_GT(pages_with(lossless, mdt::SampleCodec::scaled), 0u);
  EXPECT_EQ(bytes_of(mdt::Reader::open_memory(lossless).value().decode().value()), original);  // -0 too
  uint64_t signed_zero_pages = 0;
  for (const auto& ps : mdt::Reader::open_memory(lossless).value().page_stats()) signed_zero_pages += ps.scaled_signed_zero;
  EXPECT_GT(signed_zero_pages, 0u);
  // A bound below the step (5e-4 absolute, under 0.001): exact integers win, within both norms.
  for (double q : {std::numeric_limits<double>::infinity(), 2.0}) {
    mdt::EncodeOptions o = mdt::EncodeOptions::max_error(0.0005 / sigma);
    o.norm_q = q;
    const auto tight = mdt::encode(v, o).value().bytes;
    EXPECT_GT(pages_with(tight, mdt::SampleCodec::scaled), 0u) << q;
    auto d = mdt::Reader::open_memory(tight).value().decode().value();
    const float* a = d.as<float>();
    const float* b = v.as<float>();
    double worst = 0;
    for (uint64_t i = 0; i < v.sample_count(); ++i) worst = std::max(worst, std::fabs(static_cast<double>(a[i]) - b[i]));
    EXPECT_LE(worst, 0.0005) << q;
    EXPECT_LE(tight.size(), lossless.size() + 64) << q;
  }
  // A bound of several steps: the float quantizer codes it; the scaled codec is not tried.
  const auto loose = mdt::encode(v, mdt::EncodeOptions::max_error(0.01)).value().bytes;
  ASSERT_GT(0.01 * sigma, 0.001);
  EXPECT_EQ(pages_with(loose, mdt::SampleCodec::scaled), 0u);
  EXPECT_LT(loose.size(), lossless.size());
}

// Finds the scaled payload's 18-byte head in a one-page file of whole numbers: Inner_Type (bit 7
// Signed_Zero), Scale 1.0, Divisor 1.0, Inner_Codec.
std::size_t head_of(const std::vector<uint8_t>& file) {
  const double one = 1.0;
  uint8_t pat[16];
  std::memcpy(pat, &one, 8);
  std::memcpy(pat + 8, &one, 8);
  std::size_t found = 0, n = 0;
  for (std::size_t i = 1; i + 17 <= file.size(); ++i)
    if (std::memcmp(file.data() + i, pat, 16) == 0 && (file[i - 1] & 0x7f) >= 1 && (file[i - 1] & 0x7f) <= 6 &&
        file[i + 16] <= 5) {
      found = i - 1;
      ++n;
    }
  return n == 1 ? found : 0;
}

TEST(ScaledCodec, RefusesHostilePayloadHeads) {
  mdt::SynthOptions so;
  so.dims = {12, 10, 8};
  so.type = SampleType::u8;
  const mdt::Volume f = as_float(mdt::synthesize(mdt::SynthKind::blobs, so).value(), SampleType::f32);
  mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
  o.page_height = 4;  // one page
  const auto good = mdt::encode(f, o).value().bytes;
  ASSERT_EQ(pages_with(good, mdt::SampleCodec::scaled), 1u);
  const std::size_t at = head_of(good);
  ASSERT_GT(at, 0u);
  mdt::DecodeLimits lim;
  lim.verify_checksums = false;  // reach the codec with the damage
  auto decode_error = [&](const std::vector<uint8_t>& bad) -> std::string {
    auto r = mdt::Reader::open_memory(bad, lim);
    if (!r) return r.status().to_string();
    auto d = r->decode();
    return d ? std::string("decoded") : d.status().to_string();
  };
  ASSERT_EQ(decode_error(good), "decoded");
  auto with = [&](std::size_t off, std::vector<uint8_t> bytes) {
    auto b = good;
    std::memcpy(b.data() + at + off, bytes.data(), bytes.size());
    return decode_error(b);
  };
  const auto f64 = [](double x) {
    std::vector<uint8_t> b(8);
    std::memcpy(b.data(), &x, 8);
    return b;
  };
  EXPECT_NE(with(0, {0}).find("inner type 0"), std::string::npos);
  EXPECT_NE(with(0, {7}).find("inner type 7"), std::string::npos);  // f32 is no integer type
  EXPECT_NE(with(0, {0x87}).find("inner type 7"), std::string::npos);  // bit 7 is Signed_Zero
  EXPECT_NE(with(0, {0x80}).find("inner type 0"), std::string::npos);
  EXPECT_NE(with(17, {6}).find("inner codec 6"), std::string::npos);  // rank
  EXPECT_NE(with(17, {7}).find("inner codec 7"), std::string::npos);  // itself
  for (double bad : {0.0, -1.0, std::numeric_limits<double>::infinity(), std::nan("")}) {
    EXPECT_NE(with(1, f64(bad)).find("scale is not a positive finite number"), std::string::npos) << bad;
    EXPECT_NE(with(9, f64(bad)).find("divisor is not a positive finite number"), std::string::npos) << bad;
  }
  // A step whose products leave the float range.
  EXPECT_NE(with(1, f64(1e300)).find("beyond the float type's range"), std::string::npos);
  EXPECT_NE(with(9, f64(1e-300)).find("beyond the float type's range"), std::string::npos);
  // Another valid step decodes (to other values): the step is not checked against the data.
  EXPECT_EQ(with(1, f64(0.5)), "decoded");
  EXPECT_EQ(with(9, f64(3.0)), "decoded");
  for (const std::string& e : {with(0, {0}), with(17, {6}), with(1, f64(0.0)), with(1, f64(1e300))})
    EXPECT_NE(e.find("corrupt_data"), std::string::npos) << e;
  // Cut inside the head: the page's stored size shrinks with the block, so cut the whole file.
  auto cut = good;
  cut.resize(at + 9);
  EXPECT_NE(decode_error(cut), "decoded");
}

// Signed_Zero through files, f32 and f64, against values made by hand: negated whole numbers (a
// scan times -1, its zeros -0), the same with +0 and positives among them, and -0 inside
// constant regions that become leaves (known samples, mapped to the stored integers too), at
// every effort: bit for bit, and about the cost of the +0 twin (-0 turned to +0).
TEST(ScaledCodec, NegativeZerosRoundTripBitForBit) {
  mdt::SynthOptions so;
  so.dims = {24, 20, 16};
  so.type = SampleType::u8;
  const mdt::Volume blobs = mdt::synthesize(mdt::SynthKind::blobs, so).value();
  for (SampleType t : {SampleType::f32, SampleType::f64}) {
    for (int variant = 0; variant < 3; ++variant) {
      SCOPED_TRACE(std::string(mdt::sample_type_name(t)) + " variant " + std::to_string(variant));
      mdt::Volume f = as_float(blobs, t, -1.0);  // variant 0: every zero is -0
      uint64_t nz = 0;
      for (uint64_t i = 0; i < f.sample_count(); ++i) {
        if (variant == 1 && i % 7 == 0) f.set(i, -f.get(i) + (i % 3 == 0 ? 0.0 : 2.0));  // +0 and positives
        if (variant == 2 && i % 11 == 0) f.set(i, 0.0);                               // +0 among -0
        nz += f.get(i) == 0 && std::signbit(f.get(i));
      }
      ASSERT_GT(nz, 100u);
      mdt::Volume twin = f;
      for (uint64_t i = 0; i < twin.sample_count(); ++i)
        if (twin.get(i) == 0) twin.set(i, 0.0);
      const auto twin_file = mdt::encode(twin, mdt::EncodeOptions::lossless()).value().bytes;
      for (mdt::Effort e : {mdt::Effort::fast, mdt::Effort::balanced, mdt::Effort::best}) {
        SCOPED_TRACE(mdt::effort_name(e));
        mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
        o.effort = e;
        const auto file = mdt::encode(f, o).value().bytes;
        const auto d = mdt::Reader::open_memory(file).value().decode();
        ASSERT_TRUE(d.is_ok()) << d.status().to_string();
        EXPECT_EQ(bytes_of(*d), bytes_of(f));
        uint64_t sz = 0;
        for (const auto& ps : mdt::Reader::open_memory(file).value().page_stats()) sz += ps.scaled_signed_zero;
        EXPECT_GT(sz, 0u);
        EXPECT_TRUE(mdt::check_memory(file).is_ok());
        if (e == mdt::Effort::balanced)
          EXPECT_LE(static_cast<double>(file.size()), 1.05 * static_cast<double>(twin_file.size()) + 64);
      }
    }
  }
}

}  // namespace
