// Context sample codec (format-spec/mdt-format.md §7.4, which is normative: where this file and
// the spec disagree, the spec wins).
#include "internal/context_codec.hpp"

#include "internal/payload_bytes.hpp"
#include "internal/range_coder.hpp"

#include <algorithm>
#include <array>
#include <cstring>
#include <limits>
#include <memory>
#include <string>
#include <type_traits>

// The per-sample bodies passed to walk() are inlined into it (GCC left them as calls).
#define MDT_RC_INLINE_LAMBDA __attribute__((always_inline))

namespace mdt::detail {
namespace {

constexpr int kMaxRank = 8;
constexpr int kHitContexts = 256;  // 5 equality bits and min(m, 7) (§7.4)
constexpr int kHitSlots = 8;       // candidate position min(j, 7)
constexpr int kPalRows = 257;      // palette index of the first axis neighbour, or 256

// A probability with the number of times it has been adapted: its first updates take larger
// steps (shift 1, 2, 2, 3, 3, 3, 4, 4, 4, 4, then 5), so the many contexts of a small page
// learn quickly (frogtissue: 3-4 % fewer bytes than a fixed shift of 5).
struct Prob {
  uint16_t p = 32768;
  uint8_t n = 0;
};
constexpr uint8_t kShiftOf[10] = {1, 2, 2, 3, 3, 3, 4, 4, 4, 4};
constexpr uint8_t kLearned = 10;  // from here on the coder's own shift 5 (kAdaptShift)
static_assert(kAdaptShift == 5);
MDT_RC_INLINE void code_bit(RangeEncoder& rc, Prob& q, int b) {
  if (q.n >= kLearned) return rc.bit(q.p, b);  // the common case: a constant shift
  rc.bit(q.p, b, kShiftOf[q.n++]);
}
MDT_RC_INLINE int code_bit(RangeDecoder& rc, Prob& q) {
  if (q.n >= kLearned) return rc.bit(q.p);
  return rc.bit(q.p, kShiftOf[q.n++]);
}

struct Tables {
  Prob hit[kHitContexts][kHitSlots];
  Prob pal[kPalRows][256];
};

template <class T>
constexpr bool kIntType = std::is_integral_v<T>;

int bits_for(std::size_t p) {  // smallest B with 2^B >= p
  int b = 0;
  while ((std::size_t{1} << b) < p) ++b;
  return b;
}

// Palette lookup: the index of v, or -1.
int palette_index(const std::vector<int64_t>& pal, int64_t v) {
  const auto it = std::lower_bound(pal.begin(), pal.end(), v);
  return it != pal.end() && *it == v ? static_cast<int>(it - pal.begin()) : -1;
}

// The same for the samples of one page: a table over every value of an 8-bit type (each sample
// looks up its neighbour's row: a binary search per sample was a tenth of a noisy page's
// decode), the search for wider types.
template <class T>
struct PaletteIndex {
  explicit PaletteIndex(const std::vector<int64_t>& p) : pal(p) {
    if constexpr (sizeof(T) == 1) {
      row.fill(-1);
      for (std::size_t q = 0; q < pal.size(); ++q) row[static_cast<uint8_t>(static_cast<T>(pal[q]))] = static_cast<int16_t>(q);
    }
  }
  int operator()(int64_t v) const {
    if constexpr (sizeof(T) == 1) return row[static_cast<uint8_t>(static_cast<T>(v))];
    else return palette_index(pal, v);
  }
  const std::vector<int64_t>& pal;
  std::array<int16_t, sizeof(T) == 1 ? 256 : 1> row{};
};

// The neighbours of one sample (§7.4): candidates in order, deduplicated, and the context.
struct Neighbours {
  int64_t cand[kMaxRank + 2];
  int m = 0;
  int ctx = 0;
  bool has_a0 = false;
  int64_t a0 = 0;
};

// Visits every sample of the grid in raster order; for each unknown one calls
// f(index, neighbours), stopping early when f returns false. `get(i)` reads the (known or
// already coded) value at index i.
template <class Get, class F>
void walk(int k, const uint64_t* n, const uint8_t* known, Get&& get, F&& f) {
  uint64_t s[kMaxRank];
  s[0] = 1;
  for (int j = 1; j < k; ++j) s[j] = s[j - 1] * n[j - 1];
  uint64_t rows = 1;
  for (int j = 1; j < k; ++j) rows *= n[j];
  uint64_t c[kMaxRank] = {};
  uint64_t base = 0;
  for (uint64_t row = 0; row < rows; ++row) {
    // Which axis neighbours of this row exist (axes >= 1 are fixed along the row).
    const bool has1 = k >= 2 && c[1] > 0;
    const bool has2 = k >= 3 && c[2] > 0;
    bool higher = true;  // every axis >= 3 has its neighbour on this row
    for (int j = 3; j < k; ++j) higher = higher && c[j] > 0;
    const bool flat_row = has1 && has2 && higher;
    for (uint64_t x = 0; x < n[0]; ++x) {
      const uint64_t i = base + x;
      if (known[i]) continue;
      Neighbours nb;
      // The common case of a label map, taken first: every neighbour exists and all are equal,
      // so m = 1 and every equality bit is set (ctx 63). The same result as the general path.
      if (flat_row && x > 0 && x + 1 < n[0]) {
        const int64_t a0 = get(i - 1);
        bool flat = get(i - s[1]) == a0 && get(i - s[2]) == a0 && get(i - s[1] - 1) == a0 && get(i - s[1] + 1) == a0;
        for (int j = 3; flat && j < k; ++j) flat = get(i - s[j]) == a0;
        if (flat) {
          nb.cand[0] = a0;
          nb.m = 1;
          nb.ctx = 63;
          nb.has_a0 = true;
          nb.a0 = a0;
          if (!f(i, nb)) return;
          continue;
        }
      }
      bool hv[kMaxRank] = {};
      int64_t av[kMaxRank] = {};
      auto push = [&](int64_t v) {
        for (int q = 0; q < nb.m; ++q)
          if (nb.cand[q] == v) return;
        nb.cand[nb.m++] = v;
      };
      if (x > 0) { hv[0] = true; av[0] = get(i - 1); push(av[0]); }
      if (has1) { hv[1] = true; av[1] = get(i - s[1]); push(av[1]); }
      if (has2) { hv[2] = true; av[2] = get(i - s[2]); push(av[2]); }
      for (int j = 3; j < k; ++j)
        if (c[j] > 0) push(get(i - s[j]));
      bool hnw = false, hne = false;
      int64_t nw = 0, ne = 0;
      if (has1 && x > 0) { hnw = true; nw = get(i - s[1] - 1); push(nw); }
      if (has1 && x + 1 < n[0]) { hne = true; ne = get(i - s[1] + 1); push(ne); }
      const int e01 = hv[0] && hv[1] && av[0] == av[1];
      const int e12 = hv[1] && hv[2] && av[1] == av[2];
      const int e02 = hv[0] && hv[2] && av[0] == av[2];
      const int enw = hnw && hv[1] && nw == av[1];
      const int ene = hne && hv[1] && ne == av[1];
      nb.ctx = e01 | (e12 << 1) | (e02 << 2) | (enw << 3) | (ene << 4) | (std::min(nb.m, 7) << 5);
      nb.has_a0 = hv[0];
      nb.a0 = av[0];
      if (!f(i, nb)) return;
    }
    base += n[0];
    for (int j = 1; j < k; ++j) {  // next row
      if (++c[j] < n[j]) break;
      c[j] = 0;
    }
  }
}

// The early look of a budgeted encode: after this many retained samples, a share of new values
// above twice the budget's gives up (noisy scans: after a few thousand samples, not half a page).
constexpr uint64_t kEarlyLook = 2048;

template <class T>
std::vector<uint8_t> encode_typed(int k, const uint64_t* n, const T* v, const uint8_t* known, uint64_t total,
                                  uint64_t max_new, uint64_t early_rate, uint64_t& news) {
  // The palette: the distinct values of the unknown samples, ascending.
  std::vector<int64_t> pal;
  if constexpr (sizeof(T) == 1) {
    bool seen[256] = {};
    for (uint64_t i = 0; i < total; ++i)
      if (!known[i]) seen[static_cast<uint8_t>(v[i])] = true;
    for (int b = 0; b < 256; ++b)
      if (seen[b]) {
        uint8_t byte = static_cast<uint8_t>(b);
        T t;
        std::memcpy(&t, &byte, 1);
        pal.push_back(static_cast<int64_t>(t));
      }
    std::sort(pal.begin(), pal.end());
  } else {
    // Open addressing over 1024 slots, stopping at the first value past the limit.
    std::array<int64_t, 1024> slot{};
    std::array<bool, 1024> used{};
    for (uint64_t i = 0; i < total; ++i) {
      if (known[i]) continue;
      const int64_t x = static_cast<int64_t>(v[i]);
      uint64_t h = (static_cast<uint64_t>(x) * 0x9E3779B97F4A7C15ull) >> 54;
      while (used[h] && slot[h] != x) h = (h + 1) & 1023;
      if (used[h]) continue;
      if (pal.size() == kContextMaxPalette) return {};
      used[h] = true;
      slot[h] = x;
      pal.push_back(x);
    }
    std::sort(pal.begin(), pal.end());
  }
  if (pal.empty() || pal.size() > kContextMaxPalette) return {};
  std::vector<uint8_t> out;
  put_varint(out, pal.size());
  put_varint(out, zigzag(pal[0]));
  for (std::size_t q = 1; q < pal.size(); ++q) put_varint(out, static_cast<uint64_t>(pal[q] - pal[q - 1] - 1));
  const int nbits = bits_for(pal.size());
  auto tables = std::make_unique<Tables>();
  const PaletteIndex<T> index_of(pal);
  RangeEncoder rc;
  rc.out.reserve(total / 8 + 64);
  // With a budget of 1 new value in `early_rate` samples, also give up early where the share of
  // new values is clearly above it.
  uint64_t visited = 0;
  bool over = false;
  walk(k, n, known, [&](uint64_t i) { return static_cast<int64_t>(v[i]); }, [&](uint64_t i, const Neighbours& nb) MDT_RC_INLINE_LAMBDA {
    const int64_t x = static_cast<int64_t>(v[i]);
    ++visited;
    for (int j = 0; j < nb.m; ++j) {
      const int hit = nb.cand[j] == x;
      code_bit(rc, tables->hit[nb.ctx][std::min(j, kHitSlots - 1)], hit);
      if (hit) return true;
    }
    if (++news > max_new || (early_rate > 0 && visited >= kEarlyLook && news * early_rate > 2 * visited)) {
      over = true;
      return false;
    }
    const int row = nb.has_a0 ? index_of(nb.a0) : -1;
    Prob* pr = tables->pal[row < 0 ? 256 : row];
    const int idx = index_of(x);
    unsigned node = 1;
    for (int b = nbits - 1; b >= 0; --b) {
      const int bit = (idx >> b) & 1;
      code_bit(rc, pr[node], bit);
      node = 2 * node + static_cast<unsigned>(bit);
    }
    return true;
  });
  if (over) return {};
  rc.finish();
  out.insert(out.end(), rc.out.begin(), rc.out.end());
  return out;
}

template <class T>
Status decode_typed(int k, const uint64_t* n, std::span<const uint8_t> payload, T* v, const uint8_t* known,
                    uint64_t total) {
  const uint8_t* p = payload.data();
  const uint8_t* end = p + payload.size();
  uint64_t count = 0;
  if (!get_varint(p, end, count)) return {Error::truncated, "context payload: palette size is cut off"};
  if (count == 0 || count > kContextMaxPalette)
    return {Error::corrupt_data, "context payload: palette of " + std::to_string(count) + " values (1.." +
                                     std::to_string(kContextMaxPalette) + " allowed)"};
  constexpr int64_t tmin = static_cast<int64_t>(std::numeric_limits<T>::min());
  constexpr int64_t tmax = static_cast<int64_t>(std::numeric_limits<T>::max());
  std::vector<int64_t> pal(static_cast<std::size_t>(count));
  for (std::size_t q = 0; q < pal.size(); ++q) {
    uint64_t u = 0;
    if (!get_varint(p, end, u)) return {Error::truncated, "context payload: palette is cut off"};
    if (q == 0) {
      const int64_t x = unzigzag(u);
      if (x < tmin || x > tmax) return {Error::corrupt_data, "context payload: palette value outside the sample type"};
      pal[0] = x;
    } else {
      if (u >= static_cast<uint64_t>(tmax - pal[q - 1]))
        return {Error::corrupt_data, "context payload: palette value outside the sample type"};
      pal[q] = pal[q - 1] + static_cast<int64_t>(u) + 1;
    }
  }
  RangeDecoder rc;
  if (!rc.init(std::span<const uint8_t>(p, static_cast<std::size_t>(end - p))))
    return {Error::corrupt_data, "context payload: range-coder stream shorter than 5 bytes or not starting with 0"};
  const int nbits = bits_for(pal.size());
  auto tables = std::make_unique<Tables>();
  const PaletteIndex<T> index_of(pal);
  const char* why = nullptr;
  walk(k, n, known, [&](uint64_t i) { return static_cast<int64_t>(v[i]); }, [&](uint64_t i, const Neighbours& nb) MDT_RC_INLINE_LAMBDA {
    if (rc.bad) return false;  // the error is reported below
    for (int j = 0; j < nb.m; ++j) {
      if (code_bit(rc, tables->hit[nb.ctx][std::min(j, kHitSlots - 1)])) {
        v[i] = static_cast<T>(nb.cand[j]);
        return true;
      }
    }
    const int row = nb.has_a0 ? index_of(nb.a0) : -1;
    Prob* pr = tables->pal[row < 0 ? 256 : row];
    unsigned node = 1;
    for (int b = 0; b < nbits; ++b) node = 2 * node + static_cast<unsigned>(code_bit(rc, pr[node]));
    const std::size_t idx = node - (1u << nbits);
    if (idx >= pal.size()) {
      why = "context payload: palette index past the palette";
      return false;
    }
    const int64_t x = pal[idx];
    for (int j = 0; j < nb.m; ++j)
      if (nb.cand[j] == x) {
        why = "context payload: a value coded as new equals a neighbour";
        return false;
      }
    v[i] = static_cast<T>(x);
    return true;
  });
  (void)total;
  if (rc.bad) return {Error::truncated, "context payload: range-coder stream ends before the last sample"};
  if (why) return {Error::corrupt_data, why};
  if (rc.p != rc.end)
    return {Error::corrupt_data, "context payload: range-coder stream has " + std::to_string(rc.end - rc.p) + " unused bytes"};
  return Status::ok();
}

template <class F>
auto dispatch_int(SampleType t, F&& f) {
  switch (t) {
    case SampleType::u8: return f.template operator()<uint8_t>();
    case SampleType::i8: return f.template operator()<int8_t>();
    case SampleType::u16: return f.template operator()<uint16_t>();
    case SampleType::i16: return f.template operator()<int16_t>();
    case SampleType::u32: return f.template operator()<uint32_t>();
    case SampleType::i32: return f.template operator()<int32_t>();
    default: break;
  }
  return f.template operator()<void>();
}

}  // namespace

std::vector<uint8_t> context_encode(SampleType type, std::span<const uint64_t> dims, const void* values,
                                    const uint8_t* known, uint64_t unknown, uint64_t* new_values, uint64_t max_new) {
  const int k = static_cast<int>(dims.size());
  uint64_t news = 0;
  if (new_values) *new_values = 0;
  if (unknown == 0 || k < 1 || k > kMaxRank) return {};
  const uint64_t early_rate = max_new >= unknown ? 0 : (max_new == 0 ? unknown : unknown / max_new);
  uint64_t total = 1;
  for (uint64_t d : dims) total *= d;
  return dispatch_int(type, [&]<class T>() -> std::vector<uint8_t> {
    if constexpr (std::is_void_v<T>) {
      return {};
    } else {
      std::vector<uint8_t> out = encode_typed<T>(k, dims.data(), static_cast<const T*>(values), known, total, max_new, early_rate, news);
      if (new_values) *new_values = news;
      return out;
    }
  });
}

Status context_decode(SampleType type, std::span<const uint64_t> dims, std::span<const uint8_t> payload, void* values,
                      const uint8_t* known, uint64_t unknown) {
  const int k = static_cast<int>(dims.size());
  if (k < 1 || k > kMaxRank) return {Error::corrupt_data, "context payload: bad rank"};
  if (unknown == 0) return {Error::corrupt_data, "context payload on a page without retained samples"};
  uint64_t total = 1;
  for (uint64_t d : dims) total *= d;
  return dispatch_int(type, [&]<class T>() -> Status {
    if constexpr (std::is_void_v<T>) {
      return {Error::corrupt_data, "context sample codec on floating-point samples (integers only)"};
    } else {
      return decode_typed<T>(k, dims.data(), payload, static_cast<T*>(values), known, total);
    }
  });
}

}  // namespace mdt::detail
