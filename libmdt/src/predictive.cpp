// Predictive sample codec (format-spec/predictive-codec.md). Section numbers below (§n) refer
// to that document, which is normative: where this file and the spec disagree, the spec wins.
#include "internal/predictive.hpp"

#include "internal/format.hpp"  // round_half_away
#include "internal/payload_bytes.hpp"
#include "internal/range_coder.hpp"

#include <htscodecs/rANS_static4x16.h>
#include <zstd.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <type_traits>

namespace mdt::detail {
namespace {

__extension__ typedef __int128 i128;
#define MDT_PRED_INLINE inline __attribute__((always_inline))

// ---- constants (§2, §6, §7) ----------------------------------------------------------------
constexpr uint8_t kVersion = 1;        // modes 0-2
constexpr uint8_t kVersionStreams = 2;  // mode 3 (and section codec 2)
constexpr uint8_t kVersionMulti = 3;    // the Multi flag (multi-axis order, §5.2), mode 3
constexpr uint8_t kVersionCounted = 4;  // mode 1 with counted adaptation (§7.1), Multi optional
constexpr int kBuckets = 16;                 // activity buckets (§6.3)
constexpr int kBucketBias = 6;               // t in [1, 2) -> bucket 6
constexpr int64_t kQLimit = int64_t{1} << 61;  // |q| below this is codable, else escape
constexpr double kFloatQLimit = 1099511627776.0;  // 2^40: float-path |q| limit
constexpr double kMaxEps = 1e300;
// PredictiveParams::entropy = 3: a mode 3 payload below this many bits per coded sample is also
// coded with the range coder (mode 1), and the smaller kept.
constexpr double kStreamsRetryBits = 1.5;
// ... and a page whose interpolation estimate (mean proxy per voting sample) is below this skips
// the streams and is coded with the range coder only. On the shared volumes and mandelbrot, pages
// below 0.35 came out under 1.5 bits per sample with the streams and smaller with the range coder.
constexpr double kRangeOnlyCost = 0.35;

enum Mode : uint8_t { kModeEmpty = 0, kModePredictive = 1, kModeStored = 2, kModeStreams = 3 };
enum Flag : uint8_t { kFlagCubic = 1, kFlagFloatImage = 2, kFlagCandidates = 4, kFlagMulti = 8 };
constexpr uint8_t kKnownFlags = kFlagCubic | kFlagFloatImage | kFlagCandidates | kFlagMulti;
// PredictiveParams::interpolation value of the multi-axis order (§5.2) with cubic stencils.
constexpr int kInterpMulti = 5;
constexpr int kInterpMultiLinear = 4;  // ... with linear stencils

// ---- small helpers ---------------------------------------------------------------------------
bool type_valid(SampleType t) {
  const auto v = static_cast<uint8_t>(t);
  return v >= 1 && v <= 8;
}
std::size_t type_size(SampleType t) {
  switch (t) {
    case SampleType::u8: case SampleType::i8: return 1;
    case SampleType::u16: case SampleType::i16: return 2;
    case SampleType::u32: case SampleType::i32: case SampleType::f32: return 4;
    case SampleType::f64: return 8;
  }
  return 0;
}
bool type_is_float(SampleType t) { return t == SampleType::f32 || t == SampleType::f64; }
template <class T>
constexpr bool type_is_float_v = std::is_floating_point_v<T>;

void put_u64le(std::vector<uint8_t>& out, uint64_t v) {
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<uint8_t>(v >> (8 * i)));
}

struct Reader {
  const uint8_t* p;
  const uint8_t* end;
  std::size_t size() const { return static_cast<std::size_t>(end - p); }
  bool u8(uint8_t& v) {
    if (p >= end) return false;
    v = *p++;
    return true;
  }
  // LEB128, at most 10 bytes, value must fit 64 bits (§1).
  bool varint(uint64_t& v) { return get_varint(p, end, v); }
};

inline int floor_log2(uint64_t u) { return 63 - __builtin_clzll(u); }

// Activity bucket (§6.3): t = activity / bin width.
MDT_PRED_INLINE int bucket_of(double t) {
  if (!(t > 0)) return 0;
  uint64_t bits;
  std::memcpy(&bits, &t, 8);
  const int e = static_cast<int>((bits >> 52) & 0x7ff) - 1023;
  const int b = e + kBucketBias;
  return b < 1 ? 1 : (b > kBuckets - 1 ? kBuckets - 1 : b);
}

// ---- adaptive binary range coder (§7): internal/range_coder.hpp ----------------------------

// ---- residual model (§7.2) ----------------------------------------------------------------
constexpr int kGroups = 3;         // level 1, level 2, levels >= 3 (and the origin)
constexpr int kEscClass = 61;      // magnitude classes 0..60 are floor(log2 |q|); 61 = escape
constexpr int kUnaryCtx = 24;
constexpr uint8_t kStateEsc = 255;

inline int cls3(uint8_t u) { return u == 0 ? 0 : (u <= 2 ? 1 : 2); }
inline int sgn3(uint8_t u) { return (u == 0 || u == kStateEsc) ? 0 : ((u & 1) ? 2 : 1); }
inline uint8_t state_of(uint64_t u) { return static_cast<uint8_t>(u < 254 ? u : 254); }

// The probabilities of §7.2 in one array (table offsets below), each with its use count for
// the counted adaptation of payload version 4 (§7.1); `shifts` picks the version's schedule.
constexpr int kZeroAt = 0;
constexpr int kClsAt = kZeroAt + kGroups * kBuckets * 9;
constexpr int kSignAt = kClsAt + kGroups * kBuckets * 3 * kUnaryCtx;
constexpr int kMantAt = kSignAt + kGroups * 9;
constexpr int kCandAt = kMantAt + kGroups * kEscClass;
constexpr int kProbs = kCandAt + 3 * kGroups * 9;
struct Model {
  std::array<uint16_t, kProbs> p;
  std::array<uint8_t, kProbs> uses{};
  const uint8_t* shifts;
  explicit Model(bool counted) : shifts(counted ? kCountedShifts.data() : kFixedShifts.data()) { p.fill(32768); }
};
// Context of one coded sample: level group, activity bucket, states of the two causal neighbours.
struct Ctx {
  int g, b;
  uint8_t n1, n2;
};
// ---- geometry and traversal (§5) ------------------------------------------------------------
struct Geom {
  int k = 0;
  std::array<int64_t, kMaxDims> n{}, st{};
  int64_t total = 0;
  int top = 0;
  // Optional, two per x-row (total / n[0] rows): the half-open x range [lo, hi) outside which
  // every sample of the row is known (lo >= hi: all known). Traversals visit only that range:
  // known samples are neither coded nor leave a neighbour state.
  const uint32_t* row_span = nullptr;
};

// Fills spans with the unknown x range of every row of `known` (see Geom::row_span).
void mark_row_spans(const Geom& g, const uint8_t* known, std::vector<uint32_t>& spans) {
  const int64_t n0 = g.n[0];
  const int64_t nr = n0 > 0 ? g.total / n0 : 0;
  spans.resize(static_cast<std::size_t>(2 * nr));
  constexpr uint64_t kAll = 0x0101010101010101ull;  // eight known bytes (the page marks 1)
  for (int64_t r = 0; r < nr; ++r) {
    const uint8_t* p = known + r * n0;
    int64_t lo = 0, hi = n0;
    for (uint64_t w; lo + 8 <= n0 && (std::memcpy(&w, p + lo, 8), w == kAll);) lo += 8;
    while (lo < n0 && p[lo]) ++lo;
    if (lo < n0) {
      for (uint64_t w; hi - 8 >= lo && (std::memcpy(&w, p + hi - 8, 8), w == kAll);) hi -= 8;
      while (hi > lo && p[hi - 1]) --hi;
    } else {
      lo = hi = 0;
    }
    spans[std::size_t(2 * r)] = static_cast<uint32_t>(lo);
    spans[std::size_t(2 * r + 1)] = static_cast<uint32_t>(hi);
  }
}

// Zero bytes of known[0, n), in blocks whose byte-wide counts cannot overflow (vectorises).
uint64_t count_unknown(const uint8_t* known, int64_t n) {
  uint64_t total = 0;
  for (int64_t i0 = 0; i0 < n; i0 += 255) {
    const int64_t i1 = std::min(n, i0 + 255);
    uint8_t c = 0;
    for (int64_t i = i0; i < i1; ++i) c = static_cast<uint8_t>(c + (known[i] == 0));
    total += c;
  }
  return total;
}

bool make_geom(std::span<const uint32_t> dims, Geom& g) {
  if (dims.empty() || dims.size() > static_cast<std::size_t>(kMaxDims)) return false;
  g.k = static_cast<int>(dims.size());
  uint64_t total = 1;
  int64_t maxn = 1;
  for (int d = 0; d < g.k; ++d) {
    g.n[d] = dims[std::size_t(d)];
    g.st[d] = static_cast<int64_t>(total);
    if (g.n[d] != 0 && total > (uint64_t{1} << 48) / static_cast<uint64_t>(g.n[d])) return false;
    total *= static_cast<uint64_t>(g.n[d]);
    maxn = std::max(maxn, g.n[d]);
  }
  g.total = static_cast<int64_t>(total);
  g.top = 0;
  while ((int64_t{1} << g.top) < maxn) ++g.top;
  return true;
}

// Level parameters (§6.1): eps_l = eps / min(alpha^(l-1), beta) computed step by step.
double level_eps(double eps, int alpha_code, int beta_code, int l) {
  const double alpha = 1.0 + alpha_code / 16.0;
  const double beta = 1.0 + beta_code / 16.0;
  double f = 1.0;
  for (int i = 1; i < l; ++i) {
    f = f * alpha;
    if (f > beta) f = beta;
  }
  return eps / f;
}

// x-row index strides, for Geom::row_span.
std::array<int64_t, kMaxDims> row_strides(const Geom& g) {
  std::array<int64_t, kMaxDims> rst{};
  for (int d = 1; d < g.k; ++d) rst[d] = g.n[0] > 0 ? g.st[d] / g.n[0] : 0;
  return rst;
}

// The unknown x range [xlo, xhi) of the row at coordinates c[1..k-1] (the whole row without a
// mask); false when every sample of the row is known.
inline bool row_range(const Geom& g, const std::array<int64_t, kMaxDims>& rst,
                      const std::array<int64_t, kMaxDims>& c, int64_t& xlo, int64_t& xhi) {
  xlo = 0;
  xhi = g.n[0];
  if (!g.row_span) return true;
  int64_t row = 0;
  for (int d = 1; d < g.k; ++d) row += c[d] * rst[d];
  xlo = g.row_span[2 * row];
  xhi = g.row_span[2 * row + 1];
  return xlo < xhi;
}

template <class Op>
void traverse(const Geom& g, Op& op) {
  const std::array<int64_t, kMaxDims> rst = row_strides(g);
  op.level(g.top + 1);
  op.sample_origin();
  for (int l = g.top; l >= 1; --l) {
    const int64_t s = int64_t{1} << (l - 1);
    op.level(l);
    for (int a = g.k - 1; a >= 0; --a) {
      if (g.n[a] <= s) continue;
      std::array<int64_t, kMaxDims> start{}, step{}, c{};
      for (int d = 1; d < g.k; ++d) {
        start[d] = d == a ? s : 0;
        step[d] = d > a ? s : 2 * s;
        c[d] = start[d];
      }
      // Causal neighbours in the same pass (§6.3): N1 two strides back along x, N2 one pass
      // step back along dimension e.
      const int e = g.k == 1 ? -1 : (a == 0 ? 1 : (a + 1 < g.k ? a + 1 : (a > 1 ? 1 : -1)));
      const int64_t step_e = e < 0 ? 0 : (e > a ? s : 2 * s);
      op.pass(2 * s, e < 0 ? 0 : step_e * g.st[e]);
      const int64_t n0 = g.n[0];
      for (;;) {
        if (op.failed()) return;
        int64_t base = 0;
        for (int d = 1; d < g.k; ++d) base += c[d] * g.st[d];
        const int has2 = (e >= 0 && c[e] >= step_e) ? 2 : 0;
        // An op with row() (the estimate) may skip whole rows: it samples, it does not code.
        bool visit = true;
        if constexpr (requires { op.row(); }) visit = op.row();
        // Only the unknown span of the row is visited (known samples leave no state).
        int64_t xlo, xhi;  // samples outside [xlo, xhi) are known
        if (!row_range(g, rst, c, xlo, xhi)) visit = false;
        if (!visit) {
        } else if (a == 0) {
          // x = s, 3s, 5s, ...: the first of them >= xlo.
          const int64_t x0 = xlo <= s ? s : s + (xlo - s + 2 * s - 1) / (2 * s) * (2 * s);
          auto edge = [&](int64_t x) {
            const int cs = (x >= 3 * s ? 1 : 0) | (x + s < n0 ? 2 : 0) | (x + 3 * s < n0 ? 4 : 0);
            op.sample(base + x, s, cs, (x >= 3 * s ? 1 : 0) | has2);
          };
          int64_t x = x0;
          for (; x < xhi && x < 3 * s; x += 2 * s) edge(x);
          // Interior (all four neighbours, both causal ones): constant flags, one loop each.
          const int64_t xe = std::min(xhi, n0 - 3 * s);
          if (has2) for (; x < xe; x += 2 * s) op.sample(base + x, s, 7, 3);
          else for (; x < xe; x += 2 * s) op.sample(base + x, s, 7, 1);
          for (; x < xhi; x += 2 * s) edge(x);
        } else {
          const int64_t xa = c[a], na = g.n[a];
          const int cs = (xa >= 3 * s ? 1 : 0) | (xa + s < na ? 2 : 0) | (xa + 3 * s < na ? 4 : 0);
          const int64_t ss = s * g.st[a];
          int64_t x = (xlo + 2 * s - 1) / (2 * s) * (2 * s);
          if (x == 0 && x < xhi) {
            op.sample(base, ss, cs, has2);
            x = 2 * s;
          }
          if (cs == 7 && has2) for (; x < xhi; x += 2 * s) op.sample(base + x, ss, 7, 3);
          else if (cs == 7) for (; x < xhi; x += 2 * s) op.sample(base + x, ss, 7, 1);
          else for (; x < xhi; x += 2 * s) op.sample(base + x, ss, cs, 1 | has2);
        }
        int d = 1;
        for (; d < g.k; ++d) {
          c[d] += step[d];
          if (c[d] < g.n[d]) break;
          c[d] = start[d];
        }
        if (d >= g.k) break;
      }
    }
  }
}

// Multi-axis order (§5.2, flag Multi): per level, the passes are the non-empty axis sets M in
// order of size, then of bitmask; a pass visits the positions odd (multiples of s) exactly on
// the axes of M, every other coordinate a multiple of 2s, and each is predicted from the
// stencils along every axis of M, all of whose samples lie in earlier passes.
template <class Op>
void traverse_multi(const Geom& g, Op& op) {
  const std::array<int64_t, kMaxDims> rst = row_strides(g);
  op.level(g.top + 1);
  op.sample_origin();
  const unsigned nsets = 1u << g.k;
  for (int l = g.top; l >= 1; --l) {
    const int64_t s = int64_t{1} << (l - 1);
    op.level(l);
    for (int m = 1; m <= g.k; ++m)
      for (unsigned M = 1; M < nsets; ++M) {
        if (std::popcount(M) != m) continue;
        bool empty = false;
        for (int d = 0; d < g.k; ++d) if ((M >> d & 1) && g.n[d] <= s) empty = true;
        if (empty) continue;
        // Axes of M: their strides; cs of the axes >= 1 is fixed per row, axis 0's per sample.
        int na = 0;
        std::array<int, kMaxDims> ax{};
        std::array<int64_t, kMaxDims> ss{};
        std::array<int, kMaxDims> cs{};
        for (int d = 0; d < g.k; ++d)
          if (M >> d & 1) { ax[std::size_t(na)] = d; ss[std::size_t(na)] = s * g.st[d]; ++na; }
        const bool x_odd = M & 1;
        std::array<int64_t, kMaxDims> c{};
        for (int d = 1; d < g.k; ++d) c[d] = (M >> d & 1) ? s : 0;
        const int64_t n0 = g.n[0];
        const int64_t off2 = g.k > 1 ? 2 * s * g.st[1] : 0;
        op.pass(2 * s, off2);
        const int64_t x_start = x_odd ? s : 0;
        for (;;) {
          if (op.failed()) return;
          int64_t base = 0;
          for (int d = 1; d < g.k; ++d) base += c[d] * g.st[d];
          const int has2 = (g.k > 1 && c[1] >= ((M & 2) ? 3 * s : 2 * s)) ? 2 : 0;
          for (int j = x_odd ? 1 : 0; j < na; ++j) {
            const int64_t xa = c[ax[std::size_t(j)]], nd = g.n[ax[std::size_t(j)]];
            cs[std::size_t(j)] = (xa >= 3 * s ? 1 : 0) | (xa + s < nd ? 2 : 0) | (xa + 3 * s < nd ? 4 : 0);
          }
          int64_t xlo, xhi;  // samples outside [xlo, xhi) are known
          if (row_range(g, rst, c, xlo, xhi)) {
            // The first x >= xlo on the lattice x_start + 2s·j.
            int64_t x = xlo <= x_start ? x_start : x_start + (xlo - x_start + 2 * s - 1) / (2 * s) * (2 * s);
            for (; x < xhi; x += 2 * s) {
              if (x_odd) cs[0] = (x >= 3 * s ? 1 : 0) | (x + s < n0 ? 2 : 0) | (x + 3 * s < n0 ? 4 : 0);
              const int nb = (x >= x_start + 2 * s ? 1 : 0) | has2;
              op.sample_multi(base + x, na, ss.data(), cs.data(), nb);
            }
          }
          int d = 1;
          for (; d < g.k; ++d) {
            c[d] += 2 * s;
            if (c[d] < g.n[d]) break;
            c[d] = (M >> d & 1) ? s : 0;
          }
          if (d >= g.k) break;
        }
      }
  }
}

// ---- predictors (§6.2) ------------------------------------------------------------------------
// cs bit 0: i-3s exists, bit 1: i+s exists, bit 2: i+3s exists (implies bit 1). i-s always exists.
// Each predictor also gives the least and greatest existing stencil value (activity = mx - mn).
template <int Interp, class W, class T>
MDT_PRED_INLINE W predict_int(const T* v, int64_t i, int64_t ss, int cs, W& mn, W& mx) {
  const W b = static_cast<W>(v[i - ss]);
  W a = 0, c = 0, d = 0;
  mn = b;
  mx = b;
  if (cs & 1) { a = static_cast<W>(v[i - 3 * ss]); mn = std::min(mn, a); mx = std::max(mx, a); }
  if (cs & 2) { c = static_cast<W>(v[i + ss]); mn = std::min(mn, c); mx = std::max(mx, c); }
  if (cs & 4) { d = static_cast<W>(v[i + 3 * ss]); mn = std::min(mn, d); mx = std::max(mx, d); }
  W num;
  int sh;
  if (!(cs & 2)) return b;
  if constexpr (Interp == 3) {
    switch (cs) {
      case 7: num = 9 * b + 9 * c - a - d; sh = 4; break;
      case 6: num = 3 * b + 6 * c - d; sh = 3; break;
      case 3: num = 6 * b + 3 * c - a; sh = 3; break;
      default: num = b + c; sh = 1; break;
    }
  } else {
    num = b + c;
    sh = 1;
  }
  const W half = W{1} << (sh - 1);
  return num >= 0 ? (num + half) >> sh : -((-num + half) >> sh);
}
template <int Interp, class W, class T>
MDT_PRED_INLINE W predict_int(const T* v, int64_t i, int64_t ss, int cs, W& act) {
  W mn, mx;
  const W P = predict_int<Interp, W>(v, i, ss, cs, mn, mx);
  act = mx - mn;
  return P;
}

template <int Interp, class T>
MDT_PRED_INLINE double predict_float(const T* v, int64_t i, int64_t ss, int cs, double& mn, double& mx) {
  const double b = static_cast<double>(v[i - ss]);
  double a = 0, c = 0, d = 0;
  mn = b;
  mx = b;
  if (cs & 1) { a = static_cast<double>(v[i - 3 * ss]); if (a < mn) mn = a; if (a > mx) mx = a; }
  if (cs & 2) { c = static_cast<double>(v[i + ss]); if (c < mn) mn = c; if (c > mx) mx = c; }
  if (cs & 4) { d = static_cast<double>(v[i + 3 * ss]); if (d < mn) mn = d; if (d > mx) mx = d; }
  double pr;
  if (!(cs & 2)) {
    pr = b;
  } else if constexpr (Interp == 3) {
    switch (cs) {
      case 7: pr = (((9.0 * b - a) + 9.0 * c) - d) * 0.0625; break;
      case 6: pr = ((3.0 * b + 6.0 * c) - d) * 0.125; break;
      case 3: pr = ((6.0 * b - a) + 3.0 * c) * 0.125; break;
      default: pr = (b + c) * 0.5; break;
    }
  } else {
    pr = (b + c) * 0.5;
  }
  return std::isfinite(pr) ? pr : 0.0;
}
template <int Interp, class T>
MDT_PRED_INLINE double predict_float(const T* v, int64_t i, int64_t ss, int cs, double& act) {
  double mn, mx;
  const double pr = predict_float<Interp>(v, i, ss, cs, mn, mx);
  act = mx - mn;
  return pr;
}

// Multi-axis combination (§6.2): the per-axis predictions P_j of the axes whose C exists are
// averaged with weights 1 / (|C_j - B_j| + hw) in binary64, in axis order; with one such axis
// it is that axis's prediction, with none the first axis's. `act` spans every stencil value.
template <int Interp, class W, class T>
MDT_PRED_INLINE W predict_multi_int(const T* v, int64_t i, int na, const int64_t* ss, const int* cs, W& act,
                                    W tmin, W tmax, double hw) {
  W mn = 0, mx = 0, lo = 0, hi = 0, first = 0, only = 0;
  double num = 0, den = 0;
  int two = 0;
  for (int j = 0; j < na; ++j) {
    W amn, amx;
    W P = predict_int<Interp, W>(v, i, ss[j], cs[j], amn, amx);
    P = P < tmin ? tmin : (P > tmax ? tmax : P);
    if (j == 0) { mn = amn; mx = amx; first = P; }
    else { mn = std::min(mn, amn); mx = std::max(mx, amx); }
    if (cs[j] & 2) {
      const W b = static_cast<W>(v[i - ss[j]]), c = static_cast<W>(v[i + ss[j]]);
      const W gd = c > b ? c - b : b - c;
      const double wgt = 1.0 / (static_cast<double>(gd) + hw);
      num += wgt * static_cast<double>(P);
      den += wgt;
      if (two == 0) { lo = hi = only = P; }
      else { lo = std::min(lo, P); hi = std::max(hi, P); }
      ++two;
    }
  }
  act = mx - mn;
  if (two == 0) return first;
  if (two == 1) return only;
  const double q = num / den;
  if (!(q > static_cast<double>(lo))) return lo;
  if (!(q < static_cast<double>(hi))) return hi;
  const double r = round_half_away(q);
  W P = static_cast<W>(r);
  return P < lo ? lo : (P > hi ? hi : P);
}

template <int Interp, class T>
MDT_PRED_INLINE double predict_multi_float(const T* v, int64_t i, int na, const int64_t* ss, const int* cs,
                                           double& act, double hw) {
  double mn = 0, mx = 0, first = 0, only = 0, num = 0, den = 0;
  int two = 0;
  for (int j = 0; j < na; ++j) {
    double amn, amx;
    const double P = predict_float<Interp>(v, i, ss[j], cs[j], amn, amx);
    if (j == 0) { mn = amn; mx = amx; first = P; }
    else { if (amn < mn) mn = amn; if (amx > mx) mx = amx; }
    if (cs[j] & 2) {
      const double b = static_cast<double>(v[i - ss[j]]);
      const double wgt = 1.0 / (std::fabs(static_cast<double>(v[i + ss[j]]) - b) + hw);
      num += wgt * P;
      den += wgt;
      if (two == 0) only = P;
      ++two;
    }
  }
  act = mx - mn;
  if (two == 0) return first;
  if (two == 1) return only;
  const double q = num / den;
  return std::isfinite(q) ? q : only;
}

// ---- per-sample coding operators ---------------------------------------------------------------
// Table indices of §7.2 (offsets into Model::p).
MDT_PRED_INLINE int zero_index(const Ctx& c) { return kZeroAt + ((c.g * kBuckets + c.b) * 3 + cls3(c.n1)) * 3 + cls3(c.n2); }
MDT_PRED_INLINE int class_base(const Ctx& c) {
  return kClsAt + ((c.g * kBuckets + c.b) * 3 + std::max(cls3(c.n1), cls3(c.n2))) * kUnaryCtx;
}
MDT_PRED_INLINE int sign_index(const Ctx& c) { return kSignAt + c.g * 9 + sgn3(c.n1) * 3 + sgn3(c.n2); }
MDT_PRED_INLINE int cand_index(const Ctx& c, int kind) {
  return kCandAt + ((kind * kGroups + c.g) * 3 + cls3(c.n1)) * 3 + cls3(c.n2);
}

struct EncodeSink {
  static constexpr bool kUsesState = true;
  RangeEncoder rc;
  Model m;
  std::vector<uint8_t> esc;
  explicit EncodeSink(bool counted) : m(counted) {}
  MDT_PRED_INLINE void put_bit(int i, int b) { bit_counted(rc, m.p[std::size_t(i)], m.uses[std::size_t(i)], b, m.shifts); }
  // Codes q (|q| < 2^61), or an escape when esc_value != nullptr. Returns the neighbour state.
  // With nonzero_known the zero flag was already coded (candidate mode, §7.4).
  MDT_PRED_INLINE uint8_t put(const Ctx& c, int64_t q, const void* esc_value, std::size_t esc_size,
                     bool nonzero_known = false) {
    if (!nonzero_known) {
      const int zc = zero_index(c);
      if (q == 0 && !esc_value) {
        put_bit(zc, 0);
        return 0;
      }
      put_bit(zc, 1);
    }
    const uint64_t mag = static_cast<uint64_t>(q < 0 ? -q : q);
    const int j = esc_value ? kEscClass : floor_log2(mag);
    const int cb = class_base(c);
    for (int t = 0; t < j; ++t) put_bit(cb + std::min(t, kUnaryCtx - 1), 1);
    if (j < kEscClass) put_bit(cb + std::min(j, kUnaryCtx - 1), 0);
    if (esc_value) {
      const auto* b = static_cast<const uint8_t*>(esc_value);
      esc.insert(esc.end(), b, b + esc_size);
      return kStateEsc;
    }
    put_bit(sign_index(c), q < 0 ? 1 : 0);
    if (j >= 1) {
      put_bit(kMantAt + c.g * kEscClass + j, static_cast<int>((mag >> (j - 1)) & 1));
      if (j >= 2) rc.direct(mag, j - 1);
    }
    return state_of(zigzag(q));
  }
  MDT_PRED_INLINE void zero_flag(const Ctx& c, int bit) { put_bit(zero_index(c), bit); }
  MDT_PRED_INLINE void cand_flag(const Ctx& c, int kind, int bit) { put_bit(cand_index(c, kind), bit); }
};

// Escaped values and the first error, shared by both decoders.
struct EscapeReader {
  const uint8_t* esc = nullptr;
  const uint8_t* esc_end = nullptr;
  bool bad = false;
  std::string why;
  void set_escapes(std::span<const uint8_t> e) {
    esc = e.data();
    esc_end = e.data() + e.size();
  }
  template <class T>
  T get_escape() {
    T value{};
    if (static_cast<std::size_t>(esc_end - esc) < sizeof(T)) {
      fail("predictive: escape stream ends early");
      return value;
    }
    std::memcpy(&value, esc, sizeof(T));
    esc += sizeof(T);
    return value;
  }
  void fail(const char* msg) {
    if (!bad) why = msg;
    bad = true;
  }
};

struct DecodeSource : EscapeReader {
  static constexpr bool kUsesState = true;
  RangeDecoder rc;
  Model m;
  explicit DecodeSource(bool counted) : m(counted) {}
  MDT_PRED_INLINE int get_bit(int i) { return bit_counted(rc, m.p[std::size_t(i)], m.uses[std::size_t(i)], m.shifts); }
  // Returns false for an escape (value must be read with get_escape).
  MDT_PRED_INLINE bool get(const Ctx& c, int64_t& q, bool nonzero_known = false) {
    if (!nonzero_known && get_bit(zero_index(c)) == 0) {
      q = 0;
      return true;
    }
    const int cb = class_base(c);
    int j = 0;
    while (j < kEscClass && get_bit(cb + std::min(j, kUnaryCtx - 1))) ++j;
    if (j == kEscClass) return false;
    const int neg = get_bit(sign_index(c));
    uint64_t mag = 1;
    if (j >= 1) {
      mag = 2 | static_cast<uint64_t>(get_bit(kMantAt + c.g * kEscClass + j));
      if (j >= 2) mag = (mag << (j - 1)) | rc.direct(j - 1);
    }
    q = neg ? -static_cast<int64_t>(mag) : static_cast<int64_t>(mag);
    return true;
  }
  MDT_PRED_INLINE int zero_flag(const Ctx& c) { return get_bit(zero_index(c)); }
  MDT_PRED_INLINE int cand_flag(const Ctx& c, int kind) { return get_bit(cand_index(c, kind)); }
  bool failed() const { return bad || rc.bad; }
};

// ---- static symbol streams (§7.5, mode 3) ---------------------------------------------------
// Each code becomes one byte symbol in the stream of its context (level group x activity
// bucket); the streams are then compressed independently (rANS-Nx16, zstd or stored), so the
// decoder's per-sample work is a table-free byte read instead of ~4 adaptive binary decisions.
constexpr int kStreams = kGroups * kBuckets;  // 48
constexpr uint64_t kDirectSyms = 192;         // symbols 0..191: zigzag(q) itself
constexpr int kClassBase = 185;               // symbol 185 + J (J = 7..61): 2^J <= zigzag(q) < 2^(J+1)
constexpr uint8_t kSymEscape = 255;

struct StreamSink {
  static constexpr bool kUsesState = false;
  std::array<std::vector<uint8_t>, kStreams> sym;  // written by push(), cut to fill[] by finish()
  std::array<std::size_t, kStreams> fill{};      // symbols in each stream
  // One symbol to stream s: an inline store (vector::push_back was an out-of-line call per
  // sample), growing the stream by doubling.
  MDT_PRED_INLINE void push(std::size_t s, uint8_t y) {
    std::vector<uint8_t>& v = sym[s];
    if (fill[s] == v.size()) [[unlikely]] v.resize(std::max<std::size_t>(256, 2 * v.size()));
    v[fill[s]++] = y;
  }
  std::vector<uint8_t> esc, extra;
  uint64_t acc = 0;
  int nacc = 0;
  void put_bits(uint64_t v, int nb) {  // LSB-first bit packing
    while (nb > 0) {
      const int take = std::min(nb, 56 - nacc);
      acc |= (v & ((uint64_t{1} << take) - 1)) << nacc;
      nacc += take;
      v >>= take;
      nb -= take;
      while (nacc >= 8) {
        extra.push_back(static_cast<uint8_t>(acc));
        acc >>= 8;
        nacc -= 8;
      }
    }
  }
  void finish() {
    if (nacc > 0) extra.push_back(static_cast<uint8_t>(acc));
    acc = 0;
    nacc = 0;
    for (int k = 0; k < kStreams; ++k) sym[std::size_t(k)].resize(fill[std::size_t(k)]);
  }
  MDT_PRED_INLINE uint8_t put(const Ctx& c, int64_t q, const void* esc_value, std::size_t esc_size,
                              bool = false) {
    const auto s = static_cast<std::size_t>(c.g * kBuckets + c.b);
    if (esc_value) {
      push(s, kSymEscape);
      const auto* b = static_cast<const uint8_t*>(esc_value);
      esc.insert(esc.end(), b, b + esc_size);
      return kStateEsc;
    }
    const uint64_t u = zigzag(q);
    if (u < kDirectSyms) {
      push(s, static_cast<uint8_t>(u));
    } else {
      const int j = floor_log2(u);
      push(s, static_cast<uint8_t>(kClassBase + j));
      put_bits(u, j);
    }
    return state_of(u);
  }
  // Candidate mode is never used with symbol streams.
  void zero_flag(const Ctx&, int) {}
  void cand_flag(const Ctx&, int, int) {}
};

struct StreamSource : EscapeReader {
  static constexpr bool kUsesState = false;
  std::array<const uint8_t*, kStreams> cur{}, end{};
  const uint8_t* xp = nullptr;
  const uint8_t* xend = nullptr;
  uint64_t acc = 0;
  int nacc = 0;
  MDT_PRED_INLINE uint64_t get_bits(int nb) {
    uint64_t v = 0;
    int have = 0;
    while (have < nb) {
      if (nacc == 0) {
        if (xp == xend) {
          fail("predictive: extra-bits stream ends early");
          return 0;
        }
        acc = *xp++;
        nacc = 8;
      }
      const int take = std::min(nb - have, nacc);
      v |= (acc & ((uint64_t{1} << take) - 1)) << have;
      acc >>= take;
      nacc -= take;
      have += take;
    }
    return v;
  }
  MDT_PRED_INLINE bool get(const Ctx& c, int64_t& q, bool = false) {
    const int s = c.g * kBuckets + c.b;
    q = 0;
    if (cur[std::size_t(s)] == end[std::size_t(s)]) {
      fail("predictive: a symbol stream ends before its last sample");
      return true;
    }
    const uint8_t y = *cur[std::size_t(s)]++;
    if (y < kDirectSyms) {
      q = unzigzag(y);
      return true;
    }
    if (y == kSymEscape) return false;
    const int j = y - kClassBase;
    if (j < 7 || j > 61) {
      fail("predictive: invalid symbol in a symbol stream");
      return true;
    }
    q = unzigzag((uint64_t{1} << j) | get_bits(j));
    return true;
  }
  int zero_flag(const Ctx&) {
    fail("predictive: candidate mode in a symbol-stream payload");
    return 0;
  }
  int cand_flag(const Ctx&, int) { return 0; }
  bool failed() const { return bad; }
};

template <class T> struct IntTraits {
  using W = int64_t;
};
template <> struct IntTraits<uint64_t> {
  using W = i128;
};

// State shared by both paths: level group, neighbour offsets and the per-sample state array.
struct CtxState {
  uint8_t* state = nullptr;  // one byte per sample, 0 until the sample is coded
  int64_t off1 = 0, off2 = 0;
  int group = 0;
  bool candidates = false;  // candidate mode (flag bit 2), integer path only
  void pass(int64_t o1, int64_t o2) {
    off1 = o1;
    off2 = o2;
  }
  MDT_PRED_INLINE Ctx ctx(int64_t i, int b, int nb) const {
    return Ctx{group, b, (nb & 1) ? state[i - off1] : uint8_t{0}, (nb & 2) ? state[i - off2] : uint8_t{0}};
  }
};
inline int group_of(int l) { return l >= 3 ? 2 : l - 1; }

// Integer path (§6.4): also used for the order-preserving images of lossless floats.
template <class T, int Interp, bool HasKnown, bool Encode, class IO>
struct IntOp : CtxState {
  // Mode 3 (symbol streams) has no neighbour contexts: no state is read or written.
  MDT_PRED_INLINE void set_state(int64_t i, uint8_t u) {
    if constexpr (IO::kUsesState) state[i] = u;
  }
  MDT_PRED_INLINE Ctx mk_ctx(int64_t i, int b, int nb) const {
    if constexpr (IO::kUsesState) return ctx(i, b, nb);
    else return Ctx{group, b, 0, 0};
  }
  using W = typename IntTraits<T>::W;
  T* v;
  const uint8_t* known;
  W tmin, tmax;
  double eps;
  int alpha_code, beta_code;
  IO* io;
  // level state
  W h = 0, w = 1, qmax = 0;
  double inv_w = 1.0;
  // 8-bit samples: the activity bucket (§6.3) of every possible act, per level. A table load
  // instead of a conversion to double per sample (decode 0.90x the time on embryo 0.1 sigma).
  std::array<uint8_t, 256> act_bucket{};

  IntOp(T* v_, const uint8_t* k_, uint8_t* st_, W lo, W hi, double e_, int ac, int bc, IO* io_)
      : v(v_), known(k_), tmin(lo), tmax(hi), eps(e_), alpha_code(ac), beta_code(bc), io(io_) {
    state = st_;
  }
  void level(int l) {
    const double el = level_eps(eps, alpha_code, beta_code, l);
    const double range = static_cast<double>(tmax - tmin);
    const double hd = std::floor(std::min(el, range));
    h = hd >= 1 ? static_cast<W>(hd) : 0;
    w = 2 * h + 1;
    inv_w = 1.0 / static_cast<double>(w);
    qmax = (tmax - tmin + h) / w + 1;
    group = group_of(l);
    if constexpr (sizeof(T) == 1)
      for (std::size_t a = 1; a < act_bucket.size(); ++a)
        act_bucket[a] = static_cast<uint8_t>(bucket_of(static_cast<double>(a) * inv_w));
  }
  bool failed() const {
    if constexpr (Encode) return false; else return io->failed();
  }
  MDT_PRED_INLINE void code(int64_t i, W P, const Ctx& c) {
    if constexpr (Encode) {
      const W x = static_cast<W>(v[i]);
      const W r = x - P;
      W q;
      if (w == 1) q = r;
      else q = r >= 0 ? (r + h) / w : -((-r + h) / w);
      if (q >= kQLimit || q <= -kQLimit) {
        set_state(i, io->put(c, 0, &v[i], sizeof(T)));
        return;
      }
      W rec = P + q * w;
      rec = rec < tmin ? tmin : (rec > tmax ? tmax : rec);
      v[i] = static_cast<T>(rec);
      set_state(i, io->put(c, static_cast<int64_t>(q), nullptr, 0));
    } else {
      int64_t q64;
      if (!io->get(c, q64)) {
        v[i] = io->template get_escape<T>();
        set_state(i, kStateEsc);
        return;
      }
      const W q = static_cast<W>(q64);
      if (q > qmax || q < -qmax) {
        io->fail("predictive: quantization code out of range for the sample type");
        return;
      }
      W rec = P + q * w;
      rec = rec < tmin ? tmin : (rec > tmax ? tmax : rec);
      v[i] = static_cast<T>(rec);
      set_state(i, state_of(zigzag(q64)));
    }
  }
  void sample_origin() {
    if constexpr (HasKnown) if (known[0]) return;
    const W P = W{0} < tmin ? tmin : (W{0} > tmax ? tmax : W{0});
    code(0, P, Ctx{group, kBuckets - 1, 0, 0});
  }
  // Candidate mode (§7.4): after "not the prediction", test the N2 neighbour, then i-s, then i+s.
  MDT_PRED_INLINE void code_candidates(int64_t i, W P, const Ctx& c, int64_t ss, int cs, int nb) {
    W cand[3]{};  // (zeroed only to quiet -Wmaybe-uninitialized at -O1: just the first nc are read)
    int kinds[3];
    int nc = 0;
    auto add = [&](W x, int kind) {
      if (x == P) return;
      for (int k = 0; k < nc; ++k) if (cand[k] == x) return;
      cand[nc] = x;
      kinds[nc++] = kind;
    };
    if (nb & 2) add(static_cast<W>(v[i - off2]), 0);
    add(static_cast<W>(v[i - ss]), 1);
    if (cs & 2) add(static_cast<W>(v[i + ss]), 2);
    if constexpr (Encode) {
      const W x = static_cast<W>(v[i]);
      if (x == P) {
        io->zero_flag(c, 0);
        set_state(i, 0);
        return;
      }
      io->zero_flag(c, 1);
      for (int k = 0; k < nc; ++k) {
        const int hit = x == cand[k] ? 1 : 0;
        io->cand_flag(c, kinds[k], hit);
        if (hit) {
          set_state(i, state_of(zigzag(static_cast<int64_t>(x - P))));
          return;
        }
      }
      set_state(i, io->put(c, static_cast<int64_t>(x - P), nullptr, 0, true));
    } else {
      if (io->zero_flag(c) == 0) {
        v[i] = static_cast<T>(P);
        set_state(i, 0);
        return;
      }
      for (int k = 0; k < nc; ++k) {
        if (io->cand_flag(c, kinds[k])) {
          v[i] = static_cast<T>(cand[k]);
          set_state(i, state_of(zigzag(static_cast<int64_t>(cand[k] - P))));
          return;
        }
      }
      int64_t q64;
      if (!io->get(c, q64, true)) {
        io->fail("predictive: escape in a candidate-mode payload");
        return;
      }
      const W rec = P + static_cast<W>(q64);
      if (rec < tmin || rec > tmax) {
        io->fail("predictive: decoded sample outside the type range");
        return;
      }
      v[i] = static_cast<T>(rec);
      set_state(i, state_of(zigzag(q64)));
    }
  }
  MDT_PRED_INLINE int bucket(W act) const {
    // 8-bit samples: the level's table. Otherwise, bin width 1 (exact coding) with act < 2^32:
    // t = act exactly, so the bucket is floor(log2 act) + bias without the double conversion.
    constexpr bool kExactAct = sizeof(T) <= 4;
    int b = 0;
    if constexpr (sizeof(T) == 1)
      b = act_bucket[static_cast<std::size_t>(act)];
    else if (act != 0)
      b = kExactAct && w == 1 ? std::min(floor_log2(static_cast<uint64_t>(act)) + kBucketBias, kBuckets - 1)
                              : bucket_of(static_cast<double>(act) * inv_w);
    return b;
  }
  MDT_PRED_INLINE void sample(int64_t i, int64_t ss, int cs, int nb) {
    if constexpr (HasKnown) if (known[i]) return;
    W act;
    W P = predict_int<Interp, W>(v, i, ss, cs, act);
    P = P < tmin ? tmin : (P > tmax ? tmax : P);
    const int b = bucket(act);
    if (candidates) code_candidates(i, P, mk_ctx(i, b, nb), ss, cs, nb);
    else code(i, P, mk_ctx(i, b, nb));
  }
  // Multi-axis order (§5.2): candidates, when on, come from the first axis of the set.
  MDT_PRED_INLINE void sample_multi(int64_t i, int na, const int64_t* ss, const int* cs, int nb) {
    if (na == 1) return sample(i, ss[0], cs[0], nb);
    if constexpr (HasKnown) if (known[i]) return;
    W act;
    const W P = predict_multi_int<Interp, W>(v, i, na, ss, cs, act, tmin, tmax, 0.5 * static_cast<double>(w));
    const int b = bucket(act);
    if (candidates) code_candidates(i, P, mk_ctx(i, b, nb), ss[0], cs[0], nb);
    else code(i, P, mk_ctx(i, b, nb));
  }
};

// Float path (§6.5): bin width 2*eps_l, reconstruction rounded to T, checked against eps.
template <class T, int Interp, bool HasKnown, bool Encode, class IO>
struct FloatOp : CtxState {
  // Mode 3 (symbol streams) has no neighbour contexts: no state is read or written.
  MDT_PRED_INLINE void set_state(int64_t i, uint8_t u) {
    if constexpr (IO::kUsesState) state[i] = u;
  }
  MDT_PRED_INLINE Ctx mk_ctx(int64_t i, int b, int nb) const {
    if constexpr (IO::kUsesState) return ctx(i, b, nb);
    else return Ctx{group, b, 0, 0};
  }
  T* v;
  const uint8_t* known;
  double eps;
  int alpha_code, beta_code;
  IO* io;
  double binw = 0, inv_binw = 0;

  FloatOp(T* v_, const uint8_t* k_, uint8_t* st_, double e_, int ac, int bc, IO* io_)
      : v(v_), known(k_), eps(e_), alpha_code(ac), beta_code(bc), io(io_) {
    state = st_;
  }
  void level(int l) {
    const double el = level_eps(eps, alpha_code, beta_code, l);
    binw = 2.0 * el;
    inv_binw = 1.0 / binw;
    group = group_of(l);
  }
  bool failed() const {
    if constexpr (Encode) return false; else return io->failed();
  }
  MDT_PRED_INLINE void code(int64_t i, double pr, const Ctx& c) {
    if constexpr (Encode) {
      const double x = static_cast<double>(v[i]);
      const double qd = round_half_away((x - pr) / binw);
      if (std::fabs(qd) < kFloatQLimit) {
        const double rec = pr + qd * binw;
        const T rt = static_cast<T>(rec);
        if (std::fabs(static_cast<double>(rt) - x) <= eps) {
          v[i] = rt;
          set_state(i, io->put(c, static_cast<int64_t>(qd), nullptr, 0));
          return;
        }
      }
      set_state(i, io->put(c, 0, &v[i], sizeof(T)));
    } else {
      int64_t q;
      if (!io->get(c, q)) {
        v[i] = io->template get_escape<T>();
        set_state(i, kStateEsc);
        return;
      }
      if (q >= static_cast<int64_t>(kFloatQLimit) || q <= -static_cast<int64_t>(kFloatQLimit)) {
        io->fail("predictive: quantization code out of range");
        return;
      }
      const T rt = static_cast<T>(pr + static_cast<double>(q) * binw);
      if (!std::isfinite(rt)) {
        io->fail("predictive: reconstructed sample is not finite");
        return;
      }
      v[i] = rt;
      set_state(i, state_of(zigzag(q)));
    }
  }
  void sample_origin() {
    if constexpr (HasKnown) if (known[0]) return;
    code(0, 0.0, Ctx{group, kBuckets - 1, 0, 0});
  }
  MDT_PRED_INLINE void sample(int64_t i, int64_t ss, int cs, int nb) {
    if constexpr (HasKnown) if (known[i]) return;
    double act;
    const double pr = predict_float<Interp>(v, i, ss, cs, act);
    code(i, pr, mk_ctx(i, bucket_of(act * inv_binw), nb));
  }
  MDT_PRED_INLINE void sample_multi(int64_t i, int na, const int64_t* ss, const int* cs, int nb) {
    if (na == 1) return sample(i, ss[0], cs[0], nb);
    if constexpr (HasKnown) if (known[i]) return;
    double act;
    const double pr = predict_multi_float<Interp>(v, i, na, ss, cs, act, 0.5 * binw);
    code(i, pr, mk_ctx(i, bucket_of(act * inv_binw), nb));
  }
};

// Interpolation choice without coding (encoder search only, never in the format): the cost
// proxy of a residual r at bin width w is log2(1 + |r| / w), summed over every fourth unknown
// sample whose two predictors differ, for linear and cubic at once, on the original values.
// About a fifth of the time of one coding pass.
MDT_PRED_INLINE double fast_log2_1p(double t) {  // log2(1 + t), t >= 0, within 0.09
  const double x = 1.0 + t;
  uint64_t bits;
  std::memcpy(&bits, &x, 8);
  const int e = static_cast<int>((bits >> 52) & 0x7ff) - 1023;
  bits = (bits & ((uint64_t{1} << 52) - 1)) | (uint64_t{1023} << 52);
  double m;
  std::memcpy(&m, &bits, 8);
  return e + (m - 1.0);
}

template <class T, bool HasKnown>
struct EstimateOp {
  const T* v;
  const uint8_t* known;
  double eps;
  int alpha_code, beta_code;
  bool is_float;
  double inv_w = 1.0;
  double cost1 = 0, cost3 = 0;
  uint64_t voters = 0;
  uint32_t rows = 0;
  // Rows 0, 4, 8, ... of each pass, every sample in them: traversing the others was the cost.
  bool row() { return (rows++ & 3) == 0; }
  void level(int l) {
    const double el = level_eps(eps, alpha_code, beta_code, l);
    const double w = is_float ? 2.0 * el : 2.0 * std::floor(el) + 1.0;
    inv_w = w > 0 ? 1.0 / w : 0.0;
  }
  void sample_origin() {}
  void pass(int64_t, int64_t) { rows = 0; }
  bool failed() const { return false; }
  MDT_PRED_INLINE void sample(int64_t i, int64_t ss, int cs, int) {
    if constexpr (HasKnown) if (known[i]) return;
    if (cs == 2 || !(cs & 2)) return;  // both predictors agree
    const double b = static_cast<double>(v[i - ss]), c = static_cast<double>(v[i + ss]);
    const double a = (cs & 1) ? static_cast<double>(v[i - 3 * ss]) : 0.0;
    const double d = (cs & 4) ? static_cast<double>(v[i + 3 * ss]) : 0.0;
    double p3;
    switch (cs) {
      case 7: p3 = (9.0 * (b + c) - a - d) * 0.0625; break;
      case 6: p3 = (3.0 * b + 6.0 * c - d) * 0.125; break;
      default: p3 = (6.0 * b + 3.0 * c - a) * 0.125; break;
    }
    const double x = static_cast<double>(v[i]);
    double iw = inv_w;
    if (iw == 0) {  // lossless float: residual in units of the sample's last mantissa bit
      const double mag = std::max(std::fabs(x), std::numeric_limits<double>::min());
      iw = (sizeof(T) == 4 ? 8388608.0 : 4503599627370496.0) / mag;
    }
    const double r1 = std::fabs(x - 0.5 * (b + c)) * iw, r3 = std::fabs(x - p3) * iw;
    if (!(r1 < 1e300) || !(r3 < 1e300)) return;  // non-finite samples do not vote
    cost1 += fast_log2_1p(r1);
    cost3 += fast_log2_1p(r3);
    ++voters;
  }
};

// The interpolation the estimate prefers, and that predictor's mean proxy per voting sample
// (log2(1 + |r| / w): roughly the bits a residual's magnitude needs).
struct Estimate {
  int interp = 3;
  double cost = 0;
};

template <class T>
Estimate estimate_interp(const Geom& g, const void* values, const uint8_t* known, double eps, int ac, int bc) {
  auto go = [&](auto known_tag) {
    constexpr bool K = decltype(known_tag)::value;
    EstimateOp<T, K> op{static_cast<const T*>(values), known, eps, ac, bc, type_is_float_v<T>};
    traverse(g, op);
    Estimate e;
    e.interp = op.cost1 < op.cost3 ? 1 : 3;
    if (op.voters > 0) e.cost = std::min(op.cost1, op.cost3) / static_cast<double>(op.voters);
    return e;
  };
  return known ? go(std::true_type{}) : go(std::false_type{});
}

template <class F, class U>
void to_image(const F* in, U* out, int64_t n);

Estimate estimate_interpolation(SampleType type, const Geom& g, const void* values, const uint8_t* known,
                                double eps, int ac, int bc) {
  // Lossless floats are coded on their order-preserving integer image (§6.6): estimate there.
  if (eps == 0 && type == SampleType::f32) {
    std::vector<uint32_t> img(static_cast<std::size_t>(g.total));
    to_image(static_cast<const float*>(values), img.data(), g.total);
    return estimate_interp<uint32_t>(g, img.data(), known, 0, 0, 0);
  }
  if (eps == 0 && type == SampleType::f64) {
    std::vector<uint64_t> img(static_cast<std::size_t>(g.total));
    to_image(static_cast<const double*>(values), img.data(), g.total);
    return estimate_interp<uint64_t>(g, img.data(), known, 0, 0, 0);
  }
  switch (type) {
    case SampleType::u8: return estimate_interp<uint8_t>(g, values, known, eps, ac, bc);
    case SampleType::i8: return estimate_interp<int8_t>(g, values, known, eps, ac, bc);
    case SampleType::u16: return estimate_interp<uint16_t>(g, values, known, eps, ac, bc);
    case SampleType::i16: return estimate_interp<int16_t>(g, values, known, eps, ac, bc);
    case SampleType::u32: return estimate_interp<uint32_t>(g, values, known, eps, ac, bc);
    case SampleType::i32: return estimate_interp<int32_t>(g, values, known, eps, ac, bc);
    case SampleType::f32: return estimate_interp<float>(g, values, known, eps, ac, bc);
    case SampleType::f64: return estimate_interp<double>(g, values, known, eps, ac, bc);
  }
  return {};
}

// Runs the traversal with the right template instance. Kind: 0 integer path, 1 float path.
struct RunArgs {
  const Geom* g;
  void* v;
  uint8_t* state;
  const uint8_t* known;
  double eps;
  int alpha_code, beta_code;
  int interp;  // 1 or 3
  bool candidates;
  bool multi;  // the multi-axis order (§5.2)
};

template <template <class, int, bool, bool, class> class OpT, class T, bool Encode, class IO, class... Extra>
void run_op(const RunArgs& a, IO* io, Extra... extra) {
  auto go = [&](auto interp_tag, auto known_tag) {
    constexpr int I = decltype(interp_tag)::value;
    constexpr bool K = decltype(known_tag)::value;
    OpT<T, I, K, Encode, IO> op(static_cast<T*>(a.v), a.known, a.state, extra..., a.eps, a.alpha_code, a.beta_code, io);
    op.candidates = a.candidates;
    if (a.multi) traverse_multi(*a.g, op);
    else traverse(*a.g, op);
  };
  using I1 = std::integral_constant<int, 1>;
  using I3 = std::integral_constant<int, 3>;
  using KT = std::true_type;
  using KF = std::false_type;
  if (a.interp == 3) {
    if (a.known) go(I3{}, KT{}); else go(I3{}, KF{});
  } else {
    if (a.known) go(I1{}, KT{}); else go(I1{}, KF{});
  }
}

template <class T, bool Encode, class IO>
void run_int(const RunArgs& a, IO* io) {
  using W = typename IntTraits<T>::W;
  const W lo = static_cast<W>(std::numeric_limits<T>::min());
  const W hi = static_cast<W>(std::numeric_limits<T>::max());
  run_op<IntOp, T, Encode>(a, io, lo, hi);
}
template <class T, bool Encode, class IO>
void run_float(const RunArgs& a, IO* io) {
  run_op<FloatOp, T, Encode>(a, io);
}

template <bool Encode, class IO>
void dispatch(SampleType type, bool image, const RunArgs& a, IO* io) {
  if (image) {
    if (type == SampleType::f32) run_int<uint32_t, Encode>(a, io);
    else run_int<uint64_t, Encode>(a, io);
    return;
  }
  switch (type) {
    case SampleType::u8: run_int<uint8_t, Encode>(a, io); break;
    case SampleType::i8: run_int<int8_t, Encode>(a, io); break;
    case SampleType::u16: run_int<uint16_t, Encode>(a, io); break;
    case SampleType::i16: run_int<int16_t, Encode>(a, io); break;
    case SampleType::u32: run_int<uint32_t, Encode>(a, io); break;
    case SampleType::i32: run_int<int32_t, Encode>(a, io); break;
    case SampleType::f32: run_float<float, Encode>(a, io); break;
    case SampleType::f64: run_float<double, Encode>(a, io); break;
  }
}

// Order-preserving integer image of float bits (§6.6).
template <class F, class U>
void to_image(const F* in, U* out, int64_t n) {
  constexpr U sign = U{1} << (sizeof(U) * 8 - 1);
  for (int64_t i = 0; i < n; ++i) {
    U b;
    std::memcpy(&b, &in[i], sizeof(U));
    out[i] = (b & sign) ? static_cast<U>(~b) : static_cast<U>(b | sign);
  }
}
template <class F, class U>
void from_image(const U* in, F* out, int64_t n, const uint8_t* known) {
  constexpr U sign = U{1} << (sizeof(U) * 8 - 1);
  for (int64_t i = 0; i < n; ++i) {
    if (known && known[i]) continue;
    const U m = in[i];
    const U b = (m & sign) ? static_cast<U>(m & ~sign) : static_cast<U>(~m);
    std::memcpy(&out[i], &b, sizeof(U));
  }
}

// Lossless float samples as the codec works on them: their integer image (§6.6), in a buffer of
// its own that restore() writes back (known samples left as they are); every other case works
// on the samples in place.
struct FloatImage {
  std::vector<uint32_t> i32;
  std::vector<uint64_t> i64;
  void* make(bool image, SampleType type, void* values, int64_t n) {
    if (!image) return values;
    if (type == SampleType::f32) {
      i32.resize(static_cast<std::size_t>(n));
      to_image(static_cast<const float*>(values), i32.data(), n);
      return i32.data();
    }
    i64.resize(static_cast<std::size_t>(n));
    to_image(static_cast<const double*>(values), i64.data(), n);
    return i64.data();
  }
  void restore(SampleType type, void* values, int64_t n, const uint8_t* known) const {
    if (type == SampleType::f32) from_image(i32.data(), static_cast<float*>(values), n, known);
    else from_image(i64.data(), static_cast<double*>(values), n, known);
  }
};

// ---- sections (§4) ------------------------------------------------------------------------
void put_section(std::vector<uint8_t>& out, std::span<const uint8_t> data, int level, bool try_zstd) {
  std::vector<uint8_t> z;
  if (try_zstd && data.size() >= 32) {
    z.resize(ZSTD_compressBound(data.size()));
    const std::size_t r = ZSTD_compress(z.data(), z.size(), data.data(), data.size(), level);
    if (ZSTD_isError(r)) z.clear(); else z.resize(r);
  }
  if (!z.empty() && z.size() + 4 < data.size()) {
    out.push_back(1);
    put_varint(out, data.size());
    put_varint(out, z.size());
    out.insert(out.end(), z.begin(), z.end());
  } else {
    out.push_back(0);
    put_varint(out, data.size());
    out.insert(out.end(), data.begin(), data.end());
  }
}

// Reads one section; stored sections are returned in place, zstd ones are decompressed into buf.
// allow_rans: section codec 2 (rANS-Nx16) is allowed (symbol streams of mode 3 only).
Status get_section(Reader& r, const char* name, uint64_t max_decoded, std::vector<uint8_t>& buf,
                   std::span<const uint8_t>& out, bool allow_rans = false) {
  uint8_t codec;
  uint64_t dlen, slen = 0;
  if (!r.u8(codec) || !r.varint(dlen)) return {Error::truncated, std::string("predictive: payload ends in the ") + name + " section header"};
  if (codec > (allow_rans ? 2 : 1)) return {Error::corrupt_data, std::string("predictive: unknown codec ") + std::to_string(codec) + " for the " + name + " section"};
  if (dlen > max_decoded) return {Error::limit_exceeded, std::string("predictive: ") + name + " section declares " + std::to_string(dlen) + " bytes, bound is " + std::to_string(max_decoded)};
  if (codec != 0 && !r.varint(slen)) return {Error::truncated, std::string("predictive: payload ends in the ") + name + " section header"};
  if (codec == 0) slen = dlen;
  if (slen > r.size()) return {Error::truncated, std::string("predictive: ") + name + " section needs " + std::to_string(slen) + " bytes, " + std::to_string(r.size()) + " left"};
  if (codec == 0) {
    out = {r.p, static_cast<std::size_t>(slen)};
  } else if (codec == 2) {
    // rANS-Nx16: the stream carries its own length, which must equal Decoded_Length.
    if (dlen == 0 || slen > 0xffffffffu || dlen > 0xffffffffu) return {Error::corrupt_data, std::string("predictive: ") + name + " rANS section has an invalid length"};
    buf.resize(static_cast<std::size_t>(dlen));
    unsigned int got = static_cast<unsigned int>(dlen);
    if (!rans_uncompress_to_4x16(const_cast<uint8_t*>(r.p), static_cast<unsigned int>(slen), buf.data(), &got) ||
        got != dlen)
      return {Error::corrupt_data, std::string("predictive: ") + name + " rANS section does not decode to its declared size"};
    out = {buf.data(), buf.size()};
  } else {
    buf.resize(static_cast<std::size_t>(dlen));
    const std::size_t got = ZSTD_decompress(buf.data(), buf.size(), r.p, static_cast<std::size_t>(slen));
    if (ZSTD_isError(got) || got != dlen) return {Error::corrupt_data, std::string("predictive: ") + name + " section does not inflate to its declared size"};
    out = {buf.data(), buf.size()};
  }
  r.p += slen;
  return Status::ok();
}

void put_header(std::vector<uint8_t>& out, uint8_t mode, SampleType type, uint8_t flags, double eps,
                int alpha_code, int beta_code, uint64_t coded) {
  out.push_back(mode == kModePredictive ? kVersionCounted
                                        : ((flags & kFlagMulti) ? kVersionMulti : (mode == kModeStreams ? kVersionStreams : kVersion)));
  out.push_back(mode);
  out.push_back(static_cast<uint8_t>(type));
  out.push_back(flags);
  uint64_t eb;
  std::memcpy(&eb, &eps, 8);
  put_u64le(out, eb);
  out.push_back(static_cast<uint8_t>(alpha_code));
  out.push_back(static_cast<uint8_t>(beta_code));
  put_varint(out, coded);
}

// c log2 c, by table below 1024 (most cells of a context table are small).
double xlog2x(uint32_t c) {
  static const std::array<float, 1024> table = [] {
    std::array<float, 1024> t{};
    for (uint32_t i = 1; i < t.size(); ++i) t[i] = static_cast<float>(i * std::log2(static_cast<double>(i)));
    return t;
  }();
  return c < table.size() ? static_cast<double>(table[c]) : static_cast<double>(c) * std::log2(static_cast<double>(c));
}

// Whether order-1 rANS may beat order 0 on a symbol stream: the bytes that conditioning each
// symbol on its predecessor saves in empirical entropy must exceed one byte per (previous, symbol)
// pair the order-1 tables describe. Symbols are folded into 76 classes for the estimate: 0..15
// as themselves, the other direct codes by octave, each magnitude class J = 7..61, the escape.
// On the shared volumes and mandelbrot this ruled order 1 out on 30-100 % of the streams (all
// of them on embryo) and left every file the same size.
bool order1_may_pay(std::span<const uint8_t> data) {
  constexpr int kCap = 76;
  static constexpr std::array<uint8_t, 256> kFold = [] {
    std::array<uint8_t, 256> t{};
    for (int x = 0; x < 256; ++x) {
      int f;
      if (x < 16) f = x;
      else if (x == kSymEscape) f = kCap - 1;
      else if (x < kClassBase + 7) f = 16 + std::min(static_cast<int>(std::bit_width(static_cast<unsigned>(x))) - 5, 3);  // 16..191
      else f = std::min(20 + (x - (kClassBase + 7)), kCap - 1);  // J = 7..61: 20..74
      t[std::size_t(x)] = static_cast<uint8_t>(f);
    }
    return t;
  }();
  std::array<uint32_t, kCap * kCap> pair{};
  std::array<uint8_t, kCap> seen{};  // symbols that occur: the only contexts but 0
  const uint8_t* d = data.data();
  const std::size_t n = data.size();
  int prev = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const int v = kFold[d[i]];
    ++pair[std::size_t(prev * kCap + v)];
    seen[std::size_t(v)] = 1;
    prev = v;
  }
  std::array<uint32_t, kCap> ctx{}, sym{};
  double h1 = 0;  // n H(X | prev) = sum_c n_c log n_c - sum_{c,x} n_cx log n_cx
  uint32_t cells = 0;
  for (int c = 0; c < kCap; ++c) {
    if (c != 0 && !seen[std::size_t(c)]) continue;  // a context that never occurs has no cells
    for (int v = 0; v < kCap; ++v) {
      const uint32_t m = pair[std::size_t(c * kCap + v)];
      if (m == 0) continue;
      ctx[std::size_t(c)] += m;
      sym[std::size_t(v)] += m;
      h1 -= xlog2x(m);
      ++cells;
    }
  }
  double h0 = xlog2x(static_cast<uint32_t>(n));  // n H(X) = n log n - sum_x n_x log n_x
  for (int c = 0; c < kCap; ++c) {
    h1 += xlog2x(ctx[std::size_t(c)]);
    h0 -= xlog2x(sym[std::size_t(c)]);
  }
  return (h0 - h1) / 8.0 > static_cast<double>(cells);
}

// Section codec 2 (§4.1): one rANS-Nx16 stream (htscodecs, the CRAM 3.1 codec). The encoder
// writes order 0 or order 1 with 4-way interleaving (no SIMD-dependent layout), whichever is
// smaller, against zstd and stored; with screen_order1, order 1 only where order1_may_pay.
void put_symbol_section(std::vector<uint8_t>& out, std::span<const uint8_t> data, int zlevel, bool try_zstd,
                        bool screen_order1) {
  std::vector<uint8_t> best_body;
  int best_codec = 0;
  std::size_t best = data.size();
  if (data.size() >= 16) {
    std::vector<uint8_t> r(rans_compress_bound_4x16(static_cast<unsigned>(data.size()), 1));
    for (int order : {0, 1}) {
      if (order == 1 && screen_order1 && !order1_may_pay(data)) break;
      unsigned int osz = static_cast<unsigned int>(r.size());
      if (rans_compress_to_4x16(const_cast<uint8_t*>(data.data()), static_cast<unsigned>(data.size()), r.data(),
                                &osz, order) &&
          osz + 4 < best) {
        best = osz + 4;
        best_codec = 2;
        best_body.assign(r.begin(), r.begin() + osz);
      }
    }
    if (try_zstd) {
      std::vector<uint8_t> z(ZSTD_compressBound(data.size()));
      const std::size_t n = ZSTD_compress(z.data(), z.size(), data.data(), data.size(), zlevel);
      if (!ZSTD_isError(n) && n + 4 < best) {
        best = n + 4;
        best_codec = 1;
        best_body.assign(z.begin(), z.begin() + n);
      }
    }
  }
  out.push_back(static_cast<uint8_t>(best_codec));
  put_varint(out, data.size());
  if (best_codec == 0) {
    out.insert(out.end(), data.begin(), data.end());
  } else {
    put_varint(out, best_body.size());
    out.insert(out.end(), best_body.begin(), best_body.end());
  }
}

// One predictive encoding attempt with a fixed interpolation. `values` is updated in place.
// streams = false: mode 1 (adaptive range coder); true: mode 3 (static symbol streams).
std::vector<uint8_t> encode_predictive(SampleType type, const Geom& g, void* values, const uint8_t* known,
                                       double eps, int interp, int alpha_code, int beta_code,
                                       uint64_t coded, int zlevel, std::vector<uint8_t>* state_scratch,
                                       bool streams, bool screen_order1) {
  const bool image = type_is_float(type) && eps == 0;
  FloatImage img;
  void* work = img.make(image, type, values, g.total);
  std::vector<uint8_t> local;
  std::vector<uint8_t>& state = state_scratch ? *state_scratch : local;
  if (!streams) state.assign(static_cast<std::size_t>(g.total), 0);  // mode 3 keeps no state
  const bool cands = !streams && !type_is_float(type) && eps == 0;
  const bool multi = interp == kInterpMulti || interp == kInterpMultiLinear;
  if (multi) interp = interp == kInterpMulti ? 3 : 1;
  RunArgs a{&g, work, state.data(), known, eps, alpha_code, beta_code, interp, cands, multi};
  // Lossless images reconstruct exactly: nothing to write back.
  std::vector<uint8_t> out;
  const uint8_t flags = static_cast<uint8_t>((interp == 3 ? kFlagCubic : 0) | (image ? kFlagFloatImage : 0) |
                                             (cands ? kFlagCandidates : 0) | (multi ? kFlagMulti : 0));
  if (!streams) {
    EncodeSink sink(true);  // version 4: counted adaptation
    sink.rc.out.reserve(static_cast<std::size_t>(coded / 4) + 64);
    dispatch<true>(type, image, a, &sink);
    sink.rc.finish();
    put_header(out, kModePredictive, type, flags, eps, alpha_code, beta_code, coded);
    put_section(out, sink.rc.out, zlevel, false);
    put_section(out, sink.esc, zlevel, true);
    return out;
  }
  StreamSink sink;
  dispatch<true>(type, image, a, &sink);
  sink.finish();
  put_header(out, kModeStreams, type, flags, eps, alpha_code, beta_code, coded);
  uint64_t mask = 0;
  for (int k = 0; k < kStreams; ++k)
    if (!sink.sym[std::size_t(k)].empty()) mask |= uint64_t{1} << k;
  put_varint(out, mask);
  for (int k = 0; k < kStreams; ++k)
    if (!sink.sym[std::size_t(k)].empty()) put_symbol_section(out, sink.sym[std::size_t(k)], zlevel, false, screen_order1);
  put_section(out, sink.extra, zlevel, true);
  put_section(out, sink.esc, zlevel, true);
  return out;
}

}  // namespace

// With both entropy back ends tried (entropy 2) and screen_streams, symbol streams that come
// out this much larger than the range coder on the first stencil are not tried on the others.
constexpr double kStreamsHopeless = 1.15;

// ---- public entry points ---------------------------------------------------------------------
std::vector<uint8_t> predictive_encode(SampleType type, std::span<const uint32_t> dims, void* values,
                                       const uint8_t* known, double eps, const PredictiveParams& p,
                                       std::vector<uint8_t>* state_scratch, uint64_t unknown_count) {
  Geom g;
  if (!type_valid(type) || !make_geom(dims, g) || (g.total > 0 && values == nullptr)) return {};
  if (!(eps > 0)) eps = 0;  // negative and NaN mean lossless
  if (eps > kMaxEps) eps = kMaxEps;
  const bool is_f = type_is_float(type);
  if (!is_f) eps = std::floor(eps);  // only floor(eps) matters for integers (§6.4)
  const int alpha_code = eps > 0 ? std::clamp(p.alpha_code, 0, 255) : 0;
  const int beta_code = eps > 0 ? std::clamp(p.beta_code, 0, 255) : 0;
  const int zlevel = std::clamp(p.zstd_level, 1, 22);
  uint64_t coded = unknown_count;
  if (coded == UINT64_MAX) coded = known ? count_unknown(known, g.total) : static_cast<uint64_t>(g.total);
  std::vector<uint8_t> out;
  if (coded == 0) {
    put_header(out, kModeEmpty, type, 0, eps, 0, 0, 0);
    return out;
  }
  std::vector<uint32_t> spans;
  if (known && coded < static_cast<uint64_t>(g.total)) {
    mark_row_spans(g, known, spans);
    g.row_span = spans.data();
  }
  const std::size_t bytes = static_cast<std::size_t>(g.total) * type_size(type);
  // The exact input, for a second candidate (none when one pass decides). Exactly coded
  // integers decode to themselves, so the input stays exact and needs no copy.
  const bool both = p.try_both_interpolations && p.interpolation != 0;
  const bool try_m = p.try_multi && p.interpolation != 0 && p.interpolation != kInterpMulti &&
                     p.interpolation != kInterpMultiLinear && g.k > 1;
  const bool keeps_input = !is_f && eps == 0;
  std::vector<uint8_t> original;
  if ((both || try_m || p.try_stored_fallback) && !keeps_input)
    original.assign(static_cast<const uint8_t*>(values), static_cast<const uint8_t*>(values) + bytes);

  Estimate est;
  if (p.interpolation == 0) est = estimate_interpolation(type, g, values, known, eps, alpha_code, beta_code);
  int first = p.interpolation == 0 ? est.interp : p.interpolation;
  if (first != 1 && first != kInterpMultiLinear && first != kInterpMulti) first = 3;
  if (g.k == 1 && first == kInterpMultiLinear) first = 1;  // one axis: the same as the classic order
  if (g.k == 1 && first == kInterpMulti) first = 3;
  int entropy = std::clamp(p.entropy, 0, 3);
  // A page the estimate finds this predictable codes below kStreamsRetryBits with the streams,
  // and the range coder would be tried anyway: go to it directly.
  if (entropy == 3 && p.interpolation == 0 && est.cost < kRangeOnlyCost) entropy = 0;
  if (entropy >= 2 && original.empty() && !keeps_input)
    original.assign(static_cast<const uint8_t*>(values), static_cast<const uint8_t*>(values) + bytes);
  out = encode_predictive(type, g, values, known, eps, first, alpha_code, beta_code, coded, zlevel, state_scratch,
                          entropy == 1 || entropy == 3, p.screen_order1);
  // Further candidates, each coded from the exact input; the smallest payload wins.
  // A mode 3 payload counts as smaller by stream_slack (it decodes two to three times faster).
  const double slack = std::isfinite(p.stream_slack) ? std::clamp(p.stream_slack, 1.0, 2.0) : 1.0;
  auto weight = [&](const std::vector<uint8_t>& b) {
    return static_cast<double>(b.size()) / (b.size() > 1 && b[1] == kModeStreams ? slack : 1.0);
  };
  // `penalty` (>= 1): the candidate must be smaller by this factor (the multi-axis order
  // decodes about half as fast).
  // With entropy 2, the streams' first candidate tells how far they are from the range coder on
  // this page; where they lose by more than kStreamsHopeless, the other stencils skip them.
  bool streams_hopeless = false;
  // Returns the candidate's size in bytes (0: not coded).
  auto consider = [&](int interp, bool streams, double penalty = 1.0) -> std::size_t {
    if (streams && streams_hopeless) return 0;
    if (keeps_input) {
      std::vector<uint8_t> other = encode_predictive(type, g, values, known, eps, interp, alpha_code, beta_code,
                                                     coded, zlevel, state_scratch, streams, p.screen_order1);
      const std::size_t n = other.size();
      if (weight(other) * penalty < weight(out)) out = std::move(other);
      return n;
    }
    std::vector<uint8_t> trial = original;
    std::vector<uint8_t> other = encode_predictive(type, g, trial.data(), known, eps, interp, alpha_code, beta_code,
                                                   coded, zlevel, state_scratch, streams, p.screen_order1);
    const std::size_t n = other.size();
    if (weight(other) * penalty < weight(out)) {
      out = std::move(other);
      std::memcpy(values, trial.data(), bytes);
    }
    return n;
  };
  if (entropy == 2) {
    const double range_size = static_cast<double>(out.size());
    streams_hopeless = static_cast<double>(consider(first, true)) > kStreamsHopeless * range_size && p.screen_streams;
  }
  // Highly compressible pages are where the range coder's neighbour contexts pay most.
  if (entropy == 3 && static_cast<double>(out.size()) * 8.0 < kStreamsRetryBits * static_cast<double>(coded))
    consider(first, false);
  if (both) {
    const int second = first == 3 ? 1 : 3;
    if (entropy != 1) consider(second, false);
    if (entropy != 0) consider(second, true);
  }
  // The multi-axis order (§5.2): better on smooth and noisy fields alike, worse across sharp
  // edges (CT); a second full pass decides.
  // It is tried with the stencil that won in the classic order (byte 3 of the header: Flags).
  if (try_m) {
    const int m = out.size() > 3 && (out[3] & kFlagCubic) ? kInterpMulti : kInterpMultiLinear;
    const double penalty = std::isfinite(p.multi_slack) ? std::clamp(p.multi_slack, 1.0, 2.0) : 1.0;
    for (int stencil : {m, m == kInterpMulti ? kInterpMultiLinear : kInterpMulti}) {
      if (stencil != m && !p.try_multi_both_stencils) break;
      if (entropy != 1) consider(stencil, false, penalty);
      if (entropy != 0) consider(stencil, true, penalty);
    }
  }
  if (p.try_stored_fallback) {
    // Exact samples at unknown positions, in index order, zstd-compressed (§4.3).
    const std::size_t sz = type_size(type);
    const uint8_t* exact = keeps_input ? static_cast<const uint8_t*>(values) : original.data();
    std::vector<uint8_t> raw;
    raw.reserve(static_cast<std::size_t>(coded) * sz);
    for (int64_t i = 0; i < g.total; ++i)
      if (!(known && known[i])) raw.insert(raw.end(), exact + std::size_t(i) * sz, exact + std::size_t(i) * sz + sz);
    std::vector<uint8_t> st;
    put_header(st, kModeStored, type, 0, eps, 0, 0, coded);
    const int slevel = (is_f && eps == 0 && p.float_lossless_stored_level > 0)
                           ? std::clamp(p.float_lossless_stored_level, 1, 22) : zlevel;
    put_section(st, raw, slevel, true);
    if (st.size() < out.size()) {
      out = std::move(st);
      if (!keeps_input) std::memcpy(values, original.data(), bytes);
    }
  }
  return out;
}

Result<PredictiveInfo> predictive_peek(std::span<const uint8_t> payload) {
  Reader r{payload.data(), payload.data() + payload.size()};
  PredictiveInfo info;
  uint8_t ver, mode, type, flags, ac, bc;
  if (!r.u8(ver)) return Status{Error::truncated, "predictive: empty payload"};
  if (ver < kVersion || ver > kVersionCounted) return Status{Error::unsupported_version, "predictive: payload version " + std::to_string(ver) + " (this library reads 1 to 4)"};
  if (!r.u8(mode) || !r.u8(type) || !r.u8(flags) || r.size() < 8) return Status{Error::truncated, "predictive: payload header is truncated"};
  uint64_t eb = 0;
  for (int i = 0; i < 8; ++i) eb |= static_cast<uint64_t>(r.p[i]) << (8 * i);
  r.p += 8;
  std::memcpy(&info.eps, &eb, 8);
  uint64_t coded;
  if (!r.u8(ac) || !r.u8(bc) || !r.varint(coded)) return Status{Error::truncated, "predictive: payload header is truncated"};
  if (mode > kModeStreams) return Status{Error::corrupt_data, "predictive: unknown mode " + std::to_string(mode)};
  if (flags & ~kKnownFlags) return Status{Error::reserved_bits, "predictive: reserved flag bits are set"};
  info.version = ver;
  info.mode = mode;
  info.interpolation = (flags & kFlagCubic) ? 3 : 1;
  info.multi = (flags & kFlagMulti) != 0;
  info.float_image = (flags & kFlagFloatImage) != 0;
  info.coded = coded;
  return info;
}

Status predictive_decode(SampleType type, std::span<const uint32_t> dims, std::span<const uint8_t> payload,
                         void* values, const uint8_t* known, std::vector<uint8_t>* state_scratch,
                         uint64_t unknown_count) {
  Geom g;
  if (!type_valid(type)) return {Error::invalid_argument, "predictive: invalid sample type"};
  if (!make_geom(dims, g)) return {Error::invalid_argument, "predictive: dims must have 1..8 extents and at most 2^48 samples"};
  if (g.total > 0 && values == nullptr) return {Error::invalid_argument, "predictive: null values"};
  Reader r{payload.data(), payload.data() + payload.size()};
  uint8_t ver, mode, ptype, flags, ac, bc;
  if (!r.u8(ver)) return {Error::truncated, "predictive: empty payload"};
  if (ver < kVersion || ver > kVersionCounted) return {Error::unsupported_version, "predictive: payload version " + std::to_string(ver) + " (this library reads 1 to 4)"};
  if (!r.u8(mode) || !r.u8(ptype) || !r.u8(flags) || r.size() < 8) return {Error::truncated, "predictive: payload header is truncated"};
  uint64_t eb = 0;
  for (int i = 0; i < 8; ++i) eb |= static_cast<uint64_t>(r.p[i]) << (8 * i);
  r.p += 8;
  double eps;
  std::memcpy(&eps, &eb, 8);
  uint64_t coded;
  if (!r.u8(ac) || !r.u8(bc) || !r.varint(coded)) return {Error::truncated, "predictive: payload header is truncated"};
  if (mode > kModeStreams) return {Error::corrupt_data, "predictive: unknown mode " + std::to_string(mode)};
  if (ptype != static_cast<uint8_t>(type)) return {Error::corrupt_data, "predictive: payload sample type " + std::to_string(ptype) + " differs from the page's " + std::to_string(static_cast<int>(type))};
  if (flags & ~kKnownFlags) return {Error::reserved_bits, "predictive: reserved flag bits are set"};
  if ((flags & kFlagCandidates) && (type_is_float(type) || eps != 0)) return {Error::corrupt_data, "predictive: candidate mode on a float or lossy payload"};
  const bool is_f = type_is_float(type);
  const bool image = (flags & kFlagFloatImage) != 0;
  if (!(eps >= 0 && eps <= kMaxEps)) return {Error::corrupt_data, "predictive: eps is negative, NaN or above 1e300"};
  if (!is_f && eps != std::floor(eps)) return {Error::corrupt_data, "predictive: integer eps is not a whole number"};
  if (image && (!is_f || eps != 0 || (mode != kModePredictive && mode != kModeStreams))) return {Error::corrupt_data, "predictive: float-image flag on a lossy or integer payload"};
  if (mode == kModePredictive && is_f && eps == 0 && !image) return {Error::corrupt_data, "predictive: lossless float payload without the float-image flag"};
  if (mode == kModeStreams && ver < kVersionStreams) return {Error::corrupt_data, "predictive: symbol-stream mode in a version 1 payload"};
  if (ver == kVersionCounted && mode != kModePredictive) return {Error::corrupt_data, "predictive: payload version 4 is only for the range-coder mode"};
  if (ver != kVersionCounted && ((flags & kFlagMulti) != 0) != (ver == kVersionMulti)) return {Error::corrupt_data, "predictive: the multi-axis flag needs payload version 3 or 4, and version 3 needs it"};
  if (mode == kModeStreams && (flags & kFlagCandidates)) return {Error::corrupt_data, "predictive: candidate mode in a symbol-stream payload"};
  if (mode == kModeStreams && is_f && eps == 0 && !image) return {Error::corrupt_data, "predictive: lossless float payload without the float-image flag"};
  if (mode != kModePredictive && mode != kModeStreams && (flags != 0 || ac != 0 || bc != 0)) return {Error::reserved_bits, "predictive: flags and level codes must be zero outside predictive mode"};
  if (eps == 0 && (ac != 0 || bc != 0)) return {Error::corrupt_data, "predictive: level codes must be zero when lossless"};
  uint64_t expect = unknown_count;
  if (expect == UINT64_MAX) expect = known ? count_unknown(known, g.total) : static_cast<uint64_t>(g.total);
  if (coded != expect) return {Error::corrupt_data, "predictive: payload codes " + std::to_string(coded) + " samples but the page has " + std::to_string(expect) + " unknown"};
  const std::size_t sz = type_size(type);

  if (mode == kModeEmpty) {
    if (coded != 0) return {Error::corrupt_data, "predictive: empty mode with coded samples"};
    if (r.p != r.end) return {Error::corrupt_data, "predictive: trailing bytes after the payload"};
    return Status::ok();
  }
  if (coded == 0) return {Error::corrupt_data, "predictive: non-empty mode with no coded samples"};
  std::vector<uint8_t> buf;
  std::span<const uint8_t> sec;
  if (mode == kModeStored) {
    if (Status s = get_section(r, "samples", coded * sz, buf, sec); !s) return s;
    if (sec.size() != coded * sz) return {Error::corrupt_data, "predictive: stored samples section has the wrong size"};
    if (r.p != r.end) return {Error::corrupt_data, "predictive: trailing bytes after the payload"};
    auto* out = static_cast<uint8_t*>(values);
    std::size_t k = 0;
    for (int64_t i = 0; i < g.total; ++i)
      if (!(known && known[i])) { std::memcpy(out + std::size_t(i) * sz, sec.data() + k, sz); k += sz; }
    return Status::ok();
  }

  // Predictive mode (§4.2): range-coder section, then escape section. Streams mode (§4.4):
  // stream mask, one section per present symbol stream, extra bits, escapes.
  std::vector<uint8_t> ebuf, xbuf, unused;
  std::span<const uint8_t> rsec, esec, xsec;
  DecodeSource src(ver == kVersionCounted);
  StreamSource ssrc;
  std::vector<std::vector<uint8_t>> sbufs;
  if (mode == kModePredictive) {
    if (Status s = get_section(r, "range coder", 16 * coded + 16, unused, rsec); !s) return s;
  } else {
    uint64_t mask;
    if (!r.varint(mask)) return {Error::truncated, "predictive: payload ends in the stream mask"};
    if (mask == 0 || (mask >> kStreams) != 0) return {Error::corrupt_data, "predictive: stream mask is zero or names a stream above 47"};
    sbufs.resize(static_cast<std::size_t>(__builtin_popcountll(mask)));
    uint64_t total = 0;
    std::size_t at = 0;
    for (int k = 0; k < kStreams; ++k) {
      if (!((mask >> k) & 1)) continue;
      std::span<const uint8_t> ssec;
      if (Status s = get_section(r, "symbol stream", coded, sbufs[at++], ssec, true); !s) return s;
      if (ssec.empty()) return {Error::corrupt_data, "predictive: a present symbol stream is empty"};
      total += ssec.size();
      if (total > coded) return {Error::corrupt_data, "predictive: symbol streams hold more symbols than coded samples"};
      ssrc.cur[std::size_t(k)] = ssec.data();
      ssrc.end[std::size_t(k)] = ssec.data() + ssec.size();
    }
    if (total != coded) return {Error::corrupt_data, "predictive: symbol streams hold fewer symbols than coded samples"};
    if (Status s = get_section(r, "extra bits", 8 * coded, xbuf, xsec); !s) return s;
    ssrc.xp = xsec.data();
    ssrc.xend = xsec.data() + xsec.size();
  }
  if (Status s = get_section(r, "escapes", coded * sz, ebuf, esec); !s) return s;
  if (r.p != r.end) return {Error::corrupt_data, "predictive: trailing bytes after the payload"};
  if (mode == kModePredictive && !src.rc.init(rsec)) return {Error::corrupt_data, "predictive: range-coder stream is shorter than 5 bytes or does not start with 0"};
  src.set_escapes(esec);
  ssrc.set_escapes(esec);

  FloatImage img;
  void* work = img.make(image, type, values, g.total);
  std::vector<uint32_t> spans;
  if (known && coded < static_cast<uint64_t>(g.total)) {
    mark_row_spans(g, known, spans);
    g.row_span = spans.data();
  }
  std::vector<uint8_t> local;
  std::vector<uint8_t>& state = state_scratch ? *state_scratch : local;
  if (mode == kModePredictive) state.assign(static_cast<std::size_t>(g.total), 0);  // mode 3 keeps no state
  RunArgs a{&g, work, state.data(), known, eps, ac, bc, (flags & kFlagCubic) ? 3 : 1,
            (flags & kFlagCandidates) != 0, (flags & kFlagMulti) != 0};
  if (mode == kModePredictive) {
    dispatch<false>(type, image, a, &src);
    if (src.bad) return {Error::corrupt_data, src.why};
    if (src.rc.bad) return {Error::truncated, "predictive: range-coder stream ends before the last sample"};
    if (src.rc.p != src.rc.end) return {Error::corrupt_data, "predictive: range-coder stream has " + std::to_string(src.rc.end - src.rc.p) + " unused bytes"};
    if (src.esc != src.esc_end) return {Error::corrupt_data, "predictive: escape stream has unused bytes"};
  } else {
    dispatch<false>(type, image, a, &ssrc);
    if (ssrc.bad) return {Error::corrupt_data, ssrc.why};
    for (int k = 0; k < kStreams; ++k)
      if (ssrc.cur[std::size_t(k)] != ssrc.end[std::size_t(k)]) return {Error::corrupt_data, "predictive: a symbol stream has unused symbols"};
    if (ssrc.xp != ssrc.xend) return {Error::corrupt_data, "predictive: extra-bits stream has unused bytes"};
    if (ssrc.acc != 0) return {Error::corrupt_data, "predictive: unused bits of the last extra-bits byte are not zero"};
    if (ssrc.esc != ssrc.esc_end) return {Error::corrupt_data, "predictive: escape stream has unused bytes"};
  }
  if (image) img.restore(type, values, g.total, known);
  return Status::ok();
}

}  // namespace mdt::detail
