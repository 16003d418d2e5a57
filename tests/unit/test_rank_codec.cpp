// The rank sample codec (format-spec/mdt-format.md §7.5), white-box: bit-exact round trips of
// f32 and f64 samples including signed zeros, infinities, NaN payloads and subnormals, at the
// three index widths and with both inner codecs; a reference decoder written from the spec
// (zstd called directly, keys inverted by hand) that must agree with the library; hostile
// payloads; and the encoder's choice through the public API.
#include <gtest/gtest.h>
#include <zstd.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "internal/format.hpp"
#include "internal/rank_codec.hpp"
#include "mdt/mdt.hpp"

namespace {

using mdt::SampleType;
using mdt::detail::rank_decode;
using mdt::detail::rank_body;
using mdt::detail::rank_encode;
using mdt::detail::rank_palette;
constexpr uint8_t kZstd = 2, kLzma = 4;

template <class U>
std::vector<uint8_t> bytes_of(const std::vector<U>& bits) {
  std::vector<uint8_t> out(bits.size() * sizeof(U));
  std::memcpy(out.data(), bits.data(), out.size());
  return out;
}

// `distinct` bit patterns of f32, among them the special ones, each repeated, shuffled.
std::vector<uint32_t> f32_samples(std::size_t distinct, std::size_t count, uint32_t seed) {
  std::vector<uint32_t> pool = {0x00000000u, 0x80000000u,  // +0, -0
                                0x7f800000u, 0xff800000u,  // +inf, -inf
                                0x7fc00000u, 0x7fc00001u, 0xffc12345u, 0x7f800001u,  // NaNs: quiet, payload, negative, signalling
                                0x00000001u, 0x807fffffu,  // subnormals
                                0x7f7fffffu, 0xff7fffffu};  // +-FLT_MAX
  std::mt19937 rng(seed);
  while (pool.size() < distinct) {
    for (std::size_t i = pool.size(); i < distinct + 16; ++i) {
      const float f = std::ldexp(static_cast<float>(rng() % 999999 + 1) * 1e-6f, static_cast<int>(rng() % 40) - 20);
      pool.push_back(std::bit_cast<uint32_t>(rng() % 3 == 0 ? -f : f));
    }
    std::sort(pool.begin() + 12, pool.end());  // the specials stay first
    pool.erase(std::unique(pool.begin() + 12, pool.end()), pool.end());
  }
  pool.resize(distinct);
  std::vector<uint32_t> out(count);
  for (std::size_t i = 0; i < count; ++i) out[i] = pool[i < distinct ? i : rng() % distinct];
  std::shuffle(out.begin(), out.end(), rng);
  return out;
}

// The spec's decoder, for Inner = zstd, without the library's helpers.
std::vector<uint8_t> reference_decode_zstd(SampleType t, const std::vector<uint8_t>& payload, uint64_t count) {
  std::size_t pos = 0;
  auto varint = [&](const std::vector<uint8_t>& b, std::size_t& at) {
    uint64_t v = 0;
    for (int shift = 0;; shift += 7) {
      const uint8_t x = b.at(at++);
      v |= static_cast<uint64_t>(x & 0x7f) << shift;
      if (!(x & 0x80)) return v;
    }
  };
  EXPECT_EQ(payload.at(pos++), kZstd);
  const uint64_t p = varint(payload, pos);
  const uint64_t b = varint(payload, pos);
  const uint64_t w = p <= 256 ? 1 : p <= 65536 ? 2 : 4;
  std::vector<uint8_t> body(count * w + b);
  const std::size_t n = ZSTD_decompress(body.data(), body.size(), payload.data() + pos, payload.size() - pos);
  EXPECT_EQ(n, body.size());
  std::size_t at = count * w;
  const bool f64 = t == SampleType::f64;
  const uint64_t top = f64 ? uint64_t{1} << 63 : uint64_t{1} << 31;
  const uint64_t mask = f64 ? ~uint64_t{0} : 0xffffffffull;
  std::vector<uint64_t> bits;
  uint64_t key = 0;
  for (uint64_t i = 0; i < p; ++i) {
    key = i == 0 ? varint(body, at) : key + varint(body, at) + 1;
    bits.push_back((key & top) ? key ^ top : ~key & mask);
  }
  EXPECT_EQ(at, body.size());
  const std::size_t ss = f64 ? 8 : 4;
  std::vector<uint8_t> out(count * ss);
  for (uint64_t i = 0; i < count; ++i) {
    uint64_t idx = 0;
    for (uint64_t j = 0; j < w; ++j) idx |= static_cast<uint64_t>(body[i * w + j]) << (8 * j);
    std::memcpy(out.data() + i * ss, &bits.at(idx), ss);  // little-endian host
  }
  return out;
}

TEST(RankCodec, RoundTripsEveryBitPatternAtEveryIndexWidth) {
  for (std::size_t distinct : {1u, 12u, 256u, 257u, 5000u, 65536u, 65537u}) {
    SCOPED_TRACE(distinct);
    const std::size_t count = std::max<std::size_t>(distinct * 2, 64);
    const auto bits = f32_samples(distinct, count, static_cast<uint32_t>(distinct));
    const auto raw = bytes_of(bits);
    // The encoder's palette stops at 65536 values and at one per 4 samples; the codec itself
    // takes any palette (the spec's decoder accepts it), so build the larger ones here.
    std::vector<uint64_t> pal = rank_palette(SampleType::f32, raw, count);
    if (distinct > 65536 || distinct * 4 > count) {
      EXPECT_TRUE(pal.empty());
      for (uint32_t b : bits) pal.push_back((b & 0x80000000u) ? ~b & 0xffffffffu : b | 0x80000000u);
      std::sort(pal.begin(), pal.end());
      pal.erase(std::unique(pal.begin(), pal.end()), pal.end());
    }
    ASSERT_EQ(pal.size(), distinct);
    for (uint8_t inner : {kZstd, kLzma}) {
      const auto payload = rank_encode(rank_body(SampleType::f32, raw, count, pal), inner, inner == kZstd ? 3 : 6);
      ASSERT_FALSE(payload.empty());
      std::vector<uint8_t> back;
      ASSERT_TRUE(rank_decode(SampleType::f32, payload, count, back).is_ok());
      EXPECT_EQ(back, raw);  // bit-exact: -0, NaN payloads, subnormals
      if (inner == kZstd) EXPECT_EQ(reference_decode_zstd(SampleType::f32, payload, count), raw);
    }
  }
}

TEST(RankCodec, F64KeepsSignedZerosNaNsAndSubnormals) {
  const std::vector<uint64_t> specials = {0x0000000000000000ull, 0x8000000000000000ull, 0x7ff0000000000000ull,
                                          0xfff0000000000000ull, 0x7ff8000000000001ull, 0xfff4000000000000ull,
                                          0x0000000000000001ull, 0x800fffffffffffffull, 0x7fefffffffffffffull,
                                          std::bit_cast<uint64_t>(0.1), std::bit_cast<uint64_t>(-0.3)};
  std::vector<uint64_t> bits;
  for (int r = 0; r < 9; ++r)
    for (uint64_t s : specials) bits.push_back(s);
  std::mt19937 rng(3);
  std::shuffle(bits.begin(), bits.end(), rng);
  const auto raw = bytes_of(bits);
  const auto pal = rank_palette(SampleType::f64, raw, bits.size());
  ASSERT_EQ(pal.size(), specials.size());
  EXPECT_TRUE(std::is_sorted(pal.begin(), pal.end()));
  for (uint8_t inner : {kZstd, kLzma}) {
    const auto payload = rank_encode(rank_body(SampleType::f64, raw, bits.size(), pal), inner, 5);
    std::vector<uint8_t> back;
    ASSERT_TRUE(rank_decode(SampleType::f64, payload, bits.size(), back).is_ok());
    EXPECT_EQ(back, raw);
    if (inner == kZstd) EXPECT_EQ(reference_decode_zstd(SampleType::f64, payload, bits.size()), raw);
  }
  // Keys sort as the values: -inf < -0.3 < -0 < +0 < 0.1 < +inf (NaNs beyond the infinities).
  auto key = [](double d) {
    const uint64_t b = std::bit_cast<uint64_t>(d);
    return (b >> 63) ? ~b : b | (uint64_t{1} << 63);
  };
  const double order[] = {-std::numeric_limits<double>::infinity(), -0.3, -0.0, 0.0, 0.1,
                          std::numeric_limits<double>::infinity()};
  for (std::size_t i = 0; i + 1 < std::size(order); ++i) EXPECT_LT(key(order[i]), key(order[i + 1]));
  const auto it = std::find(pal.begin(), pal.end(), key(-0.0));
  ASSERT_NE(it, pal.end());
  EXPECT_EQ(*(it + 1), key(0.0));
}

TEST(RankCodec, RefusesHostilePayloads) {
  const auto bits = f32_samples(20, 200, 9);
  const auto raw = bytes_of(bits);
  const auto pal = rank_palette(SampleType::f32, raw, bits.size());
  const auto good = rank_encode(rank_body(SampleType::f32, raw, bits.size(), pal), kZstd, 3);
  std::vector<uint8_t> out;
  auto code = [&](const std::vector<uint8_t>& p, uint64_t count = 200, SampleType t = SampleType::f32) {
    return rank_decode(t, p, count, out).code();
  };
  using mdt::Error;
  EXPECT_EQ(code(good), Error::ok);
  EXPECT_EQ(code(good, 200, SampleType::u16), Error::corrupt_data);
  EXPECT_EQ(code(good, 0), Error::corrupt_data);
  EXPECT_EQ(code(good, 19), Error::corrupt_data);  // 20 palette values for 19 samples
  EXPECT_EQ(code({}), Error::truncated);
  EXPECT_EQ(code({kZstd, 20}), Error::truncated);
  auto with_header = [&](uint8_t inner, uint64_t p, uint64_t b) {
    mdt::detail::ByteWriter w;
    w.u8(inner);
    w.varint(p);
    w.varint(b);
    std::vector<uint8_t> v = std::move(w.bytes());
    mdt::detail::ByteReader r(good);  // then the good payload's stream, after its own header
    r.u8();
    r.varint();
    r.varint();
    v.insert(v.end(), good.begin() + static_cast<std::ptrdiff_t>(r.pos()), good.end());
    return v;
  };
  EXPECT_EQ(code(with_header(3, 20, 40)), Error::corrupt_data);   // inner codec 3
  {
    // Palette_Count 20 spelt in two bytes (0x94 0x00): not shortest form, not a truncation.
    std::vector<uint8_t> nm = with_header(kZstd, 20, 40);
    nm.erase(nm.begin() + 1);
    nm.insert(nm.begin() + 1, {0x94, 0x00});
    const mdt::Status st = rank_decode(SampleType::f32, nm, 200, out);
    EXPECT_EQ(st.code(), Error::corrupt_data) << st.to_string();
    EXPECT_NE(st.message().find("shortest form"), std::string::npos) << st.message();
  }
  EXPECT_EQ(code(with_header(kZstd, 0, 0)), Error::corrupt_data);  // empty palette
  EXPECT_EQ(code(with_header(kZstd, 20, 19)), Error::corrupt_data);   // under a byte per value
  EXPECT_EQ(code(with_header(kZstd, 20, 101)), Error::corrupt_data);  // over 5 bytes per f32 key
  // The stream decodes to another size than the header implies.
  mdt::detail::ByteReader r(good);
  r.u8();
  const uint64_t p = r.varint(), b = r.varint();
  EXPECT_EQ(code(with_header(kZstd, p, b + 1)), Error::corrupt_data);
  // Indices at or beyond the palette, and a palette whose keys leave 32 bits.
  std::vector<uint8_t> body(200, 0);
  body[7] = 20;
  mdt::detail::ByteWriter keys;
  for (int i = 0; i < 20; ++i) keys.varint(i == 0 ? 5 : 0);
  body.insert(body.end(), keys.bytes().begin(), keys.bytes().end());
  auto pack = [&](const std::vector<uint8_t>& bd, uint64_t pc, uint64_t pb) {
    mdt::detail::ByteWriter w;
    w.u8(kZstd);
    w.varint(pc);
    w.varint(pb);
    const auto z = mdt::detail::zstd_compress(bd, 3);
    w.raw(z.data(), z.size());
    return std::move(w.bytes());
  };
  EXPECT_EQ(code(pack(body, 20, 20)), Error::corrupt_data);  // index 20 of 20
  body[7] = 19;
  EXPECT_EQ(code(pack(body, 20, 20)), Error::ok);
  std::vector<uint8_t> big(body.begin(), body.begin() + 200);
  mdt::detail::ByteWriter over;
  over.varint(0xfffffff0u);
  for (int i = 1; i < 20; ++i) over.varint(0);  // key 0xfffffff0 + 19 > 2^32 - 1
  big.insert(big.end(), over.bytes().begin(), over.bytes().end());
  EXPECT_EQ(code(pack(big, 20, over.size())), Error::corrupt_data);
  // Every single-byte change and every truncation: an error or a decode, never a crash.
  for (std::size_t i = 0; i < good.size(); ++i) {
    auto bad = good;
    bad[i] ^= static_cast<uint8_t>(1u << (i % 8));
    (void)code(bad);
    EXPECT_NE(code(std::vector<uint8_t>(good.begin(), good.begin() + static_cast<std::ptrdiff_t>(i))), Error::ok);
  }
}

// Through the public API: lossless float pages of few distinct values (a field rounded to
// 10^-3, as floats written from decimal text are) are rank-coded, bit-exact, and smaller than
// LZMA2 of their floats (the plain codec's best before); distinct values everywhere (noise)
// and lossy bounds never use it.
TEST(RankCodec, EncoderUsesItOnLosslessFloatsOfFewValues) {
  mdt::SynthOptions so;
  so.dims = {40, 36, 30};
  so.type = SampleType::f32;
  mdt::Volume v = mdt::synthesize(mdt::SynthKind::marschner_lobb, so).value();
  float* f = v.as<float>();
  // Few distinct values that are no multiples of one step (those go to the scaled codec,
  // test_scaled_codec.cpp): exponentials of thousandths.
  for (uint64_t i = 0; i < v.sample_count(); ++i) f[i] = std::exp(std::round(f[i] * 1000.0f) / 1000.0f);
  auto rank_pages = [](const std::vector<uint8_t>& bytes) {
    uint64_t n = 0;
    for (const auto& ps : mdt::Reader::open_memory(bytes).value().page_stats()) n += ps.codec == mdt::SampleCodec::rank;
    return n;
  };
  auto decoded = [](const std::vector<uint8_t>& bytes) {
    auto d = mdt::Reader::open_memory(bytes).value().decode();
    return std::vector<uint8_t>(d->data(), d->data() + d->byte_size());
  };
  const std::vector<uint8_t> original(v.data(), v.data() + v.byte_size());
  for (mdt::Effort e : {mdt::Effort::fast, mdt::Effort::balanced, mdt::Effort::best}) {
    SCOPED_TRACE(mdt::effort_name(e));
    mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
    o.effort = e;
    auto a = mdt::encode(v, o);
    ASSERT_TRUE(a.is_ok()) << a.status().to_string();
    EXPECT_GT(rank_pages(a->bytes), 0u);
    EXPECT_EQ(decoded(a->bytes), original);
    EXPECT_GT(a->report.pages_by_codec[static_cast<std::size_t>(mdt::SampleCodec::rank)], 0u);
  }
  const auto lz = mdt::detail::lzma_compress(original, 4, 9);
  auto best = mdt::encode(v, mdt::EncodeOptions::lossless());
  EXPECT_LT(best->bytes.size(), lz.size());
  // The plain choice includes it; the predictive choice does not.
  mdt::EncodeOptions plain = mdt::EncodeOptions::lossless();
  plain.codec = mdt::CodecChoice::plain;
  EXPECT_GT(rank_pages(mdt::encode(v, plain)->bytes), 0u);
  mdt::EncodeOptions pred = mdt::EncodeOptions::lossless();
  pred.codec = mdt::CodecChoice::predictive;
  EXPECT_EQ(rank_pages(mdt::encode(v, pred)->bytes), 0u);
  // A bound: its exact samples meet any bound, so a lossy page tries it too (not at fast), and a
  // tight bound no longer makes the file larger than lossless (hydrogen rounded to 2 decimals,
  // f64: 6,140 B lossless, 20,349 B at 0.001 sigma before). Coarser here: exponentials of
  // hundredths.
  for (uint64_t i = 0; i < v.sample_count(); ++i) f[i] = std::exp(std::round(std::log(f[i]) * 100.0f) / 100.0f);
  const auto lossless = mdt::encode(v, mdt::EncodeOptions::lossless()).value().bytes;
  const auto tight = mdt::encode(v, mdt::EncodeOptions::max_error(0.001));
  ASSERT_TRUE(tight.is_ok());
  EXPECT_GT(rank_pages(tight->bytes), 0u);
  EXPECT_LE(tight->bytes.size(), lossless.size() + 64);
  EXPECT_EQ(decoded(tight->bytes), std::vector<uint8_t>(v.data(), v.data() + v.byte_size()));  // stored exactly
  mdt::EncodeOptions fast_lossy = mdt::EncodeOptions::max_error(0.001);
  fast_lossy.effort = mdt::Effort::fast;
  EXPECT_EQ(rank_pages(mdt::encode(v, fast_lossy)->bytes), 0u);
  // Noise: every value distinct, no palette.
  mdt::Volume n = mdt::synthesize(mdt::SynthKind::noise, so).value();
  EXPECT_EQ(rank_pages(mdt::encode(n, mdt::EncodeOptions::lossless())->bytes), 0u);
}

}  // namespace

namespace {

// Spec §7.3 / §10: a zstd frame (codec 2, and the rank codec's inner stream) must declare its
// content size; one without it was accepted and decoded.
TEST(ZstdFrames, WithoutContentSizeAreRefused) {
  const std::vector<uint8_t> data(4000, 42);
  ZSTD_CCtx* cc = ZSTD_createCCtx();
  ASSERT_NE(cc, nullptr);
  ZSTD_CCtx_setParameter(cc, ZSTD_c_contentSizeFlag, 0);
  std::vector<uint8_t> frame(ZSTD_compressBound(data.size()));
  const std::size_t n = ZSTD_compress2(cc, frame.data(), frame.size(), data.data(), data.size());
  ZSTD_freeCCtx(cc);
  ASSERT_FALSE(ZSTD_isError(n));
  frame.resize(n);
  ASSERT_EQ(ZSTD_getFrameContentSize(frame.data(), frame.size()), ZSTD_CONTENTSIZE_UNKNOWN);
  std::vector<uint8_t> out;
  const mdt::Status st = mdt::detail::zstd_decompress(frame, data.size(), out);
  EXPECT_EQ(st.code(), mdt::Error::corrupt_data);
  EXPECT_NE(st.message().find("does not declare its content size"), std::string::npos) << st.message();
  // The library's own frames declare it.
  const auto own = mdt::detail::zstd_compress(data, 3);
  EXPECT_EQ(ZSTD_getFrameContentSize(own.data(), own.size()), data.size());
  ASSERT_TRUE(mdt::detail::zstd_decompress(own, data.size(), out).is_ok());
  EXPECT_EQ(out, data);
}

}  // namespace
