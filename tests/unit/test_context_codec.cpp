// The context sample codec (format-spec/mdt-format.md §7.4), white-box: round trips over every
// integer type, ranks 1-5 and known masks; a reference decoder written from the spec with
// plain coordinates (no strides, no shared walk) that must agree with the library on valid
// and on damaged payloads; the palette limit, the new-value budget, and hostile payloads.
#include <gtest/gtest.h>

#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "internal/context_codec.hpp"
#include "internal/range_coder.hpp"
#include "mdt/synth.hpp"

namespace {

using mdt::SampleType;
using mdt::detail::context_decode;
using mdt::detail::context_encode;

struct Grid {
  SampleType type;
  std::vector<uint64_t> dims;
  std::vector<int64_t> values;  // as integers
  std::vector<uint8_t> known;
  uint64_t unknown = 0;
};

std::size_t size_of(SampleType t) {
  switch (t) {
    case SampleType::u8: case SampleType::i8: return 1;
    case SampleType::u16: case SampleType::i16: return 2;
    default: return 4;
  }
}

// The grid's values in the native layout of its type.
std::vector<uint8_t> native(const Grid& g) {
  const std::size_t ss = size_of(g.type);
  std::vector<uint8_t> out(g.values.size() * ss);
  for (std::size_t i = 0; i < g.values.size(); ++i) {
    const int64_t x = g.values[i];
    switch (g.type) {
      case SampleType::u8: { uint8_t v = static_cast<uint8_t>(x); std::memcpy(&out[i], &v, 1); break; }
      case SampleType::i8: { int8_t v = static_cast<int8_t>(x); std::memcpy(&out[i], &v, 1); break; }
      case SampleType::u16: { uint16_t v = static_cast<uint16_t>(x); std::memcpy(&out[2 * i], &v, 2); break; }
      case SampleType::i16: { int16_t v = static_cast<int16_t>(x); std::memcpy(&out[2 * i], &v, 2); break; }
      case SampleType::u32: { uint32_t v = static_cast<uint32_t>(x); std::memcpy(&out[4 * i], &v, 4); break; }
      default: { int32_t v = static_cast<int32_t>(x); std::memcpy(&out[4 * i], &v, 4); break; }
    }
  }
  return out;
}
int64_t read_native(SampleType t, const uint8_t* p) {
  switch (t) {
    case SampleType::u8: return *p;
    case SampleType::i8: { int8_t v; std::memcpy(&v, p, 1); return v; }
    case SampleType::u16: { uint16_t v; std::memcpy(&v, p, 2); return v; }
    case SampleType::i16: { int16_t v; std::memcpy(&v, p, 2); return v; }
    case SampleType::u32: { uint32_t v; std::memcpy(&v, p, 4); return v; }
    default: { int32_t v; std::memcpy(&v, p, 4); return v; }
  }
}

// ---- reference decoder: format-spec/mdt-format.md §7.4, read literally -----------------------
struct RefResult {
  bool ok = false;
  std::vector<int64_t> values;
  uint64_t news = 0;
};

RefResult reference_decode(const Grid& shape, const std::vector<uint8_t>& payload) {
  RefResult res;
  res.values = shape.values;  // known samples hold their values; the rest is overwritten
  const int k = static_cast<int>(shape.dims.size());
  std::size_t pos = 0;
  auto varint = [&](uint64_t& v) {
    v = 0;
    for (int i = 0; i < 10; ++i) {
      if (pos >= payload.size()) return false;
      const uint8_t b = payload[pos++];
      if (i == 9 && b > 1) return false;
      v |= static_cast<uint64_t>(b & 0x7f) << (7 * i);
      if (!(b & 0x80)) return true;
    }
    return false;
  };
  int64_t tmin = 0, tmax = 0;
  switch (shape.type) {
    case SampleType::u8: tmax = 255; break;
    case SampleType::i8: tmin = -128; tmax = 127; break;
    case SampleType::u16: tmax = 65535; break;
    case SampleType::i16: tmin = -32768; tmax = 32767; break;
    case SampleType::u32: tmax = 4294967295; break;
    default: tmin = -2147483648LL; tmax = 2147483647; break;
  }
  uint64_t P = 0;
  if (!varint(P) || P < 1 || P > 256) return res;
  std::vector<int64_t> pal;
  for (uint64_t i = 0; i < P; ++i) {
    uint64_t u = 0;
    if (!varint(u)) return res;
    // Exact arithmetic in long double is not needed: the checks below keep everything in range.
    if (i == 0) {
      const int64_t x = static_cast<int64_t>(u >> 1) ^ -static_cast<int64_t>(u & 1);
      if (x < tmin || x > tmax) return res;
      pal.push_back(x);
    } else {
      if (u > static_cast<uint64_t>(tmax - pal.back()) || static_cast<int64_t>(u) + 1 > tmax - pal.back()) return res;
      pal.push_back(pal.back() + static_cast<int64_t>(u) + 1);
    }
  }
  mdt::detail::RangeDecoder rc;
  if (!rc.init(std::span<const uint8_t>(payload.data() + pos, payload.size() - pos))) return res;
  std::vector<uint16_t> hit(256 * 8, 32768), ptab(257 * 256, 32768);
  std::vector<int> hit_n(256 * 8, 0), ptab_n(257 * 256, 0);  // updates so far
  // One adaptive bit: the k-th update of a probability uses shift 1 (k = 0), 2 (1..2),
  // 3 (3..5), 4 (6..9), 5 (10 on).
  auto bit = [&](uint16_t& p, int& k) {
    const int shift = k == 0 ? 1 : k <= 2 ? 2 : k <= 5 ? 3 : k <= 9 ? 4 : 5;
    ++k;
    return rc.bit(p, shift);
  };
  int B = 0;
  while ((uint64_t{1} << B) < P) ++B;
  // Coordinates -> index, the plain way.
  auto index = [&](const std::vector<int64_t>& c) {
    uint64_t i = 0, s = 1;
    for (int d = 0; d < k; ++d) { i += static_cast<uint64_t>(c[static_cast<std::size_t>(d)]) * s; s *= shape.dims[static_cast<std::size_t>(d)]; }
    return i;
  };
  std::vector<int64_t> c(static_cast<std::size_t>(k), 0);
  const uint64_t total = shape.values.size();
  for (uint64_t lin = 0; lin < total; ++lin) {
    // c = coordinates of lin (dimension 0 fastest)
    uint64_t r = lin;
    for (int d = 0; d < k; ++d) { c[static_cast<std::size_t>(d)] = static_cast<int64_t>(r % shape.dims[static_cast<std::size_t>(d)]); r /= shape.dims[static_cast<std::size_t>(d)]; }
    if (shape.known[lin]) continue;
    struct Nb { bool exists = false; int64_t v = 0; };
    std::vector<Nb> A(static_cast<std::size_t>(k));
    for (int d = 0; d < k; ++d)
      if (c[static_cast<std::size_t>(d)] >= 1) {
        auto cc = c;
        cc[static_cast<std::size_t>(d)] -= 1;
        A[static_cast<std::size_t>(d)] = {true, res.values[index(cc)]};
      }
    Nb NW, NE;
    if (k >= 2 && c[0] >= 1 && c[1] >= 1) { auto cc = c; cc[0] -= 1; cc[1] -= 1; NW = {true, res.values[index(cc)]}; }
    if (k >= 2 && c[0] + 1 < static_cast<int64_t>(shape.dims[0]) && c[1] >= 1) {
      auto cc = c; cc[0] += 1; cc[1] -= 1; NE = {true, res.values[index(cc)]};
    }
    std::vector<int64_t> cand;
    auto add = [&](const Nb& n) {
      if (!n.exists) return;
      for (int64_t x : cand) if (x == n.v) return;
      cand.push_back(n.v);
    };
    for (const Nb& a : A) add(a);
    add(NW);
    add(NE);
    auto eq = [](const Nb& x, const Nb& y) { return x.exists && y.exists && x.v == y.v ? 1 : 0; };
    const Nb none;
    const Nb& A0 = A[0];
    const Nb& A1 = k >= 2 ? A[1] : none;
    const Nb& A2 = k >= 3 ? A[2] : none;
    const int m = static_cast<int>(cand.size());
    const int ctx = eq(A0, A1) | eq(A1, A2) << 1 | eq(A0, A2) << 2 | eq(NW, A1) << 3 | eq(NE, A1) << 4 | std::min(m, 7) << 5;
    bool done = false;
    for (int j = 0; j < m && !done; ++j)
      if (bit(hit[static_cast<std::size_t>(ctx * 8 + std::min(j, 7))], hit_n[static_cast<std::size_t>(ctx * 8 + std::min(j, 7))])) {
        res.values[lin] = cand[static_cast<std::size_t>(j)];
        done = true;
      }
    if (done) continue;
    ++res.news;
    int w = 256;
    if (A0.exists)
      for (std::size_t q = 0; q < pal.size(); ++q)
        if (pal[q] == A0.v) w = static_cast<int>(q);
    unsigned node = 1;
    for (int b = 0; b < B; ++b) {
      const std::size_t at = static_cast<std::size_t>(w * 256) + node;
      node = 2 * node + static_cast<unsigned>(bit(ptab[at], ptab_n[at]));
    }
    const uint64_t idx = node - (1u << B);
    if (idx >= P) return res;
    for (int64_t x : cand) if (x == pal[idx]) return res;
    res.values[lin] = pal[idx];
    if (rc.bad) return res;
  }
  if (rc.bad || rc.p != rc.end) return res;
  res.ok = true;
  return res;
}

// A label map of the given type and rank, values mapped through `table`, with boxes of known
// samples holding arbitrary values of the type.
Grid make_grid(SampleType t, std::vector<uint64_t> dims, uint64_t seed, const std::vector<int64_t>& table,
               int known_boxes) {
  mdt::SynthOptions so;
  so.dims = dims;
  so.type = SampleType::u8;
  so.seed = seed;
  const auto lab = mdt::synthesize(mdt::SynthKind::labels, so).value();
  Grid g{t, dims, {}, {}, 0};
  const uint64_t n = lab.sample_count();
  g.values.resize(n);
  g.known.assign(n, 0);
  for (uint64_t i = 0; i < n; ++i) g.values[i] = table[static_cast<std::size_t>(lab.get(i)) % table.size()];
  std::mt19937_64 rng(seed);
  const int k = static_cast<int>(dims.size());
  for (int b = 0; b < known_boxes; ++b) {
    std::vector<uint64_t> lo(dims.size()), hi(dims.size());
    for (int d = 0; d < k; ++d) {
      lo[static_cast<std::size_t>(d)] = rng() % dims[static_cast<std::size_t>(d)];
      hi[static_cast<std::size_t>(d)] = std::min<uint64_t>(dims[static_cast<std::size_t>(d)], lo[static_cast<std::size_t>(d)] + 1 + rng() % 5);
    }
    const int64_t kv = table[rng() % table.size()] + (b % 2 ? 1 : 0);  // sometimes not a label
    for (uint64_t i = 0; i < n; ++i) {
      uint64_t r = i;
      bool inside = true;
      for (int d = 0; d < k; ++d) {
        const uint64_t cd = r % dims[static_cast<std::size_t>(d)];
        r /= dims[static_cast<std::size_t>(d)];
        inside = inside && cd >= lo[static_cast<std::size_t>(d)] && cd < hi[static_cast<std::size_t>(d)];
      }
      if (inside) { g.known[i] = 1; g.values[i] = kv; }
    }
  }
  for (uint8_t m : g.known) g.unknown += m == 0;
  // A known value past the type's range (a label + 1) wraps as the native layout stores it.
  const std::vector<uint8_t> bytes = native(g);
  for (uint64_t i = 0; i < n; ++i) g.values[i] = read_native(t, bytes.data() + i * size_of(t));
  return g;
}

std::vector<int64_t> table_for(SampleType t) {
  switch (t) {
    case SampleType::u8: return {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 255};
    case SampleType::i8: return {0, -128, 127, -1, 5, 6, 7, 8, 9, 10, 11, 12, 13};
    case SampleType::u16: return {0, 65535, 1000, 1001, 2, 3, 4, 5, 6, 7, 8, 9, 40000};
    case SampleType::i16: return {-32768, 32767, 0, -7, 7, 100, 101, 102, 103, 104, 105, 106, 107};
    case SampleType::u32: return {0, 4294967295, 70000, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12};
    default: return {-2147483648LL, 2147483647, 0, -1, 1, 2, 3, 4, 5, 6, 7, 8, 9};
  }
}

Grid decode_into(const Grid& g, const std::vector<uint8_t>& payload, mdt::Status& st) {
  Grid out = g;
  for (uint64_t i = 0; i < out.values.size(); ++i)
    if (!out.known[i]) out.values[i] = 0;
  std::vector<uint8_t> bytes = native(out);
  st = context_decode(g.type, g.dims, payload, bytes.data(), g.known.data(), g.unknown);
  for (uint64_t i = 0; i < out.values.size(); ++i) out.values[i] = read_native(g.type, bytes.data() + i * size_of(g.type));
  return out;
}

TEST(ContextCodec, RoundTripsEveryIntegerTypeRankAndMaskAndMatchesTheReference) {
  const SampleType types[] = {SampleType::u8, SampleType::i8, SampleType::u16, SampleType::i16, SampleType::u32,
                              SampleType::i32};
  const std::vector<std::vector<uint64_t>> shapes = {{70}, {19, 13}, {16, 12, 9}, {7, 6, 5, 4}, {4, 3, 4, 3, 3}, {1, 9, 1}};
  int cases = 0;
  for (SampleType t : types)
    for (const auto& dims : shapes)
      for (int boxes : {0, 3}) {
        SCOPED_TRACE(std::string(mdt::sample_type_name(t)) + " rank " + std::to_string(dims.size()) + " boxes " +
                     std::to_string(boxes));
        const Grid g = make_grid(t, dims, 11 + static_cast<uint64_t>(cases), table_for(t), boxes);
        if (g.unknown == 0) continue;
        const std::vector<uint8_t> src = native(g);
        uint64_t news = 0;
        const auto payload = context_encode(t, g.dims, src.data(), g.known.data(), g.unknown, &news);
        ASSERT_FALSE(payload.empty());
        mdt::Status st;
        const Grid back = decode_into(g, payload, st);
        ASSERT_TRUE(st.is_ok()) << st.to_string();
        EXPECT_EQ(back.values, g.values);
        const RefResult ref = reference_decode(g, payload);
        ASSERT_TRUE(ref.ok) << "the reference decoder rejects the library's payload";
        EXPECT_EQ(ref.values, g.values);
        EXPECT_EQ(ref.news, news);
        // The new-value budget: enough gives the same bytes, one short gives up.
        EXPECT_EQ(context_encode(t, g.dims, src.data(), g.known.data(), g.unknown, nullptr, news), payload);
        if (news > 0) EXPECT_TRUE(context_encode(t, g.dims, src.data(), g.known.data(), g.unknown, nullptr, news - 1).empty());
        ++cases;
      }
  EXPECT_GT(cases, 60);
}

// Damaged payloads: the library and the reference decoder agree on every single-bit change
// (both reject it, or both decode the same values), and every truncation is an error.
TEST(ContextCodec, DamagedPayloadsAgreeWithTheReferenceAndTruncationsFail) {
  for (SampleType t : {SampleType::u8, SampleType::i16}) {
    const Grid g = make_grid(t, {14, 11, 8}, 5, table_for(t), 2);
    const std::vector<uint8_t> src = native(g);
    const auto payload = context_encode(t, g.dims, src.data(), g.known.data(), g.unknown);
    ASSERT_FALSE(payload.empty());
    int rejected = 0, accepted = 0;
    for (std::size_t i = 0; i < payload.size(); ++i)
      for (int bit : {0, 3, 7}) {
        auto bad = payload;
        bad[i] = static_cast<uint8_t>(bad[i] ^ (1u << bit));
        mdt::Status st;
        const Grid back = decode_into(g, bad, st);
        const RefResult ref = reference_decode(g, bad);
        ASSERT_EQ(st.is_ok(), ref.ok) << "byte " << i << " bit " << bit << ": " << st.to_string();
        if (st.is_ok()) {
          EXPECT_EQ(back.values, ref.values) << "byte " << i;
          ++accepted;
        } else {
          EXPECT_TRUE(st.code() == mdt::Error::corrupt_data || st.code() == mdt::Error::truncated) << st.to_string();
          ++rejected;
        }
      }
    EXPECT_GT(rejected, 0);
    for (std::size_t n = 0; n < payload.size(); ++n) {
      mdt::Status st;
      decode_into(g, std::vector<uint8_t>(payload.begin(), payload.begin() + static_cast<std::ptrdiff_t>(n)), st);
      ASSERT_FALSE(st.is_ok()) << "a payload cut to " << n << " of " << payload.size() << " bytes decoded";
    }
    auto longer = payload;
    longer.push_back(0);
    mdt::Status st;
    decode_into(g, longer, st);
    EXPECT_EQ(st.code(), mdt::Error::corrupt_data);
    EXPECT_NE(st.message().find("unused"), std::string::npos) << st.to_string();
    (void)accepted;
  }
}

// The budget's early look: with max_new below the sample count, an encode whose first 2048+
// samples hold new values at more than twice the budgeted share gives up even though the
// whole grid would fit; spread evenly at the budgeted share it codes.
TEST(ContextCodec, BudgetGivesUpEarlyOnANoisyStart) {
  const uint64_t n = 64 * 64 * 16;  // 65536 samples, one row of 64 per (y, z)
  std::vector<uint8_t> known(n, 0);
  const uint64_t dims[] = {64, 64, 16};
  std::vector<uint8_t> v(n, 7);
  // Noisy start: the first 4096 samples cycle through 200 values (almost all new values).
  for (uint64_t i = 0; i < 4096; ++i) v[i] = static_cast<uint8_t>((i * 37) % 200);
  uint64_t news = 0;
  ASSERT_FALSE(context_encode(SampleType::u8, dims, v.data(), known.data(), n, &news).empty());
  ASSERT_LT(news, n / 8);
  EXPECT_TRUE(context_encode(SampleType::u8, dims, v.data(), known.data(), n, nullptr, n / 8).empty());
  EXPECT_FALSE(context_encode(SampleType::u8, dims, v.data(), known.data(), n, nullptr, n).empty());  // no budget
  // The same number of noisy samples spread over the grid: 1 in 16 rows noisy.
  std::vector<uint8_t> w(n, 7);
  for (uint64_t r = 0; r < n / 64; r += 16)
    for (uint64_t x = 0; x < 64; ++x) w[r * 64 + x] = static_cast<uint8_t>((r * 64 + x) * 37 % 200);
  uint64_t wnews = 0;
  ASSERT_FALSE(context_encode(SampleType::u8, dims, w.data(), known.data(), n, &wnews).empty());
  ASSERT_LE(wnews, n / 8);
  EXPECT_FALSE(context_encode(SampleType::u8, dims, w.data(), known.data(), n, nullptr, n / 8).empty());
}

TEST(ContextCodec, PaletteLimitFloatsAndHostileHeaders) {
  // 256 distinct values code; 257 do not (the encoder gives up, nothing to decode).
  Grid g{SampleType::u16, {300}, {}, std::vector<uint8_t>(300, 0), 300};
  for (int i = 0; i < 300; ++i) g.values.push_back(i % 256 * 3);
  auto src = native(g);
  EXPECT_FALSE(context_encode(g.type, g.dims, src.data(), g.known.data(), g.unknown).empty());
  g.values[299] = 65000;
  src = native(g);
  EXPECT_TRUE(context_encode(g.type, g.dims, src.data(), g.known.data(), g.unknown).empty());
  // Floats: never encoded; a float page claiming this codec is corrupt.
  std::vector<float> f(8, 1.0f);
  std::vector<uint8_t> kn(8, 0);
  const uint64_t d8[] = {8};
  EXPECT_TRUE(context_encode(SampleType::f32, d8, f.data(), kn.data(), 8).empty());
  const std::vector<uint8_t> some = {1, 0, 0, 0, 0, 0, 0, 0};
  EXPECT_EQ(context_decode(SampleType::f32, d8, some, f.data(), kn.data(), 8).code(), mdt::Error::corrupt_data);

  // Hand-made headers on a 1-D u8 grid of 4 unknown samples.
  std::vector<uint8_t> vals(4, 0), known(4, 0);
  const uint64_t d4[] = {4};
  auto dec = [&](std::vector<uint8_t> p) { return context_decode(SampleType::u8, d4, p, vals.data(), known.data(), 4); };
  const std::vector<uint8_t> rc5 = {0, 0, 0, 0, 0};
  auto with = [&](std::vector<uint8_t> head, const std::vector<uint8_t>& tail) {
    head.insert(head.end(), tail.begin(), tail.end());
    return head;
  };
  EXPECT_EQ(dec(with({0}, rc5)).code(), mdt::Error::corrupt_data);                  // palette of 0
  EXPECT_EQ(dec(with({0x81, 0x02}, rc5)).code(), mdt::Error::corrupt_data);         // palette of 257
  EXPECT_EQ(dec(with({1, 0x80, 0x04}, rc5)).code(), mdt::Error::corrupt_data);      // first value 256
  EXPECT_EQ(dec(with({2, 0xfe, 0x03, 0}, rc5)).code(), mdt::Error::corrupt_data);   // 255, then 256
  EXPECT_EQ(dec(with({1, 0}, {1, 0, 0, 0, 0})).code(), mdt::Error::corrupt_data);   // stream starts with 1
  EXPECT_EQ(dec(with({1, 0}, {0, 0, 0})).code(), mdt::Error::corrupt_data);         // stream under 5 bytes
  EXPECT_EQ(dec({}).code(), mdt::Error::truncated);
  EXPECT_EQ(dec({2, 4}).code(), mdt::Error::truncated);                              // palette cut off
  // No retained sample: nothing may be coded with this codec.
  std::vector<uint8_t> all_known(4, 1);
  EXPECT_EQ(context_decode(SampleType::u8, d4, with({1, 0}, rc5), vals.data(), all_known.data(), 0).code(),
            mdt::Error::corrupt_data);
  // One palette value, four samples: the first is that value with nothing coded; the others
  // are neighbour hits. The only valid payload is the one the encoder writes, and it decodes.
  std::vector<uint8_t> same(4, 9);
  const auto p = context_encode(SampleType::u8, d4, same.data(), known.data(), 4);
  ASSERT_FALSE(p.empty());
  EXPECT_EQ(p[0], 1);
  EXPECT_EQ(p[1], 18);  // zigzag(9)
  ASSERT_TRUE(dec(p).is_ok());
  EXPECT_EQ(vals, same);
}

}  // namespace
