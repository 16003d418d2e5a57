// Synthetic volumes. Every generator is a pure function of (kind, dims, type, seed, value):
// the PRNG is splitmix64 (no <random> distributions, whose output differs between standard
// libraries) and the maths is plain double arithmetic built with -ffp-contract=off.
//
// Most generators produce a unit value u in [0, 1]. Float volumes store u as is; integer
// volumes store round(u * max) for the type's max (so [0, 1] -> [0, 255] for u8, and
// [0, 32767] for i16: zero stays zero). Exceptions: `constant` stores `value` unscaled,
// `noise` covers the full integer range, and `ramp` in float types stores the unnormalised
// sum (integer types get sum / k scaled as above).
#include "mdt/synth.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <string>

namespace mdt {
namespace {

struct SplitMix64 {
  uint64_t state;
  uint64_t next() noexcept {
    uint64_t z = (state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  // Uniform in [0, 1) with 53 random bits.
  double uniform() noexcept { return static_cast<double>(next() >> 11) * 0x1.0p-53; }
  double uniform(double lo, double hi) noexcept { return lo + (hi - lo) * uniform(); }
};

// Walks every sample in linear order, keeping the k-D coordinate.
template <class F>
void for_each_sample(Volume& v, F&& f) {
  std::array<uint64_t, kMaxDims> c{};
  const int k = v.rank();
  const uint64_t n = v.sample_count();
  for (uint64_t i = 0; i < n; ++i) {
    f(i, c);
    for (int j = 0; j < k; ++j) {
      const auto ju = static_cast<std::size_t>(j);
      if (++c[ju] < v.dim(j)) break;
      c[ju] = 0;
    }
  }
}

void store_unit(Volume& v, uint64_t i, double u) {
  if (is_float(v.type())) {
    v.set(i, u);
  } else {
    v.set(i, std::clamp(u, 0.0, 1.0) * sample_type_max(v.type()));
  }
}

// Sample position on [-1, 1] along an axis of n samples (n = 1: the centre).
double signed_coord(uint64_t c, uint64_t n) {
  if (n <= 1) return 0.0;
  // (2c - (n-1)) / (n-1): the numerator is an exact integer, so mirrored samples get exactly
  // negated coordinates and symmetric fields stay bit-for-bit symmetric.
  const double num = 2.0 * static_cast<double>(c) - static_cast<double>(n - 1);
  return num / static_cast<double>(n - 1);
}

// Cell-centred position on (0, 1).
double unit_coord(uint64_t c, uint64_t n) {
  return (static_cast<double>(c) + 0.5) / static_cast<double>(n);
}

// Marschner & Lobb 1994, eq. 1-2: fM = 6, alpha = 0.25; range [0, 1].
void marschner_lobb(Volume& v) {
  constexpr double kPi = std::numbers::pi;
  constexpr double fM = 6.0, alpha = 0.25;
  for_each_sample(v, [&](uint64_t i, const std::array<uint64_t, kMaxDims>& c) {
    // Axes beyond the third are ignored; missing axes sit at 0.
    const double x = v.rank() > 0 ? signed_coord(c[0], v.dim(0)) : 0.0;
    const double y = v.rank() > 1 ? signed_coord(c[1], v.dim(1)) : 0.0;
    const double z = v.rank() > 2 ? signed_coord(c[2], v.dim(2)) : 0.0;
    const double r = std::sqrt(x * x + y * y);
    const double rho_r = std::cos(2.0 * kPi * fM * std::cos(kPi * r / 2.0));
    const double val = (1.0 - std::sin(kPi * z / 2.0) + alpha * (1.0 + rho_r)) / (2.0 * (1.0 + alpha));
    store_unit(v, i, val);
  });
}

// Escape time of z <- z^2 + c, c = x + iy on [-2, 1] x [-1.5, 1.5], z0 = w on [-0.5, 0.5]
// along the third axis (w = 0 for a 2-D volume). Smooth count n + 1 - log2(log2|z|) with a
// bailout radius of 256, divided by the iteration cap; points that never escape give 1.
void mandelbrot(Volume& v) {
  constexpr int kMaxIter = 64;
  constexpr double kBailout2 = 256.0 * 256.0;
  for_each_sample(v, [&](uint64_t i, const std::array<uint64_t, kMaxDims>& c) {
    const double cx = -2.0 + 3.0 * (signed_coord(c[0], v.dim(0)) + 1.0) / 2.0;
    const double cy = 1.5 * signed_coord(c[1], v.dim(1));
    const double w = v.rank() > 2 ? 0.5 * signed_coord(c[2], v.dim(2)) : 0.0;
    double zr = w, zi = 0.0;
    int n = 0;
    double r2 = zr * zr + zi * zi;
    while (n < kMaxIter && r2 <= kBailout2) {
      const double t = zr * zr - zi * zi + cx;
      zi = 2.0 * zr * zi + cy;
      zr = t;
      r2 = zr * zr + zi * zi;
      ++n;
    }
    double u = 1.0;
    if (r2 > kBailout2) {
      const double smooth = static_cast<double>(n) + 1.0 - std::log2(std::log2(r2) / 2.0);
      u = std::clamp(smooth / kMaxIter, 0.0, 1.0);
    }
    store_unit(v, i, u);
  });
}

struct Blob {
  std::array<double, kMaxDims> p0{}, p1{};
  double sigma = 0.1, amp = 1.0;
};

std::vector<Blob> make_blobs(SplitMix64& rng, int k, int count, double lo, double hi,
                             double smin, double smax, bool moving) {
  std::vector<Blob> blobs(static_cast<std::size_t>(count));
  for (auto& b : blobs) {
    for (int j = 0; j < k; ++j) b.p0[static_cast<std::size_t>(j)] = rng.uniform(lo, hi);
    if (moving)
      for (int j = 0; j < k; ++j) b.p1[static_cast<std::size_t>(j)] = rng.uniform(lo, hi);
    else
      b.p1 = b.p0;
    b.sigma = rng.uniform(smin, smax);
    b.amp = rng.uniform(0.5, 1.0);
  }
  return blobs;
}

double blob_sum(const std::vector<Blob>& blobs, const double* x, int k, double tau) {
  double s = 0.0;
  for (const auto& b : blobs) {
    double d2 = 0.0;
    for (int j = 0; j < k; ++j) {
      const auto ju = static_cast<std::size_t>(j);
      const double c = b.p0[ju] + (b.p1[ju] - b.p0[ju]) * tau;
      const double d = x[j] - c;
      d2 += d * d;
    }
    s += b.amp * std::exp(-d2 / (2.0 * b.sigma * b.sigma));
  }
  return std::min(s, 1.0);
}

// Eight static blobs in (0, 1)^k, cell-centred coordinates; the sum is clamped to 1.
void blobs(Volume& v, uint64_t seed) {
  SplitMix64 rng{seed ^ 0xB10B5ull};
  const int k = v.rank();
  const auto list = make_blobs(rng, k, 8, 0.15, 0.85, 0.05, 0.15, false);
  double x[kMaxDims];
  for_each_sample(v, [&](uint64_t i, const std::array<uint64_t, kMaxDims>& c) {
    for (int j = 0; j < k; ++j) x[j] = unit_coord(c[static_cast<std::size_t>(j)], v.dim(j));
    store_unit(v, i, blob_sum(list, x, k, 0.0));
  });
}

// Six blobs in (x, y, z), each moving on a straight seeded path from t = 0 to t = nt - 1.
void blobs4d(Volume& v, uint64_t seed) {
  SplitMix64 rng{seed ^ 0xB10B54Dull};
  const auto list = make_blobs(rng, 3, 6, 0.2, 0.8, 0.06, 0.12, true);
  const uint64_t nt = v.dim(3);
  double x[3];
  for_each_sample(v, [&](uint64_t i, const std::array<uint64_t, kMaxDims>& c) {
    for (int j = 0; j < 3; ++j) x[j] = unit_coord(c[static_cast<std::size_t>(j)], v.dim(j));
    const double tau = nt <= 1 ? 0.0 : static_cast<double>(c[3]) / static_cast<double>(nt - 1);
    store_unit(v, i, blob_sum(list, x, 3, tau));
  });
}

// 0 outside a body (the sum of eight blobs below 0.3), inside it 1 + the index of the nearest
// of 12 seeded sites: piecewise-constant "organs" with curved outer and planar inner borders.
void labels(Volume& v, uint64_t seed) {
  SplitMix64 rng{seed ^ 0x1ABE15ull};
  const int k = v.rank();
  const auto body = make_blobs(rng, k, 8, 0.3, 0.7, 0.1, 0.2, false);
  constexpr int kSites = 12;
  std::array<std::array<double, kMaxDims>, kSites> site{};
  for (auto& s : site)
    for (int j = 0; j < k; ++j) s[static_cast<std::size_t>(j)] = rng.uniform(0.15, 0.85);
  double x[kMaxDims];
  for_each_sample(v, [&](uint64_t i, const std::array<uint64_t, kMaxDims>& c) {
    for (int j = 0; j < k; ++j) x[j] = unit_coord(c[static_cast<std::size_t>(j)], v.dim(j));
    if (blob_sum(body, x, k, 0.0) < 0.3) {
      v.set(i, 0.0);
      return;
    }
    int best = 0;
    double best_d2 = 0.0;
    for (int s = 0; s < kSites; ++s) {
      double d2 = 0.0;
      for (int j = 0; j < k; ++j) {
        const double d = x[j] - site[static_cast<std::size_t>(s)][static_cast<std::size_t>(j)];
        d2 += d * d;
      }
      if (s == 0 || d2 < best_d2) { best = s; best_d2 = d2; }
    }
    v.set(i, static_cast<double>(1 + best));
  });
}

void noise(Volume& v, uint64_t seed) {
  SplitMix64 rng{seed};
  const uint64_t n = v.sample_count();
  if (is_float(v.type())) {
    for (uint64_t i = 0; i < n; ++i) v.set(i, rng.uniform());
    return;
  }
  // Integers: the top bits of each draw, offset to the type's full range.
  const auto bits = static_cast<int>(8 * sample_size(v.type()));
  const double lo = sample_type_min(v.type());
  for (uint64_t i = 0; i < n; ++i) v.set(i, lo + static_cast<double>(rng.next() >> (64 - bits)));
}

void ramp(Volume& v) {
  const int k = v.rank();
  for_each_sample(v, [&](uint64_t i, const std::array<uint64_t, kMaxDims>& c) {
    double s = 0.0;
    for (int j = 0; j < k; ++j) s += static_cast<double>(c[static_cast<std::size_t>(j)]) / static_cast<double>(v.dim(j));
    if (is_float(v.type())) v.set(i, s);
    else store_unit(v, i, s / k);
  });
}

}  // namespace

std::optional<SynthKind> parse_synth_kind(std::string_view name) noexcept {
  for (auto k : {SynthKind::marschner_lobb, SynthKind::mandelbrot, SynthKind::blobs, SynthKind::constant,
                 SynthKind::noise, SynthKind::ramp, SynthKind::blobs4d, SynthKind::labels})
    if (name == synth_kind_name(k)) return k;
  return std::nullopt;
}

const char* synth_kind_name(SynthKind k) noexcept {
  switch (k) {
    case SynthKind::marschner_lobb: return "marschner-lobb";
    case SynthKind::mandelbrot: return "mandelbrot";
    case SynthKind::blobs: return "blobs";
    case SynthKind::constant: return "constant";
    case SynthKind::noise: return "noise";
    case SynthKind::ramp: return "ramp";
    case SynthKind::blobs4d: return "blobs4d";
    case SynthKind::labels: return "labels";
  }
  return "unknown";
}

bool synth_kind_is_seeded(SynthKind k) noexcept {
  return k == SynthKind::blobs || k == SynthKind::noise || k == SynthKind::blobs4d || k == SynthKind::labels;
}

Result<Volume> synthesize(SynthKind kind, const SynthOptions& opt) {
  const std::size_t k = opt.dims.size();
  if (kind == SynthKind::blobs4d && k != 4)
    return {Error::invalid_argument, "blobs4d needs 4 dimensions (x y z t), got " + std::to_string(k)};
  if (kind == SynthKind::mandelbrot && (k < 2 || k > 3))
    return {Error::invalid_argument, "mandelbrot needs 2 or 3 dimensions, got " + std::to_string(k)};
  auto vol = Volume::create(opt.type, opt.dims);
  if (!vol) return vol.status();
  Volume& v = vol.value();
  switch (kind) {
    case SynthKind::marschner_lobb: marschner_lobb(v); break;
    case SynthKind::mandelbrot: mandelbrot(v); break;
    case SynthKind::blobs: blobs(v, opt.seed); break;
    case SynthKind::constant:
      for (uint64_t i = 0; i < v.sample_count(); ++i) v.set(i, opt.value);
      break;
    case SynthKind::noise: noise(v, opt.seed); break;
    case SynthKind::ramp: ramp(v); break;
    case SynthKind::blobs4d: blobs4d(v, opt.seed); break;
    case SynthKind::labels: labels(v, opt.seed); break;
    default: return {Error::invalid_argument, "unknown synth kind " + std::to_string(static_cast<int>(kind))};
  }
  return vol;
}

}  // namespace mdt
