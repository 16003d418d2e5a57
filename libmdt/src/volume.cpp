// Volume: sample-type helpers, creation with checked sizes, typed access, statistics.
#include "mdt/volume.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <new>
#include <limits>
#include <string>

#include "internal/memory.hpp"
#include "internal/text.hpp"
#include "internal/volume_io.hpp"

namespace mdt {

std::size_t sample_size(SampleType t) noexcept {
  switch (t) {
    case SampleType::u8:
    case SampleType::i8: return 1;
    case SampleType::u16:
    case SampleType::i16: return 2;
    case SampleType::u32:
    case SampleType::i32:
    case SampleType::f32: return 4;
    case SampleType::f64: return 8;
  }
  return 0;
}

bool is_float(SampleType t) noexcept { return t == SampleType::f32 || t == SampleType::f64; }

const char* sample_type_name(SampleType t) noexcept {
  switch (t) {
    case SampleType::u8: return "u8";
    case SampleType::i8: return "i8";
    case SampleType::u16: return "u16";
    case SampleType::i16: return "i16";
    case SampleType::u32: return "u32";
    case SampleType::i32: return "i32";
    case SampleType::f32: return "f32";
    case SampleType::f64: return "f64";
  }
  return "unknown";
}

std::optional<SampleType> parse_sample_type(std::string_view n) noexcept {
  // Our short names first, then every spelling teem writes or accepts (airEnum nrrdType).
  struct Entry { std::string_view name; SampleType type; };
  static constexpr Entry kNames[] = {
      {"u8", SampleType::u8},   {"i8", SampleType::i8},   {"u16", SampleType::u16},
      {"i16", SampleType::i16}, {"u32", SampleType::u32}, {"i32", SampleType::i32},
      {"f32", SampleType::f32}, {"f64", SampleType::f64},
      {"signed char", SampleType::i8}, {"int8", SampleType::i8}, {"int8_t", SampleType::i8},
      {"uchar", SampleType::u8}, {"unsigned char", SampleType::u8}, {"uint8", SampleType::u8},
      {"uint8_t", SampleType::u8},
      {"short", SampleType::i16}, {"short int", SampleType::i16},
      {"signed short", SampleType::i16}, {"signed short int", SampleType::i16},
      {"int16", SampleType::i16}, {"int16_t", SampleType::i16},
      {"ushort", SampleType::u16}, {"unsigned short", SampleType::u16},
      {"unsigned short int", SampleType::u16}, {"uint16", SampleType::u16},
      {"uint16_t", SampleType::u16},
      {"int", SampleType::i32}, {"signed int", SampleType::i32}, {"int32", SampleType::i32},
      {"int32_t", SampleType::i32},
      {"uint", SampleType::u32}, {"unsigned int", SampleType::u32}, {"uint32", SampleType::u32},
      {"uint32_t", SampleType::u32},
      {"float", SampleType::f32}, {"double", SampleType::f64},
  };
  for (const auto& e : kNames)
    if (e.name == n) return e.type;
  return std::nullopt;
}

double sample_type_min(SampleType t) noexcept {
  switch (t) {
    case SampleType::u8: return 0.0;
    case SampleType::i8: return -128.0;
    case SampleType::u16: return 0.0;
    case SampleType::i16: return -32768.0;
    case SampleType::u32: return 0.0;
    case SampleType::i32: return -2147483648.0;
    case SampleType::f32: return -static_cast<double>(std::numeric_limits<float>::max());
    case SampleType::f64: return -std::numeric_limits<double>::max();
  }
  return 0.0;
}

double sample_type_max(SampleType t) noexcept {
  switch (t) {
    case SampleType::u8: return 255.0;
    case SampleType::i8: return 127.0;
    case SampleType::u16: return 65535.0;
    case SampleType::i16: return 32767.0;
    case SampleType::u32: return 4294967295.0;
    case SampleType::i32: return 2147483647.0;
    case SampleType::f32: return static_cast<double>(std::numeric_limits<float>::max());
    case SampleType::f64: return std::numeric_limits<double>::max();
  }
  return 0.0;
}

double direction_length(std::span<const double> d) noexcept {
  double s = 0;
  for (double x : d) s += x * x;
  if (std::isfinite(s) && s >= std::numeric_limits<double>::min()) return std::sqrt(s);
  // The squares overflow (a component of 1e160) or underflow: the same length, scaled by the
  // largest component (only these cases, so every other length stays bit for bit the sum's).
  double m = 0;
  for (double x : d) m = std::max(m, std::fabs(x));
  if (!(m > 0) || !std::isfinite(m)) return std::sqrt(s);
  double t = 0;
  for (double x : d) t += (x / m) * (x / m);
  return m * std::sqrt(t);
}

std::optional<std::pair<std::string, int>> canonical_space(std::string_view name) {
  struct Space { const char* full; const char* abbrev; int dim; };
  static constexpr Space kSpaces[] = {
      {"right-anterior-superior", "ras", 3},          {"left-anterior-superior", "las", 3},
      {"left-posterior-superior", "lps", 3},          {"right-anterior-superior-time", "rast", 4},
      {"left-anterior-superior-time", "last", 4},     {"left-posterior-superior-time", "lpst", 4},
      {"scanner-xyz", nullptr, 3},                    {"scanner-xyz-time", nullptr, 4},
      {"3D-right-handed", nullptr, 3},                {"3D-left-handed", nullptr, 3},
      {"3D-right-handed-time", nullptr, 4},           {"3D-left-handed-time", nullptr, 4},
  };
  std::string l(name);
  for (auto& c : l) c = static_cast<char>(c >= 'A' && c <= 'Z' ? c - 'A' + 'a' : c);
  for (const Space& sp : kSpaces) {
    std::string full(sp.full);
    for (auto& c : full) c = static_cast<char>(c >= 'A' && c <= 'Z' ? c - 'A' + 'a' : c);
    if (l == full || (sp.abbrev && l == sp.abbrev)) return std::make_pair(std::string(sp.full), sp.dim);
  }
  return std::nullopt;
}

namespace {
// Metadata, axis, unit and sample strings travel as NRRD header text: one line each, no NUL.
bool clean(const std::string& t) { return t.find_first_of(std::string("\n\r\0", 3)) == std::string::npos; }
}  // namespace

Status check_space_frame(const SpaceFrame& f, int rank) {
  auto bad = [](const std::string& m) { return Status(Error::invalid_argument, "space frame: " + m); };
  if (f.dimension < 1 || f.dimension > kMaxDims) return bad("space dimension " + std::to_string(f.dimension) + " is not 1..8");
  if (!f.space.empty()) {
    const auto c = canonical_space(f.space);
    if (!c || c->first != f.space) return bad("unknown space '" + f.space + "'");
    if (c->second != f.dimension)
      return bad("space '" + f.space + "' has dimension " + std::to_string(c->second) + ", not " + std::to_string(f.dimension));
  }
  const auto s = static_cast<std::size_t>(f.dimension);
  if (!f.origin.empty()) {
    if (f.origin.size() != s) return bad("origin has " + std::to_string(f.origin.size()) + " values, not " + std::to_string(s));
    for (double x : f.origin)
      if (!std::isfinite(x)) return bad("origin is not finite");
  }
  if (f.directions.size() != static_cast<std::size_t>(rank))
    return bad(std::to_string(f.directions.size()) + " axis directions for " + std::to_string(rank) + " axes");
  bool any = false;
  for (std::size_t j = 0; j < f.directions.size(); ++j) {
    const auto& d = f.directions[j];
    if (d.empty()) continue;
    any = true;
    if (d.size() != s) return bad("direction of axis " + std::to_string(j) + " has " + std::to_string(d.size()) + " values, not " + std::to_string(s));
    bool nonzero = false;
    for (double x : d) {
      if (!std::isfinite(x)) return bad("direction of axis " + std::to_string(j) + " is not finite");
      nonzero = nonzero || x != 0;
    }
    if (!nonzero) return bad("direction of axis " + std::to_string(j) + " is zero");
  }
  if (!any) return bad("no axis has a direction");
  if (!f.measurement_frame.empty()) {
    if (f.measurement_frame.size() != s) return bad("measurement frame has " + std::to_string(f.measurement_frame.size()) + " vectors, not " + std::to_string(s));
    for (const auto& m : f.measurement_frame) {
      if (m.size() != s) return bad("a measurement frame vector has " + std::to_string(m.size()) + " values, not " + std::to_string(s));
      for (double x : m)
        if (!std::isfinite(x)) return bad("measurement frame is not finite");
    }
  }
  if (!f.units.empty()) {
    if (f.units.size() != s) return bad(std::to_string(f.units.size()) + " space units, not " + std::to_string(s));
    for (const auto& u : f.units)
      if (!clean(u)) return bad("a space unit holds a line break or NUL");
  }
  return Status::ok();
}

Status check_axis_info(const std::vector<AxisInfo>& axes, int rank) {
  if (axes.empty()) return Status::ok();
  if (axes.size() != static_cast<std::size_t>(rank))
    return {Error::invalid_argument, "axis info has " + std::to_string(axes.size()) + " entries for " + std::to_string(rank) + " axes"};
  for (std::size_t j = 0; j < axes.size(); ++j) {
    const AxisInfo& a = axes[j];
    const std::string at = "axis info of axis " + std::to_string(j) + ": ";
    if (!clean(a.kind) || !clean(a.label) || !clean(a.unit) || !clean(a.center))
      return {Error::invalid_argument, at + "a line break or NUL"};
    if (a.kind.find_first_of(" \t\"") != std::string::npos) return {Error::invalid_argument, at + "kind '" + a.kind.substr(0, 32) + "' is not one word"};
    if (!a.center.empty() && a.center != "cell" && a.center != "node")
      return {Error::invalid_argument, at + "center '" + a.center.substr(0, 32) + "' is neither cell nor node"};
    if ((a.min && !std::isfinite(*a.min)) || (a.thickness && !std::isfinite(*a.thickness)))
      return {Error::invalid_argument, at + "min or thickness is not finite"};
  }
  return Status::ok();
}

Status check_sample_info(const SampleInfo& s) {
  if (!clean(s.units) || !clean(s.content)) return {Error::invalid_argument, "sample info: a line break or NUL in the units or content"};
  if ((s.old_min && !std::isfinite(*s.old_min)) || (s.old_max && !std::isfinite(*s.old_max)))
    return {Error::invalid_argument, "sample info: old min or old max is not finite"};
  if (s.old_min && s.old_max && *s.old_min > *s.old_max)
    return {Error::invalid_argument, "sample info: old min is above old max"};
  return Status::ok();
}

Status check_metadata(const std::vector<std::pair<std::string, std::string>>& m) {
  for (std::size_t i = 0; i < m.size(); ++i) {
    const auto& [k, v] = m[i];
    if (k.empty()) return {Error::invalid_argument, "metadata entry " + std::to_string(i) + " has an empty key"};
    if (!clean(k) || k.find(":=") != std::string::npos)
      return {Error::invalid_argument, "metadata entry " + std::to_string(i) + " ('" + k.substr(0, 32) +
                                           "') holds a line break, NUL or a ':=' in its key"};
    if (!clean(v))
      return {Error::invalid_argument, "metadata entry " + std::to_string(i) + " ('" + k.substr(0, 32) +
                                           "') holds a line break or NUL in its value"};
  }
  return Status::ok();
}

Result<uint64_t> volume_byte_size(SampleType type, std::span<const uint64_t> dims, const VolumeLimits& limits) {
  if (sample_size(type) == 0)
    return {Error::invalid_argument, "unknown sample type " + std::to_string(static_cast<int>(type))};
  if (dims.empty() || dims.size() > static_cast<std::size_t>(kMaxDims))
    return {Error::invalid_argument,
            "rank " + std::to_string(dims.size()) + " is outside 1.." + std::to_string(kMaxDims)};
  uint64_t count = 1;
  for (std::size_t j = 0; j < dims.size(); ++j) {
    if (dims[j] == 0)
      return {Error::invalid_argument, "extent of dimension " + std::to_string(j) + " is zero"};
    if (dims[j] > limits.max_extent)
      return {Error::limit_exceeded, "extent " + std::to_string(dims[j]) + " of dimension " +
                                         std::to_string(j) + " exceeds the limit " +
                                         std::to_string(limits.max_extent)};
    if (count > std::numeric_limits<uint64_t>::max() / dims[j])
      return {Error::size_overflow, "sample count overflows 64 bits"};
    count *= dims[j];
  }
  if (count > limits.max_samples)
    return {Error::limit_exceeded, "sample count " + std::to_string(count) + " exceeds the limit " +
                                       std::to_string(limits.max_samples)};
  const uint64_t ss = sample_size(type);
  if (count > std::numeric_limits<uint64_t>::max() / ss ||
      count * ss > static_cast<uint64_t>(std::numeric_limits<std::ptrdiff_t>::max()))
    return {Error::size_overflow, "byte size of " + std::to_string(count) + " samples overflows"};
  return count * ss;
}

Result<Volume> Volume::create(SampleType type, std::span<const uint64_t> dims,
                              const VolumeLimits& limits) {
  auto size = volume_byte_size(type, dims, limits);
  if (!size) return size.status();
  const uint64_t count = size.value() / sample_size(type), ss = sample_size(type);
  Volume v;
  v.type_ = type;
  v.dims_.assign(dims.begin(), dims.end());
  v.spacing_.assign(dims.size(), 1.0);
  v.count_ = count;
  try {
    // Zeroed by calloc, untouched (ZeroedAllocator); huge pages before the first touch, which
    // is the caller's first write: see advise_huge_pages.
    const std::size_t bytes = static_cast<std::size_t>(count * ss);
    v.bytes_.resize(bytes);
    detail::advise_huge_pages(v.bytes_.data(), bytes);
  } catch (const std::bad_alloc&) {
    return {Error::limit_exceeded, "cannot allocate " + std::to_string(count * ss) + " bytes for " +
                                       std::to_string(count) + " samples"};
  }
  return v;
}

namespace {

template <class T>
T load(const uint8_t* p, uint64_t i) noexcept {
  T x;
  std::memcpy(&x, p + i * sizeof(T), sizeof(T));
  return x;
}

template <class T>
void store(uint8_t* p, uint64_t i, T x) noexcept {
  std::memcpy(p + i * sizeof(T), &x, sizeof(T));
}

// Round half away from zero and clamp to T's range; NaN stores 0.
template <class T>
T to_integer(double v) noexcept {
  if (std::isnan(v)) return T{0};
  const double r = std::round(v);
  constexpr double lo = static_cast<double>(std::numeric_limits<T>::min());
  constexpr double hi = static_cast<double>(std::numeric_limits<T>::max());
  if (r <= lo) return std::numeric_limits<T>::min();
  if (r >= hi) return std::numeric_limits<T>::max();
  return static_cast<T>(r);
}

}  // namespace

double Volume::get(uint64_t i) const noexcept {
  const uint8_t* p = bytes_.data();
  switch (type_) {
    case SampleType::u8: return p[i];
    case SampleType::i8: return load<int8_t>(p, i);
    case SampleType::u16: return load<uint16_t>(p, i);
    case SampleType::i16: return load<int16_t>(p, i);
    case SampleType::u32: return load<uint32_t>(p, i);
    case SampleType::i32: return load<int32_t>(p, i);
    case SampleType::f32: return static_cast<double>(load<float>(p, i));
    case SampleType::f64: return load<double>(p, i);
  }
  return 0.0;
}

void Volume::set(uint64_t i, double v) noexcept {
  uint8_t* p = bytes_.data();
  switch (type_) {
    case SampleType::u8: store(p, i, to_integer<uint8_t>(v)); return;
    case SampleType::i8: store(p, i, to_integer<int8_t>(v)); return;
    case SampleType::u16: store(p, i, to_integer<uint16_t>(v)); return;
    case SampleType::i16: store(p, i, to_integer<int16_t>(v)); return;
    case SampleType::u32: store(p, i, to_integer<uint32_t>(v)); return;
    case SampleType::i32: store(p, i, to_integer<int32_t>(v)); return;
    case SampleType::f32: store(p, i, static_cast<float>(v)); return;
    case SampleType::f64: store(p, i, v); return;
  }
}

Status Volume::set_spacing(std::vector<double> s) {
  if (s.size() != dims_.size())
    return {Error::invalid_argument, "spacing has " + std::to_string(s.size()) + " values, the volume " +
                                         std::to_string(dims_.size()) + " axes"};
  for (std::size_t j = 0; j < s.size(); ++j)
    if (!(s[j] > 0) || !std::isfinite(s[j]))
      return {Error::invalid_argument, "spacing of axis " + std::to_string(j) + " is " + internal::format_double(s[j], 6) +
                                           ": a spacing must be positive and finite"};
  spacing_ = std::move(s);
  return Status::ok();
}

uint64_t Volume::index(std::span<const uint64_t> coord) const noexcept {
  uint64_t idx = 0, stride = 1;
  const std::size_t n = std::min(coord.size(), dims_.size());
  for (std::size_t j = 0; j < n; ++j) {
    idx += coord[j] * stride;
    stride *= dims_[j];
  }
  return idx;
}

namespace {

// Running moments of a block: count, mean and sum of squared deviations (M2).
// In long double (64-bit significand on x86-64): extreme floats (±1e30 mixed with small
// values) left a double sum of squares 1.7e-13 off (about 900 ulps of sigma).
struct Moments {
  long double n = 0, mean = 0, m2 = 0;
};

// Chan et al.'s pairwise merge of two sets of moments.
Moments merge(const Moments& a, const Moments& b) noexcept {
  if (a.n == 0) return b;
  if (b.n == 0) return a;
  Moments r;
  r.n = a.n + b.n;
  const long double delta = b.mean - a.mean;
  r.mean = a.mean + delta * (b.n / r.n);
  r.m2 = a.m2 + b.m2 + delta * delta * (a.n * b.n / r.n);
  return r;
}

// Blocks of kBlock samples get an exact two-pass mean/M2 (the block is in cache); blocks are
// combined as a binary counter so the merge tree is balanced (pairwise), O(log n) deep.
template <class T>
VolumeStats stats_typed(const uint8_t* p, uint64_t count) noexcept {
  constexpr uint64_t kBlock = 1024;
  Moments stack[64];
  uint64_t levels[64];
  int top = 0;
  double mn = std::numeric_limits<double>::infinity();
  double mx = -std::numeric_limits<double>::infinity();
  bool saw_nan = false;
  double buf[kBlock];
  for (uint64_t start = 0; start < count; start += kBlock) {
    const uint64_t n = std::min(kBlock, count - start);
    long double sum = 0;
    for (uint64_t i = 0; i < n; ++i) {
      const double x = static_cast<double>(load<T>(p, start + i));
      buf[i] = x;
      if (x < mn) mn = x;
      if (x > mx) mx = x;
      if (x != x) saw_nan = true;
      sum += x;
    }
    Moments m;
    m.n = static_cast<long double>(n);
    m.mean = sum / m.n;
    long double m2 = 0, corr = 0;
    for (uint64_t i = 0; i < n; ++i) {
      const long double d = buf[i] - m.mean;
      m2 += d * d;
      corr += d;
    }
    // Corrected two-pass (Björck): removes the rounding error left in the block mean.
    m.m2 = m2 - corr * corr / m.n;
    m.mean += corr / m.n;
    if (m.m2 < 0) m.m2 = 0;
    uint64_t level = 0;
    while (top > 0 && levels[top - 1] == level) {
      m = merge(stack[top - 1], m);
      --top;
      ++level;
    }
    stack[top] = m;
    levels[top] = level;
    ++top;
  }
  Moments all;
  while (top > 0) all = merge(stack[--top], all);
  VolumeStats s;
  s.count = count;
  if (count == 0) return s;
  s.min = mn;
  s.max = mx;
  s.mean = static_cast<double>(all.mean);
  s.stddev = static_cast<double>(std::sqrt(all.m2 / all.n));
  if (saw_nan) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    s.min = s.max = s.mean = s.stddev = nan;
  }
  return s;
}

// Integers of at most 16 bits: sums of d = x - x0 (x0 the first sample: shifted data, so
// the squares do not cancel), summed exactly per block, the block sums added exactly in long
// double up to 2^64, and the variance rounded once. 16-bit types: |d| < 2^16, so each d^2 fits
// in 32 bits and a block of 2^16 samples sums in 64 bits. 8-bit types: |d| < 2^8, so a block
// of 2^15 samples sums d^2 < 2^31 in 32 bits. Exact, and faster than the floating-point path
// (32-bit products vectorise on baseline x86-64, 64-bit ones do not).
template <class T>
VolumeStats stats_small_int(const uint8_t* bytes, uint64_t count) noexcept {
  static_assert(std::is_integral_v<T> && sizeof(T) <= 2);
  VolumeStats s;
  s.count = count;
  if (count == 0) return s;
  const T* p = reinterpret_cast<const T*>(bytes);
  const int64_t x0 = p[0];
  int64_t sum = 0;          // |sum| < 2^16 * count
  long double sumsq = 0;
  T mn = p[0], mx = p[0];
  constexpr bool k8 = sizeof(T) == 1;
  using S = std::conditional_t<k8, int32_t, int64_t>;
  constexpr uint64_t kBlock = uint64_t{1} << (k8 ? 15 : 16);
  for (uint64_t start = 0; start < count; start += kBlock) {
    const uint64_t n = std::min(kBlock, count - start);
    S s1 = 0, s2 = 0;
    T bmn = mn, bmx = mx;
    for (uint64_t i = 0; i < n; ++i) {
      const T x = p[start + i];
      if constexpr (k8) {
        const int16_t d = static_cast<int16_t>(static_cast<int16_t>(x) - static_cast<int16_t>(x0));
        s1 += d;
        s2 += static_cast<int32_t>(d) * d;
      } else {
        const int32_t d = static_cast<int32_t>(x) - static_cast<int32_t>(x0);
        const uint32_t a = static_cast<uint32_t>(d < 0 ? -d : d);
        s1 += d;
        s2 += static_cast<S>(a * a);
      }
      bmn = std::min(bmn, x);
      bmx = std::max(bmx, x);
    }
    sum += s1;
    sumsq += static_cast<long double>(s2);
    mn = bmn;
    mx = bmx;
  }
  const long double n = static_cast<long double>(count);
  const long double dmean = static_cast<long double>(sum) / n;
  const long double m2 = std::max(0.0L, sumsq - dmean * static_cast<long double>(sum));
  s.min = static_cast<double>(mn);
  s.max = static_cast<double>(mx);
  s.mean = static_cast<double>(static_cast<long double>(x0) + dmean);
  s.stddev = static_cast<double>(std::sqrt(m2 / n));
  return s;
}

}  // namespace

VolumeStats compute_stats(const Volume& v) noexcept {
  const uint8_t* p = v.data();
  const uint64_t n = v.sample_count();
  switch (v.type()) {
    case SampleType::u8: return stats_small_int<uint8_t>(p, n);
    case SampleType::i8: return stats_small_int<int8_t>(p, n);
    case SampleType::u16: return stats_small_int<uint16_t>(p, n);
    case SampleType::i16: return stats_small_int<int16_t>(p, n);
    case SampleType::u32: return stats_typed<uint32_t>(p, n);
    case SampleType::i32: return stats_typed<int32_t>(p, n);
    case SampleType::f32: return stats_typed<float>(p, n);
    case SampleType::f64: return stats_typed<double>(p, n);
  }
  return {};
}

namespace {

template <class T>
uint64_t first_non_finite(const uint8_t* p, uint64_t count) noexcept {
  for (uint64_t i = 0; i < count; ++i)
    if (!std::isfinite(load<T>(p, i))) return i;
  return count;
}

}  // namespace

Status check_finite(const Volume& v) {
  if (!is_float(v.type())) return Status::ok();
  const uint64_t n = v.sample_count();
  const uint64_t i = v.type() == SampleType::f32 ? first_non_finite<float>(v.data(), n)
                                                 : first_non_finite<double>(v.data(), n);
  if (i == n) return Status::ok();
  std::string coord = "(";
  uint64_t rest = i;
  for (int j = 0; j < v.rank(); ++j) {
    if (j > 0) coord += ", ";
    coord += std::to_string(rest % v.dim(j));
    rest /= v.dim(j);
  }
  coord += ")";
  const double x = v.get(i);
  const char* what = std::isnan(x) ? "NaN" : (x > 0 ? "+Inf" : "-Inf");
  return {Error::non_finite_sample,
          "sample " + std::to_string(i) + " at " + coord + " is " + what};
}

}  // namespace mdt
