// Rank sample codec (format-spec/mdt-format.md §7.5, which is normative: where this file and
// the spec disagree, the spec wins).
#include "internal/rank_codec.hpp"

#include "internal/format.hpp"

#include <algorithm>
#include <cstring>
#include <string>

namespace mdt::detail {
namespace {

// The order key of §7.5: the bit pattern with its sign bit set for a positive sign, every bit
// flipped for a negative one, so that keys sort as the values do (-0 just below +0, NaNs at
// the ends) and distinct bit patterns keep distinct keys.
template <class U>
U order_key(U bits) {
  constexpr U sign = U{1} << (8 * sizeof(U) - 1);
  return (bits & sign) ? static_cast<U>(~bits) : static_cast<U>(bits | sign);
}
template <class U>
U from_key(U key) {
  constexpr U sign = U{1} << (8 * sizeof(U) - 1);
  return (key & sign) ? static_cast<U>(key ^ sign) : static_cast<U>(~key);
}

std::size_t index_width(uint64_t palette_count) { return palette_count <= 256 ? 1 : palette_count <= 65536 ? 2 : 4; }

// Whether `keys` hold more than `limit` distinct values, by an open-addressing set that stops
// at the first value past the limit: a page of many distinct values (most lossy float pages,
// smooth or noisy) is turned down without sorting it (a sort cost 17 % of a lossy 128^3 f32
// encode).
bool more_distinct_than(const std::vector<uint64_t>& keys, uint64_t limit) {
  std::size_t cap = 16;
  while (cap < 2 * (limit + 1)) cap <<= 1;
  constexpr uint64_t kEmpty = ~uint64_t{0};  // a key of its own is counted apart
  std::vector<uint64_t> table(cap, kEmpty);
  bool saw_empty = false;
  uint64_t n = 0;
  for (uint64_t k : keys) {
    if (k == kEmpty) {
      if (!saw_empty && ++n > limit) return true;
      saw_empty = true;
      continue;
    }
    std::size_t i = static_cast<std::size_t>((k * 0x9E3779B97F4A7C15ull) >> 20) & (cap - 1);
    while (table[i] != kEmpty && table[i] != k) i = (i + 1) & (cap - 1);
    if (table[i] == k) continue;
    table[i] = k;
    if (++n > limit) return true;
  }
  return false;
}

// The sorted distinct keys, or empty when there are more than `limit`.
template <class U>
std::vector<uint64_t> palette_of(std::span<const uint8_t> raw, uint64_t count, uint64_t limit) {
  std::vector<uint64_t> keys(count);
  for (uint64_t i = 0; i < count; ++i) {
    U b;
    std::memcpy(&b, raw.data() + i * sizeof(U), sizeof(U));
    keys[i] = order_key(b);
  }
  if (more_distinct_than(keys, limit)) return {};
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  return keys;
}

template <class U>
void write_indices(std::span<const uint8_t> raw, uint64_t count, const std::vector<uint64_t>& palette,
                   std::vector<uint8_t>& out) {
  const std::size_t w = index_width(palette.size());
  const std::size_t at = out.size();
  out.resize(at + count * w);
  uint8_t* p = out.data() + at;
  for (uint64_t i = 0; i < count; ++i, p += w) {
    U b;
    std::memcpy(&b, raw.data() + i * sizeof(U), sizeof(U));
    const uint64_t idx = static_cast<uint64_t>(
        std::lower_bound(palette.begin(), palette.end(), static_cast<uint64_t>(order_key(b))) - palette.begin());
    for (std::size_t j = 0; j < w; ++j) p[j] = static_cast<uint8_t>(idx >> (8 * j));
  }
}

template <class U>
Status rebuild(std::span<const uint8_t> body, uint64_t pcount, uint64_t count, std::vector<uint8_t>& raw) {
  const std::size_t w = index_width(pcount);
  ByteReader r(body.subspan(count * w));
  std::vector<U> values(pcount);
  uint64_t key = 0;
  for (uint64_t i = 0; i < pcount; ++i) {
    const uint64_t d = r.varint();
    if (!r.ok())
      return {Error::corrupt_data, "rank palette entry " + std::to_string(i) +
                                       (r.remaining() == 0 ? " runs past the palette's declared bytes"
                                                           : " is not a varint in shortest form")};
    constexpr uint64_t kMax = static_cast<uint64_t>(static_cast<U>(~U{0}));
    // key_0 = d, key_i = key_{i-1} + d + 1: each must stay within the key space.
    if (i == 0 ? d > kMax : (key == kMax || d > kMax - key - 1))
      return {Error::corrupt_data, "rank palette leaves the sample type's " + std::to_string(8 * sizeof(U)) + "-bit keys"};
    key = i == 0 ? d : key + d + 1;
    values[i] = from_key(static_cast<U>(key));
  }
  if (r.remaining() != 0)
    return {Error::corrupt_data, "rank palette of " + std::to_string(pcount) + " values ends " +
                                     std::to_string(r.remaining()) + " bytes before its declared size"};
  const uint8_t* p = body.data();
  raw.resize(count * sizeof(U));
  for (uint64_t i = 0; i < count; ++i, p += w) {
    uint64_t idx = 0;
    for (std::size_t j = 0; j < w; ++j) idx |= static_cast<uint64_t>(p[j]) << (8 * j);
    if (idx >= pcount)
      return {Error::corrupt_data, "rank index " + std::to_string(idx) + " of sample " + std::to_string(i) +
                                       " is outside the palette of " + std::to_string(pcount)};
    std::memcpy(raw.data() + i * sizeof(U), &values[idx], sizeof(U));
  }
  return Status::ok();
}

}  // namespace

std::vector<uint64_t> rank_palette(SampleType type, std::span<const uint8_t> raw, uint64_t count) {
  if ((type != SampleType::f32 && type != SampleType::f64) || count == 0) return {};
  const uint64_t limit = std::min<uint64_t>(kRankMaxPalette, count / kRankMinRepeat);
  return type == SampleType::f32 ? palette_of<uint32_t>(raw, count, limit) : palette_of<uint64_t>(raw, count, limit);
}

RankBody rank_body(SampleType type, std::span<const uint8_t> raw, uint64_t count, const std::vector<uint64_t>& palette) {
  RankBody b;
  if (palette.empty() || count == 0) return b;
  // Indices first, so that they sit aligned to their width (LZMA2's position bits), then the
  // palette.
  if (type == SampleType::f32) write_indices<uint32_t>(raw, count, palette, b.bytes);
  else write_indices<uint64_t>(raw, count, palette, b.bytes);
  ByteWriter pw;
  for (std::size_t i = 0; i < palette.size(); ++i) pw.varint(i == 0 ? palette[0] : palette[i] - palette[i - 1] - 1);
  b.bytes.insert(b.bytes.end(), pw.bytes().begin(), pw.bytes().end());
  b.palette_count = palette.size();
  b.palette_bytes = pw.size();
  b.index_width = index_width(palette.size());
  return b;
}

std::vector<uint8_t> rank_encode(const RankBody& body, uint8_t inner, int level, int variant) {
  if (body.palette_count == 0) return {};
  std::vector<uint8_t> stream;
  if (inner == static_cast<uint8_t>(SampleCodec::zstd)) stream = zstd_compress(body.bytes, level);
  else if (inner == static_cast<uint8_t>(SampleCodec::lzma)) stream = lzma_compress(body.bytes, body.index_width, level, variant);
  else return {};
  if (stream.empty()) return {};
  ByteWriter b;
  b.u8(inner);
  b.varint(body.palette_count);
  b.varint(body.palette_bytes);
  b.raw(stream.data(), stream.size());
  return std::move(b.bytes());
}

Status rank_decode(SampleType type, std::span<const uint8_t> payload, uint64_t count, std::vector<uint8_t>& raw) {
  if (type != SampleType::f32 && type != SampleType::f64)
    return {Error::corrupt_data, "rank sample codec on a page of integer samples"};
  if (count == 0) return {Error::corrupt_data, "rank sample codec on a page without retained samples"};
  ByteReader r(payload);
  const uint8_t inner = r.u8();
  const uint64_t pcount = r.varint();
  const uint64_t pbytes = r.varint();
  if (!r.ok())
    return r.pos() >= payload.size()
               ? Status{Error::truncated, "rank payload ends inside its header"}
               : Status{Error::corrupt_data, "rank payload header holds a varint that is not in shortest form"};
  if (inner != static_cast<uint8_t>(SampleCodec::zstd) && inner != static_cast<uint8_t>(SampleCodec::lzma))
    return {Error::corrupt_data, "rank payload's inner codec " + std::to_string(inner) + " is not 2 (zstd) or 4 (lzma)"};
  if (pcount == 0 || pcount > count)
    return {Error::corrupt_data, "rank palette of " + std::to_string(pcount) + " values for " + std::to_string(count) +
                                     " retained samples"};
  const std::size_t key_bytes = type == SampleType::f32 ? 5 : 10;  // the longest varint of a key
  if (pbytes < pcount || pbytes > pcount * key_bytes)
    return {Error::corrupt_data, "rank palette of " + std::to_string(pcount) + " values cannot take " +
                                     std::to_string(pbytes) + " bytes"};
  // pcount <= count: at most count x 14 bytes, within a page of retained samples.
  const uint64_t total = pbytes + count * index_width(pcount);
  std::vector<uint8_t> body;
  const std::span<const uint8_t> stream = payload.subspan(r.pos());
  MDT_RETURN_IF_ERROR(inner == static_cast<uint8_t>(SampleCodec::zstd) ? zstd_decompress(stream, total, body)
                                                                       : lzma_decompress(stream, total, body));
  return type == SampleType::f32 ? rebuild<uint32_t>(body, pcount, count, raw)
                                 : rebuild<uint64_t>(body, pcount, count, raw);
}

}  // namespace mdt::detail
