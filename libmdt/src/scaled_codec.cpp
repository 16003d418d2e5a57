// Scaled sample codec (format-spec/mdt-format.md §7.6, which is normative: where this file and
// the spec disagree, the spec wins).
#include "internal/scaled_codec.hpp"

#include "internal/format.hpp"
#include "internal/grid.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>

namespace mdt::detail {
namespace {

// Whether `v` is exactly T((double(k) * scale) / divisor) for k = round_half_away(v * divisor /
// scale) with |k| < 2^32 (and that value within T's range, as the decoder requires), or -0 (k = 0
// on the negative side); widens [kmin, kmax] to k.
template <class T>
bool fits(T v, const ScaledStep& st, int64_t& kmin, int64_t& kmax) {
  if (v == 0) {  // +0 or -0: k = 0 at every step
    kmin = std::min<int64_t>(kmin, 0);
    kmax = std::max<int64_t>(kmax, 0);
    return true;
  }
  const double x = round_half_away(static_cast<double>(v) * st.divisor / st.scale);
  if (!(std::fabs(x) < 4294967296.0)) return false;
  const int64_t k = static_cast<int64_t>(x);
  const double p = scaled_value(k, st);
  if (!(std::fabs(p) <= static_cast<double>(std::numeric_limits<T>::max()))) return false;
  const T y = static_cast<T>(p);
  if (std::memcmp(&y, &v, sizeof(T)) != 0) return false;  // bit for bit
  kmin = std::min(kmin, k);
  kmax = std::max(kmax, k);
  return true;
}

struct Fit {
  bool ok = false;
  int64_t kmin = INT64_MAX, kmax = INT64_MIN;
  uint64_t gcd = 0;                 // of every |k|; computed only while above 1
  bool negative_zero = false;       // a sample is -0
  bool negative = false, non_negative = false;  // a sample is below 0 or -0; one is +0 or above
  // The range of the stored integers: k itself, or with a -0 in the page, k - 1 on the negative
  // side (§7.6, Signed_Zero).
  int64_t stored_min() const { return negative_zero ? std::min<int64_t>(kmin, 0) - 1 : kmin; }
  int64_t stored_max() const { return negative_zero && !non_negative ? kmax - 1 : kmax; }
};

template <class T>
Fit fit_all(const T* s, uint64_t count, uint64_t stride, const ScaledStep& st, bool want_gcd) {
  Fit f;
  for (uint64_t i = 0; i < count; i += stride) {
    if (!fits(s[i], st, f.kmin, f.kmax)) return f;
    const bool neg = std::signbit(s[i]);
    f.negative |= neg;
    f.non_negative |= !neg;
    f.negative_zero |= neg && s[i] == 0;
    if (want_gcd && f.gcd != 1) {
      const double x = round_half_away(static_cast<double>(s[i]) * st.divisor / st.scale);
      f.gcd = std::gcd(f.gcd, static_cast<uint64_t>(std::fabs(x)));
    }
  }
  f.ok = true;
  return f;
}

// The integer stored for v (§7.6): q = round_half_away(v * divisor / scale), less 1 on the
// negative side (q < 0, or q = -0: the sign of v) with Signed_Zero, clamped to I's range.
template <class I, class T>
I stored_integer(T v, const ScaledStep& st) {
  double q = round_half_away(static_cast<double>(v) * st.divisor / st.scale);
  if (st.signed_zero && std::signbit(q)) q -= 1;
  return quantize_to<I>(q);
}

std::optional<SampleType> inner_type(int64_t kmin, int64_t kmax) {
  if (kmin >= 0) {
    if (kmax <= 255) return SampleType::u8;
    if (kmax <= 65535) return SampleType::u16;
    if (kmax <= 4294967295) return SampleType::u32;
    return std::nullopt;
  }
  if (kmin >= -128 && kmax <= 127) return SampleType::i8;
  if (kmin >= -32768 && kmax <= 32767) return SampleType::i16;
  if (kmin >= -2147483648LL && kmax <= 2147483647) return SampleType::i32;
  return std::nullopt;
}

// The steps tried, coarsest first: 1, then 2^-m (m = 1..16: fixed point up to 16 fraction
// bits; finer binary steps would take in every float of a narrow range, which the float codecs
// already code as well) as scales, and 10^-d (d = 1..9) as divisors 10^d (k / 10^d is what a
// parser makes of decimal text: k * 0.001 is often one ulp off it in binary64), merged by size.
const std::array<ScaledStep, 26>& candidate_steps() {
  static const std::array<ScaledStep, 26> steps = [] {
    std::array<ScaledStep, 26> s{};
    std::size_t n = 0;
    s[n++] = {SampleType::u8, 1.0, 1.0};
    for (int m = 1; m <= 16; ++m) s[n++] = {SampleType::u8, std::ldexp(1.0, -m), 1.0};
    double d = 1;
    for (int e = 1; e <= 9; ++e) s[n++] = {SampleType::u8, 1.0, d *= 10};
    std::sort(s.begin(), s.end(),
              [](const ScaledStep& a, const ScaledStep& b) { return a.scale / a.divisor > b.scale / b.divisor; });
    return s;
  }();
  return steps;
}

template <class T>
std::optional<ScaledStep> find_step(const T* s, uint64_t count) {
  // A step no wider than the float spacing at the page's largest magnitude is no step: every
  // float of the top binade then lies on its lattice (all of [1, 2.72] in f32 are multiples of
  // 10^-7 that way), so such steps are not taken.
  T top = 0;
  for (uint64_t i = 0; i < count; ++i) top = std::max(top, std::fabs(s[i]));
  const double spacing = static_cast<double>(std::nextafter(top, std::numeric_limits<T>::infinity()) - top);
  // A screen on about 2048 samples spread over the page turns most steps down cheaply; the
  // survivor is then checked on every sample.
  const uint64_t stride = std::max<uint64_t>(1, count / 2048);
  for (ScaledStep st : candidate_steps()) {
    if (!(st.scale / st.divisor > spacing)) break;  // the candidates only get finer
    if (!fit_all(s, count, stride, st, false).ok) continue;
    Fit f = fit_all(s, count, 1, st, true);
    if (!f.ok) continue;
    // A common factor of every k makes a coarser step (integers that are all even, hundredths
    // that are all multiples of 5), if it still gives every sample exactly.
    if (f.gcd > 1) {
      ScaledStep coarse = st;
      coarse.scale = static_cast<double>(f.gcd) * st.scale;
      Fit g = fit_all(s, count, 1, coarse, false);
      if (g.ok) {
        if (auto t = inner_type(g.stored_min(), g.stored_max())) {
          coarse.inner = *t;
          coarse.signed_zero = g.negative_zero;
          return coarse;
        }
      }
    }
    if (auto t = inner_type(f.stored_min(), f.stored_max())) {
      st.inner = *t;
      st.signed_zero = f.negative_zero;
      return st;
    }
    return std::nullopt;  // a finer step only makes the k larger
  }
  return std::nullopt;
}

}  // namespace

std::optional<ScaledStep> find_scaled_step(SampleType type, std::span<const uint8_t> raw, uint64_t count) {
  if (count == 0 || raw.size() < count * sample_size(type)) return std::nullopt;
  if (type == SampleType::f32) {
    std::vector<float> v(count);
    std::memcpy(v.data(), raw.data(), count * sizeof(float));
    return find_step(v.data(), count);
  }
  if (type == SampleType::f64) {
    std::vector<double> v(count);
    std::memcpy(v.data(), raw.data(), count * sizeof(double));
    return find_step(v.data(), count);
  }
  return std::nullopt;
}

void write_scaled_head(const ScaledStep& st, uint8_t inner_codec, std::vector<uint8_t>& out) {
  ByteWriter w;
  w.u8(static_cast<uint8_t>(static_cast<uint8_t>(st.inner) | (st.signed_zero ? kScaledSignedZero : 0)));
  w.f64(st.scale);
  w.f64(st.divisor);
  w.u8(inner_codec);
  out.insert(out.end(), w.bytes().begin(), w.bytes().end());
}

std::optional<ScaledHead> read_scaled_head(std::span<const uint8_t> payload) {
  ByteReader r(payload);
  ScaledHead h;
  const uint8_t t = r.u8();
  h.inner_type = t & static_cast<uint8_t>(~kScaledSignedZero);
  h.step.signed_zero = (t & kScaledSignedZero) != 0;
  h.step.scale = r.f64();
  h.step.divisor = r.f64();
  h.inner_codec = r.u8();
  if (!r.ok()) return std::nullopt;
  h.step.inner = static_cast<SampleType>(h.inner_type);
  return h;
}

bool scaled_inner_type_ok(uint8_t code) noexcept {
  return code >= static_cast<uint8_t>(SampleType::u8) && code <= static_cast<uint8_t>(SampleType::i32);
}

void scaled_to_integers(SampleType type, const Volume& grid, const ScaledStep& st, Volume& out,
                        const std::vector<uint8_t>* known_only) {
  const uint64_t n = grid.sample_count();
  auto run = [&]<class T>() {
    const T* g = grid.as<T>();
    dispatch_type(out.type(), [&]<class I>() {
      if constexpr (std::is_integral_v<I>) {
        I* o = out.as<I>();
        const uint8_t* kn = known_only ? known_only->data() : nullptr;
        for (uint64_t i = 0; i < n; ++i) o[i] = !kn || kn[i] ? stored_integer<I>(g[i], st) : I{0};
      }
    });
  };
  if (type == SampleType::f32) run.template operator()<float>();
  else if (type == SampleType::f64) run.template operator()<double>();
}

Status scaled_from_integers(const Volume& ints, const ScaledStep& st, const std::vector<uint8_t>& known, Volume& grid) {
  const uint64_t n = grid.sample_count();
  bool bad = false;
  auto run = [&]<class T>() {
    T* g = grid.as<T>();
    dispatch_type(ints.type(), [&]<class I>() {
      if constexpr (std::is_integral_v<I>) {
        const I* k = ints.as<I>();
        constexpr double top = static_cast<double>(std::numeric_limits<T>::max());
        for (uint64_t i = 0; i < n; ++i) {
          if (known[i]) continue;
          int64_t m = k[i];  // the multiple of the step
          if constexpr (std::is_signed_v<I>) {
            if (st.signed_zero && m < 0) {  // Signed_Zero: -1 is -0, and below it k - 1
              if (m == -1) {
                g[i] = -T{0};
                continue;
              }
              m += 1;
            }
          }
          const double p = scaled_value(m, st);
          if (!(std::fabs(p) <= top)) {
            bad = true;
            return;
          }
          g[i] = static_cast<T>(p);
        }
      }
    });
  };
  if (grid.type() == SampleType::f32) run.template operator()<float>();
  else run.template operator()<double>();
  if (bad) return {Error::corrupt_data, "scaled page: a sample's integer times the step is beyond the float type's range"};
  return Status::ok();
}

}  // namespace mdt::detail
