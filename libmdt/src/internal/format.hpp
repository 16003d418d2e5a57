// Private: the .mdt v1 byte layout (format-spec/mdt-format.md) shared by the writer, the
// reader, check and traversal. Every multi-byte field is little-endian.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

#include "mdt/codec.hpp"
#include "mdt/error.hpp"
#include "mdt/tree.hpp"
#include "mdt/version.hpp"
#include "mdt/volume.hpp"

namespace mdt::detail {

#define MDT_RETURN_IF_ERROR(expr)          \
  do {                                     \
    ::mdt::Status mdt_status_ = (expr);    \
    if (!mdt_status_.is_ok()) return mdt_status_; \
  } while (0)

inline constexpr std::array<uint8_t, 8> kMagic{0x89, 'M', 'D', 'T', '\r', '\n', 0x1a, '\n'};
inline constexpr std::size_t kHeaderSize = 256;
inline constexpr std::size_t kSectionEntrySize = 32;
inline constexpr std::size_t kPageIndexEntrySize = 32;
inline constexpr std::size_t kSampleBlockHeaderSize = 16;  // version 1
// Version 2's sample block header: the codec byte and three varints of at most 5 bytes each
// (the fields are u32 values), so at most this many bytes.
inline constexpr std::size_t kSampleBlockHeaderMaxV2 = 16;

enum SectionType : uint32_t {
  kSectionTopNodes = 1,
  kSectionPageIndex = 2,
  kSectionPageData = 3,
  kSectionImportance = 16,  // optional: the importance function, text
  kSectionSpaceFrame = 17,  // optional: placement in physical space (SpaceFrame)
  kSectionMetadata = 18,    // optional: key/value metadata (Volume::metadata)
  kSectionAxes = 19,        // optional: per-axis descriptions (Volume::axes)
  kSectionSampleInfo = 20,  // optional: what the samples are (Volume::sample_info)
};
inline constexpr uint32_t kSectionFlagOptional = 1;

inline constexpr uint8_t kRecordLeaf = 1;
inline constexpr uint32_t kHeaderFlagImportance = 1;
inline constexpr uint32_t kHeaderFlagCentred = 2;  // format version 2: centred BON lattice (§3.1)
// Format version 2: the bound holds only where the encoder was not limited (a region, a depth).
inline constexpr uint32_t kHeaderFlagLimited = 4;

uint32_t crc32(std::span<const uint8_t> bytes) noexcept;

// ---- little-endian byte writer / bounds-checked reader ----
class ByteWriter {
 public:
  std::vector<uint8_t>& bytes() { return b_; }
  std::size_t size() const { return b_.size(); }
  void u8(uint8_t v) { b_.push_back(v); }
  void u16(uint16_t v) { put(&v, 2); }
  void u32(uint32_t v) { put(&v, 4); }
  void u64(uint64_t v) { put(&v, 8); }
  void f32(float v) { put(&v, 4); }
  void f64(double v) { put(&v, 8); }
  void raw(const void* p, std::size_t n) { put(p, n); }
  // Unsigned LEB128 (format-spec §1): 7 bits per byte, least significant group first.
  void varint(uint64_t v) {
    while (v >= 0x80) { b_.push_back(static_cast<uint8_t>(v | 0x80)); v >>= 7; }
    b_.push_back(static_cast<uint8_t>(v));
  }
  void zeros(std::size_t n) { b_.insert(b_.end(), n, 0); }
  void patch_u32(std::size_t at, uint32_t v) { std::memcpy(b_.data() + at, &v, 4); }
  void patch_u64(std::size_t at, uint64_t v) { std::memcpy(b_.data() + at, &v, 8); }

 private:
  void put(const void* p, std::size_t n) {
    if (n == 0) return;
    const std::size_t at = b_.size();
    b_.resize(at + n);
    std::memcpy(b_.data() + at, p, n);
  }
  std::vector<uint8_t> b_;
};

class ByteReader {
 public:
  explicit ByteReader(std::span<const uint8_t> b) : b_(b) {}
  bool ok() const { return ok_; }
  std::size_t pos() const { return pos_; }
  std::size_t remaining() const { return b_.size() - pos_; }
  uint8_t u8() { uint8_t v = 0; get(&v, 1); return v; }
  uint16_t u16() { uint16_t v = 0; get(&v, 2); return v; }
  uint32_t u32() { uint32_t v = 0; get(&v, 4); return v; }
  uint64_t u64() { uint64_t v = 0; get(&v, 8); return v; }
  float f32() { float v = 0; get(&v, 4); return v; }
  double f64() { double v = 0; get(&v, 8); return v; }
  // Unsigned LEB128 in its shortest form: at most 10 bytes, the 10th 0 or 1, and no final
  // zero group after the first byte (a longer spelling of the same value). Anything else,
  // or the end of the bytes, clears ok() and returns 0.
  uint64_t varint() {
    uint64_t v = 0;
    for (int i = 0; i < 10 && ok_; ++i) {
      if (pos_ >= b_.size()) break;
      const uint8_t b = b_[pos_++];
      if ((i == 9 && b > 1) || (i > 0 && b == 0)) break;
      v |= static_cast<uint64_t>(b & 0x7f) << (7 * i);
      if (!(b & 0x80)) return v;
    }
    ok_ = false;
    return 0;
  }
  std::span<const uint8_t> take(std::size_t n) {
    if (!ok_ || n > remaining()) { ok_ = false; return {}; }
    auto s = b_.subspan(pos_, n);
    pos_ += n;
    return s;
  }

 private:
  void get(void* p, std::size_t n) {
    if (!ok_ || n > remaining()) { ok_ = false; std::memset(p, 0, n); return; }
    std::memcpy(p, b_.data() + pos_, n);
    pos_ += n;
  }
  std::span<const uint8_t> b_;
  std::size_t pos_ = 0;
  bool ok_ = true;
};

// ---- header ----
struct Header {
  uint16_t version = 1;
  uint32_t flags = 0;
  int rank = 0;
  SampleType type = SampleType::u8;
  Model model = Model::voxel_mean;
  Convention convention = Convention::voxel;
  InnerProduct inner_product = InnerProduct::grid_sum;
  SampleType coef_type = SampleType::f32;
  int root_height = 0, record_height = 0, page_height = 0, prune_height = 1;
  std::array<uint64_t, kMaxDims> dims{};
  std::array<double, kMaxDims> spacing{};
  double norm_q = 2, error = 0, eps = 0, sigma = 0, min = 0, max = 0, mean = 0;
  uint64_t top_nodes = 0, pages = 0;
  uint64_t section_table_offset = 0;
  uint32_t section_count = 0;
};
void write_header(ByteWriter& w, const Header& h);
// Parses and validates a header (magic, version, CRC, reserved fields, value ranges).
Status read_header(std::span<const uint8_t> bytes, const DecodeLimits& limits, Header& h);

struct SectionEntry {
  uint32_t type = 0, flags = 0;
  uint64_t offset = 0, size = 0;
  uint32_t crc = 0;
};

struct PageIndexEntry {
  uint64_t offset = 0;  // relative to the PAGE_DATA section start
  uint32_t records_stored = 0, records_raw = 0, samples_stored = 0, record_count = 0;
  uint32_t records_crc = 0, samples_crc = 0;
};

// One full node record (heights >= H). Coefficients decoded to double.
struct Record {
  uint32_t first_child = 0;
  uint8_t branch = 0, flags = 0, importance = 255;
  float error = 0;
  std::vector<double> coef;  // N_Coef values
  bool leaf() const { return (flags & kRecordLeaf) != 0; }
};
// The SPACE_FRAME section (format-spec §6.3). The frame must pass check_space_frame.
std::vector<uint8_t> write_space_frame(const SpaceFrame& f);
// corrupt_data / reserved_bits naming what is wrong.
Status read_space_frame(std::span<const uint8_t> bytes, int rank, SpaceFrame& out);

// The METADATA section (format-spec §6.4). Entries must pass check_metadata.
std::vector<uint8_t> write_metadata(const std::vector<std::pair<std::string, std::string>>& m);
Status read_metadata(std::span<const uint8_t> bytes, std::vector<std::pair<std::string, std::string>>& out);

// The AXES section (format-spec §6.5). The entries must pass check_axis_info (non-empty).
std::vector<uint8_t> write_axes(const std::vector<AxisInfo>& axes);
Status read_axes(std::span<const uint8_t> bytes, int rank, std::vector<AxisInfo>& out);
// SAMPLE_INFO section (§6.6).
std::vector<uint8_t> write_sample_info(const SampleInfo& s);
Status read_sample_info(std::span<const uint8_t> bytes, SampleInfo& out);

std::size_t record_size(const Header& h);
void write_record(ByteWriter& w, const Header& h, const Record& r);
bool read_record(ByteReader& r, const Header& h, Record& out);
// A record's coefficient field alone (coefficient_count values of the header's coef_type,
// quantized on write): the leaf models of a page's implicit structure (format-spec §7).
void write_coefficients(ByteWriter& w, const Header& h, const double* coef);
bool read_coefficients(ByteReader& r, const Header& h, double* coef);

// Coefficient storage: the data type when it is shorter than 4 bytes (mean model only), else f32.
SampleType coefficient_type(Model m, SampleType data) noexcept;

// std::round (half away from zero) without the libm call the baseline x86-64 ISA needs (no
// SSE4.1 roundsd): a - trunc(a) is exact below 2^52, so the result is the same for every input.
inline double round_half_away(double v) noexcept {
  const double a = std::fabs(v);
  if (!(a < 4503599627370496.0)) return std::round(v);  // >= 2^52 (already integral), or NaN
  const double f = static_cast<double>(static_cast<int64_t>(a));
  return std::copysign(a - f >= 0.5 ? f + 1.0 : f, v);
}

// A coefficient rounded to sample type T: integers to nearest (ties away from zero) and
// clamped to T's range (NaN to the minimum: a hostile model can evaluate to inf - inf, a fuzz
// finding), floats clamped to +-FLT_MAX. Typed, for per-leaf loops; quantize_coefficient below
// is the same by run-time type.
template <class T>
inline T quantize_to(double v) noexcept {
  if constexpr (std::is_same_v<T, double>) {
    return v;
  } else if constexpr (std::is_same_v<T, float>) {
    constexpr double m = static_cast<double>(std::numeric_limits<float>::max());
    if (!(std::fabs(v) <= m)) return static_cast<float>(v > 0 ? m : -m);
    return static_cast<float>(v);
  } else {
    static_assert(std::is_integral_v<T> && sizeof(T) <= 4);
    constexpr double lo = static_cast<double>(std::numeric_limits<T>::min());
    constexpr double hi = static_cast<double>(std::numeric_limits<T>::max());
    double r = round_half_away(v);
    if (!(r >= lo)) r = lo;
    if (r > hi) r = hi;
    return static_cast<T>(r);
  }
}

// Rounds a coefficient to its storage type and back (what a reader will see).
inline double quantize_coefficient(SampleType t, double v) noexcept {
  switch (t) {
    case SampleType::u8: return quantize_to<uint8_t>(v);
    case SampleType::i8: return quantize_to<int8_t>(v);
    case SampleType::u16: return quantize_to<uint16_t>(v);
    case SampleType::i16: return quantize_to<int16_t>(v);
    case SampleType::u32: return quantize_to<uint32_t>(v);
    case SampleType::i32: return quantize_to<int32_t>(v);
    case SampleType::f32: return quantize_to<float>(v);
    case SampleType::f64: return v;
  }
  return v;
}

// ---- model evaluation shared by encoder and decoder (bit-identical results) ----
// Node-centred coordinate of sample p along axis j of box b.
inline double centred(Convention c, const NodeBox& b, int j, uint64_t p, bool flat) {
  if (flat) return 0.0;
  const double centre = 0.5 * (static_cast<double>(b.lo[j]) + static_cast<double>(b.hi[j]));
  return (c == Convention::voxel ? static_cast<double>(p) + 0.5 : static_cast<double>(p)) - centre;
}
// f(x) = sum_i a_i prod_{j in i} x_j
inline double eval_klinear(const double* a, int k, const double* x) {
  // Horner-like expansion by axis: fold highest axis first for a fixed operation order.
  double tmp[256];
  const int n = 1 << k;
  for (int i = 0; i < n; ++i) tmp[i] = a[i];
  for (int j = k - 1; j >= 0; --j) {
    const int half = 1 << j;
    for (int i = 0; i < half; ++i) tmp[i] = tmp[i] + tmp[i + half] * x[j];
  }
  return tmp[0];
}

// Iterates the samples of `box` owned by it (voxel: [lo,hi); cell: [lo,hi) plus hi where hi
// is the last unit of the grid — or of the page when `closed_hi` is set for that axis),
// clipped to [clip_lo, clip_hi). fn(coord array, x-centred array)
struct OwnedRange {
  std::array<uint64_t, kMaxDims> lo{}, hi{};  // half-open sample range
  bool empty() const { for (int j = 0; j < kMaxDims; ++j) if (hi[j] <= lo[j]) return true; return false; }
};
inline OwnedRange owned_samples(const BonGeometry& g, const NodeBox& b,
                                const std::array<bool, kMaxDims>* closed_hi = nullptr) {
  OwnedRange o;
  const int k = g.rank();
  for (int j = 0; j < kMaxDims; ++j) {
    if (j >= k) { o.lo[j] = 0; o.hi[j] = 1; continue; }
    o.lo[j] = b.lo[j];
    o.hi[j] = b.hi[j];
    if (g.convention() == Convention::cell) {
      if (g.sample_dims()[j] <= 1) { o.lo[j] = 0; o.hi[j] = 1; continue; }
      const bool at_end = b.hi[j] >= g.units()[j];
      if (at_end || (closed_hi && (*closed_hi)[j])) o.hi[j] = b.hi[j] + 1;
    }
  }
  return o;
}

// Decompress helpers.
Status zlib_inflate(std::span<const uint8_t> in, std::size_t expected, std::vector<uint8_t>& out);
std::vector<uint8_t> zlib_deflate(std::span<const uint8_t> in, int level);
// The zlib level for a page's record block or structure: 9, but 6 from 64 KiB on (level 9's
// long match chains took 3 s on the repetitive record blocks of a long 1-D signal, for bytes
// the lower level gives within 0.1 %), and 6 at Effort::fast.
inline int block_zlib_level(std::size_t bytes, bool fast) { return fast || bytes >= (std::size_t{1} << 16) ? 6 : 9; }
Status zstd_decompress(std::span<const uint8_t> in, std::size_t expected, std::vector<uint8_t>& out);
std::vector<uint8_t> zstd_compress(std::span<const uint8_t> in, int level);
// Highest Sample_Codec value of format-spec §7.3 (7: scaled).
constexpr uint8_t kSampleCodecMax = 7;
uint32_t lzma_dict_size(std::size_t raw_size);
Status lzma_decompress(std::span<const uint8_t> in, std::size_t expected, std::vector<uint8_t>& out);
// Raw LZMA2 at `preset` (0-9; 7-9 select xz's extreme variants), its literal context bits
// tuned to the sample width; empty on failure. `variant` > 0 picks one of
// lzma_variants(sample_bytes) other literal-context settings (a decoder needs none of this:
// lc, lp and pb travel in the stream).
std::vector<uint8_t> lzma_compress(std::span<const uint8_t> in, std::size_t sample_bytes, int preset, int variant = 0);
// How many variants lzma_compress has for this sample width beyond the default (0).
int lzma_variants(std::size_t sample_bytes);

}  // namespace mdt::detail
