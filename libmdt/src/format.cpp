// The .mdt v1 byte layout: header, records, checksums, page back ends (spec §3-§7).
#include "internal/format.hpp"

#include <zlib.h>
#include <algorithm>
#include <lzma.h>
#include <zstd.h>

#include <cmath>
#include <limits>

namespace mdt::detail {

uint32_t crc32(std::span<const uint8_t> bytes) noexcept {
  uLong c = ::crc32(0L, Z_NULL, 0);
  std::size_t off = 0;
  while (off < bytes.size()) {
    const std::size_t n = std::min<std::size_t>(bytes.size() - off, 1u << 30);
    c = ::crc32(c, bytes.data() + off, static_cast<uInt>(n));
    off += n;
  }
  return static_cast<uint32_t>(c);
}

void write_header(ByteWriter& w, const Header& h) {
  const std::size_t start = w.size();
  w.raw(kMagic.data(), kMagic.size());
  w.u16(h.version);
  w.u16(static_cast<uint16_t>(kHeaderSize));
  w.u32(h.flags);
  w.u8(static_cast<uint8_t>(h.rank));
  w.u8(static_cast<uint8_t>(h.type));
  w.u8(static_cast<uint8_t>(h.model));
  w.u8(static_cast<uint8_t>(h.convention));
  w.u8(static_cast<uint8_t>(h.inner_product));
  w.u8(static_cast<uint8_t>(h.coef_type));
  w.u8(static_cast<uint8_t>(h.root_height));
  w.u8(static_cast<uint8_t>(h.record_height));
  w.u8(static_cast<uint8_t>(h.page_height));
  w.u8(static_cast<uint8_t>(h.prune_height));
  w.zeros(6);
  for (int j = 0; j < kMaxDims; ++j) w.u64(h.dims[j]);
  for (int j = 0; j < kMaxDims; ++j) w.f64(h.spacing[j]);
  w.f64(h.norm_q);
  w.f64(h.error);
  w.f64(h.eps);
  w.f64(h.sigma);
  w.f64(h.min);
  w.f64(h.max);
  w.f64(h.mean);
  w.u64(h.top_nodes);
  w.u64(h.pages);
  w.u64(h.section_table_offset);
  w.u32(h.section_count);
  w.zeros(8);
  const uint32_t c = crc32(std::span<const uint8_t>(w.bytes().data() + start, kHeaderSize - 4));
  w.u32(c);
}

namespace {
bool valid_type(uint8_t t) { return t >= 1 && t <= 8; }
std::string num(uint64_t v) { return std::to_string(v); }
}  // namespace

Status read_header(std::span<const uint8_t> bytes, const DecodeLimits& limits, Header& h) {
  if (bytes.size() < kMagic.size() || std::memcmp(bytes.data(), kMagic.data(), kMagic.size()) != 0)
    return {Error::bad_magic, "the file does not start with the .mdt magic"};
  if (bytes.size() < kHeaderSize)
    return {Error::truncated, "header needs " + num(kHeaderSize) + " bytes but the file has " +
                                  num(bytes.size())};
  ByteReader r(bytes.subspan(0, kHeaderSize));
  r.take(8);
  h.version = r.u16();
  const uint16_t header_size = r.u16();
  if (h.version == 0 || h.version > kFormatVersion)
    return {Error::unsupported_version,
            "format version " + num(h.version) + " (this library reads 1.." + num(kFormatVersion) + ")"};
  if (header_size != kHeaderSize)
    return {Error::corrupt_data, "header size " + num(header_size) + " is not " + num(kHeaderSize)};
  const uint32_t stored_crc = [&] {
    uint32_t v;
    std::memcpy(&v, bytes.data() + kHeaderSize - 4, 4);
    return v;
  }();
  if (limits.verify_checksums && crc32(bytes.subspan(0, kHeaderSize - 4)) != stored_crc)
    return {Error::checksum_mismatch, "header checksum does not match"};
  h.flags = r.u32();
  if (h.flags & ~(kHeaderFlagImportance | (h.version >= 2 ? kHeaderFlagCentred | kHeaderFlagLimited : 0u)))
    return {Error::reserved_bits, "reserved header flag bits are set"};
  h.rank = r.u8();
  const uint8_t type = r.u8(), model = r.u8(), conv = r.u8(), ip = r.u8(), ct = r.u8();
  h.root_height = r.u8();
  h.record_height = r.u8();
  h.page_height = r.u8();
  h.prune_height = r.u8();
  for (int i = 0; i < 6; ++i)
    if (r.u8() != 0) return {Error::reserved_bits, "reserved header bytes 26..31 are not zero"};
  if (h.rank < 1 || h.rank > kMaxDims) return {Error::corrupt_data, "rank " + num(h.rank) + " is not 1..8"};
  if (!valid_type(type)) return {Error::corrupt_data, "unknown sample type " + num(type)};
  if (model > 2) return {Error::corrupt_data, "unknown model " + num(model)};
  if (conv > 1 || conv != static_cast<uint8_t>(model_convention(static_cast<Model>(model))))
    return {Error::corrupt_data, "convention " + num(conv) + " does not match the model"};
  if (ip > 1) return {Error::corrupt_data, "unknown inner product " + num(ip)};
  h.type = static_cast<SampleType>(type);
  h.model = static_cast<Model>(model);
  h.convention = static_cast<Convention>(conv);
  h.inner_product = static_cast<InnerProduct>(ip);
  if (!valid_type(ct) || static_cast<SampleType>(ct) != coefficient_type(h.model, h.type))
    return {Error::corrupt_data, "coefficient type " + num(ct) + " does not match model and sample type"};
  h.coef_type = static_cast<SampleType>(ct);
  if (h.root_height < 1 || h.root_height > 32)
    return {Error::corrupt_data, "root height " + num(h.root_height) + " is out of range"};
  if (h.page_height < 1 || h.page_height > h.root_height || h.record_height < 1 ||
      h.record_height > h.page_height)
    return {Error::corrupt_data, "heights must satisfy 1 <= record " + num(h.record_height) +
                                     " <= page " + num(h.page_height) + " <= root " + num(h.root_height)};
  if (h.prune_height < 1 || h.prune_height > 2)
    return {Error::corrupt_data, "prune height " + num(h.prune_height) + " is not 1 or 2"};
  uint64_t total = 1;
  for (int j = 0; j < kMaxDims; ++j) {
    h.dims[j] = r.u64();
    if (j < h.rank) {
      if (h.dims[j] == 0) return {Error::corrupt_data, "extent of axis " + num(j) + " is zero"};
      if (h.dims[j] > limits.max_extent)
        return {Error::limit_exceeded, "extent " + num(h.dims[j]) + " of axis " + num(j) +
                                           " exceeds the limit " + num(limits.max_extent)};
      if (total > std::numeric_limits<uint64_t>::max() / h.dims[j])
        return {Error::size_overflow, "the product of the extents overflows 64 bits"};
      total *= h.dims[j];
    } else if (h.dims[j] != 0) {
      return {Error::reserved_bits, "extent of unused axis " + num(j) + " is not zero"};
    }
  }
  if (total > limits.max_samples)
    return {Error::limit_exceeded, num(total) + " samples exceed the limit " + num(limits.max_samples)};
  for (int j = 0; j < kMaxDims; ++j) {
    h.spacing[j] = r.f64();
    if (j < h.rank && !(h.spacing[j] > 0 && std::isfinite(h.spacing[j])))
      return {Error::corrupt_data, "spacing of axis " + num(j) + " is not positive and finite"};
    if (j >= h.rank && h.spacing[j] != 0) return {Error::reserved_bits, "spacing of unused axis is not zero"};
  }
  h.norm_q = r.f64();
  h.error = r.f64();
  h.eps = r.f64();
  h.sigma = r.f64();
  h.min = r.f64();
  h.max = r.f64();
  h.mean = r.f64();
  if (!(h.norm_q >= 1)) return {Error::corrupt_data, "norm exponent is below 1 or NaN"};
  if (!(h.error >= 0 && std::isfinite(h.error)) || !(h.eps >= 0 && std::isfinite(h.eps)) ||
      !(h.sigma >= 0 && std::isfinite(h.sigma)) || !std::isfinite(h.min) || !std::isfinite(h.max) ||
      !std::isfinite(h.mean))
    return {Error::corrupt_data, "a statistic in the header is negative, NaN or infinite"};
  // The statistics describe one volume (values within rounding of the encoder's): Min <= Mean
  // <= Max, a population Sigma at most half the range, and Error_Bound = Error_Threshold x
  // Sigma (§5). A file that breaks them was altered, and a decoder's coarser cuts (B = t' x
  // Sigma) or a renderer's ranges would silently follow the altered values.
  {
    const double scale = std::max(std::fabs(h.min), std::fabs(h.max));
    const double slack = 1e-9 * scale;
    if (!(h.min <= h.max)) return {Error::corrupt_data, "the header's Min is above its Max"};
    if (h.mean < h.min - slack || h.mean > h.max + slack)
      return {Error::corrupt_data, "the header's Mean lies outside [Min, Max]"};
    if (h.sigma > 0.5 * (h.max - h.min) * (1 + 1e-9) + slack)
      return {Error::corrupt_data, "the header's Sigma exceeds half the range Max - Min"};
    const double want = h.error * h.sigma;
    if (!(std::fabs(h.eps - want) <= 1e-9 * std::max(h.eps, want)))
      return {Error::corrupt_data, "the header's Error_Bound is not Error_Threshold x Sigma"};
  }
  h.top_nodes = r.u64();
  h.pages = r.u64();
  h.section_table_offset = r.u64();
  h.section_count = r.u32();
  if (r.u64() != 0) return {Error::reserved_bits, "reserved header bytes 244..251 are not zero"};
  if (h.top_nodes == 0) return {Error::corrupt_data, "the tree has no root record"};
  if (h.top_nodes > limits.max_nodes)
    return {Error::limit_exceeded, num(h.top_nodes) + " top records exceed the limit " + num(limits.max_nodes)};
  if (h.pages > limits.max_pages)
    return {Error::limit_exceeded, num(h.pages) + " pages exceed the limit " + num(limits.max_pages)};
  if (h.section_count < 3 || h.section_count > 64)
    return {Error::corrupt_data, "section count " + num(h.section_count) + " is not 3..64"};
  return Status::ok();
}

SampleType coefficient_type(Model m, SampleType data) noexcept {
  if (m == Model::voxel_mean && sample_size(data) < 4) return data;
  return SampleType::f32;
}

namespace {
// The strings of the SPACE_FRAME, METADATA and AXES sections: a u32 length, then the bytes.
void put_string32(ByteWriter& w, const std::string& t) {
  w.u32(static_cast<uint32_t>(t.size()));
  for (char c : t) w.u8(static_cast<uint8_t>(c));
}
bool get_string32(ByteReader& r, std::string& t) {
  const uint32_t len = r.u32();
  const auto b = r.take(len);
  t.assign(b.begin(), b.end());
  return r.ok();
}
}  // namespace

std::vector<uint8_t> write_space_frame(const SpaceFrame& f) {
  ByteWriter w;
  uint8_t mask = 0;
  for (std::size_t j = 0; j < f.directions.size(); ++j)
    if (!f.directions[j].empty()) mask = static_cast<uint8_t>(mask | (1u << j));
  w.u8(static_cast<uint8_t>(f.dimension));
  w.u8(static_cast<uint8_t>((f.origin.empty() ? 0 : 1) | (f.measurement_frame.empty() ? 0 : 2) |
                            (f.units.empty() ? 0 : 4)));
  w.u8(mask);
  w.u8(static_cast<uint8_t>(f.space.size()));
  for (char c : f.space) w.u8(static_cast<uint8_t>(c));
  for (double x : f.origin) w.f64(x);
  for (const auto& d : f.directions)
    for (double x : d) w.f64(x);
  for (const auto& m : f.measurement_frame)
    for (double x : m) w.f64(x);
  for (const auto& u : f.units) put_string32(w, u);
  return std::move(w.bytes());
}

Status read_space_frame(std::span<const uint8_t> bytes, int rank, SpaceFrame& out) {
  ByteReader r(bytes);
  SpaceFrame f;
  f.dimension = r.u8();
  const uint8_t flags = r.u8();
  const uint8_t mask = r.u8();
  const uint8_t name_len = r.u8();
  const auto name = r.take(name_len);
  if (!r.ok()) return {Error::corrupt_data, "space frame section is truncated"};
  if (flags & ~7u) return {Error::reserved_bits, "reserved space frame flag bits are set"};
  if (rank < 8 && (mask >> rank) != 0) return {Error::reserved_bits, "space frame names directions of axes the volume does not have"};
  f.space.assign(name.begin(), name.end());
  const auto s = static_cast<std::size_t>(f.dimension);
  if (s < 1 || s > static_cast<std::size_t>(kMaxDims)) return {Error::corrupt_data, "space frame dimension " + std::to_string(s) + " is not 1..8"};
  if (flags & 1) {
    f.origin.resize(s);
    for (auto& x : f.origin) x = r.f64();
  }
  f.directions.resize(static_cast<std::size_t>(rank));
  for (int j = 0; j < rank; ++j) {
    if (!((mask >> j) & 1)) continue;
    auto& d = f.directions[static_cast<std::size_t>(j)];
    d.resize(s);
    for (auto& x : d) x = r.f64();
  }
  if (flags & 2) {
    f.measurement_frame.assign(s, std::vector<double>(s));
    for (auto& m : f.measurement_frame)
      for (auto& x : m) x = r.f64();
  }
  if (flags & 4) {
    f.units.resize(s);
    for (auto& u : f.units)
      if (!get_string32(r, u)) return {Error::corrupt_data, "space frame section is truncated"};
  }
  if (!r.ok()) return {Error::corrupt_data, "space frame section is truncated"};
  if (r.remaining() != 0) return {Error::corrupt_data, "space frame section has " + std::to_string(r.remaining()) + " bytes after its last field"};
  if (auto st = check_space_frame(f, rank); !st) return {Error::corrupt_data, st.message()};
  out = std::move(f);
  return Status::ok();
}

std::vector<uint8_t> write_metadata(const std::vector<std::pair<std::string, std::string>>& m) {
  ByteWriter w;
  w.u32(static_cast<uint32_t>(m.size()));
  for (const auto& [k, v] : m) {
    put_string32(w, k);
    put_string32(w, v);
  }
  return std::move(w.bytes());
}

Status read_metadata(std::span<const uint8_t> bytes, std::vector<std::pair<std::string, std::string>>& out) {
  ByteReader r(bytes);
  const uint32_t n = r.u32();
  if (!r.ok()) return {Error::corrupt_data, "metadata section is truncated"};
  if (n > bytes.size() / 8) return {Error::corrupt_data, "metadata section declares " + std::to_string(n) + " entries, more than its bytes hold"};
  std::vector<std::pair<std::string, std::string>> m(n);
  for (auto& [k, v] : m)
    if (!get_string32(r, k) || !get_string32(r, v)) return {Error::corrupt_data, "metadata section is truncated"};
  if (r.remaining() != 0) return {Error::corrupt_data, "metadata section has " + std::to_string(r.remaining()) + " bytes after its last entry"};
  if (auto st = check_metadata(m); !st) return {Error::corrupt_data, st.message()};
  out = std::move(m);
  return Status::ok();
}

std::vector<uint8_t> write_axes(const std::vector<AxisInfo>& axes) {
  ByteWriter w;
  w.u8(static_cast<uint8_t>(axes.size()));
  for (const AxisInfo& a : axes)
    for (const std::string* t : {&a.kind, &a.label, &a.unit, &a.center}) put_string32(w, *t);
  // Extension (mdt-format §6.5): per-axis mins and thicknesses, only when one is given.
  const bool mins = std::any_of(axes.begin(), axes.end(), [](const AxisInfo& a) { return a.min.has_value(); });
  const bool thick = std::any_of(axes.begin(), axes.end(), [](const AxisInfo& a) { return a.thickness.has_value(); });
  if (mins || thick) {
    w.u8(static_cast<uint8_t>((mins ? 1 : 0) | (thick ? 2 : 0)));
    const double none = std::numeric_limits<double>::quiet_NaN();
    if (mins)
      for (const AxisInfo& a : axes) w.f64(a.min.value_or(none));
    if (thick)
      for (const AxisInfo& a : axes) w.f64(a.thickness.value_or(none));
  }
  return std::move(w.bytes());
}

Status read_axes(std::span<const uint8_t> bytes, int rank, std::vector<AxisInfo>& out) {
  ByteReader r(bytes);
  const uint8_t n = r.u8();
  if (!r.ok()) return {Error::corrupt_data, "axes section is truncated"};
  if (n != rank) return {Error::corrupt_data, "axes section describes " + std::to_string(n) + " axes of a rank " + std::to_string(rank) + " file"};
  std::vector<AxisInfo> axes(n);
  for (AxisInfo& a : axes)
    for (std::string* t : {&a.kind, &a.label, &a.unit, &a.center})
      if (!get_string32(r, *t)) return {Error::corrupt_data, "axes section is truncated"};
  if (r.remaining() != 0) {
    const uint8_t ext = r.u8();
    if (ext == 0 || (ext & ~3u)) return {Error::reserved_bits, "axes section extension flags " + std::to_string(ext) + " are zero or reserved"};
    for (int bit = 0; bit < 2; ++bit) {
      if (!((ext >> bit) & 1)) continue;
      for (AxisInfo& a : axes) {
        const double x = r.f64();
        if (std::isnan(x)) continue;  // not given for this axis
        (bit == 0 ? a.min : a.thickness) = x;
      }
    }
    if (!r.ok()) return {Error::corrupt_data, "axes section is truncated"};
    if (r.remaining() != 0) return {Error::corrupt_data, "axes section has " + std::to_string(r.remaining()) + " bytes after its last field"};
  }
  if (auto st = check_axis_info(axes, rank); !st) return {Error::corrupt_data, st.message()};
  out = std::move(axes);
  return Status::ok();
}

std::vector<uint8_t> write_sample_info(const SampleInfo& s) {
  ByteWriter w;
  put_string32(w, s.units);
  put_string32(w, s.content);
  w.u8(static_cast<uint8_t>((s.old_min ? 1 : 0) | (s.old_max ? 2 : 0)));
  if (s.old_min) w.f64(*s.old_min);
  if (s.old_max) w.f64(*s.old_max);
  return std::move(w.bytes());
}

Status read_sample_info(std::span<const uint8_t> bytes, SampleInfo& out) {
  ByteReader r(bytes);
  SampleInfo s;
  if (!get_string32(r, s.units) || !get_string32(r, s.content)) return {Error::corrupt_data, "sample info section is truncated"};
  const uint8_t flags = r.u8();
  if (!r.ok()) return {Error::corrupt_data, "sample info section is truncated"};
  if (flags & ~3u) return {Error::reserved_bits, "reserved sample info flag bits are set"};
  if (flags & 1) s.old_min = r.f64();
  if (flags & 2) s.old_max = r.f64();
  if (!r.ok()) return {Error::corrupt_data, "sample info section is truncated"};
  if (r.remaining() != 0) return {Error::corrupt_data, "sample info section has " + std::to_string(r.remaining()) + " bytes after its last field"};
  if (s.empty()) return {Error::corrupt_data, "sample info section says nothing (an encoder writes none then)"};
  if (auto st = check_sample_info(s); !st) return {Error::corrupt_data, st.message()};
  out = std::move(s);
  return Status::ok();
}

std::size_t record_size(const Header& h) {
  return 12 + static_cast<std::size_t>(coefficient_count(h.model, h.rank)) * sample_size(h.coef_type);
}

void write_coefficients(ByteWriter& w, const Header& h, const double* coef) {
  const int n = coefficient_count(h.model, h.rank);
  for (int i = 0; i < n; ++i) {
    const double v = quantize_coefficient(h.coef_type, coef[i]);
    switch (h.coef_type) {
      case SampleType::u8: w.u8(static_cast<uint8_t>(v)); break;
      case SampleType::i8: w.u8(static_cast<uint8_t>(static_cast<int8_t>(v))); break;
      case SampleType::u16: w.u16(static_cast<uint16_t>(v)); break;
      case SampleType::i16: w.u16(static_cast<uint16_t>(static_cast<int16_t>(v))); break;
      default: w.f32(static_cast<float>(v)); break;
    }
  }
}

bool read_coefficients(ByteReader& rd, const Header& h, double* coef) {
  const int n = coefficient_count(h.model, h.rank);
  for (int i = 0; i < n; ++i) {
    switch (h.coef_type) {
      case SampleType::u8: coef[i] = rd.u8(); break;
      case SampleType::i8: coef[i] = static_cast<int8_t>(rd.u8()); break;
      case SampleType::u16: coef[i] = rd.u16(); break;
      case SampleType::i16: coef[i] = static_cast<int16_t>(rd.u16()); break;
      default: coef[i] = static_cast<double>(rd.f32()); break;
    }
  }
  return rd.ok();
}

void write_record(ByteWriter& w, const Header& h, const Record& r) {
  w.u32(r.first_child);
  w.u8(r.branch);
  w.u8(r.flags);
  w.u8(r.importance);
  w.u8(0);
  w.f32(r.error);
  write_coefficients(w, h, r.coef.data());
}

bool read_record(ByteReader& rd, const Header& h, Record& r) {
  r.first_child = rd.u32();
  r.branch = rd.u8();
  r.flags = rd.u8();
  r.importance = rd.u8();
  const uint8_t reserved = rd.u8();
  r.error = rd.f32();
  r.coef.resize(static_cast<std::size_t>(coefficient_count(h.model, h.rank)));
  (void)reserved;
  return read_coefficients(rd, h, r.coef.data());
}

Status zlib_inflate(std::span<const uint8_t> in, std::size_t expected, std::vector<uint8_t>& out) {
  // Deflate expands at most 1032:1 (RFC 1951 maximal run coding), so a declared size beyond
  // that is damage; refusing it first keeps a few hostile bytes from costing a large buffer.
  if (expected / 1032 > in.size() + 64)
    return {Error::corrupt_data, "zlib stream of " + num(in.size()) + " bytes cannot inflate to " + num(expected)};
  out.resize(expected);
  uLongf len = static_cast<uLongf>(expected);
  uLong used = static_cast<uLong>(in.size());
  const int rc = ::uncompress2(out.data(), &len, in.data(), &used);
  if (rc != Z_OK) return {Error::corrupt_data, std::string("zlib stream is invalid (") + zError(rc) + ")"};
  if (len != expected)
    return {Error::corrupt_data, "zlib stream inflates to " + num(len) + " bytes, expected " + num(expected)};
  if (used != in.size())
    return {Error::corrupt_data, num(in.size() - used) + " bytes follow the end of a zlib stream"};
  return Status::ok();
}

std::vector<uint8_t> zlib_deflate(std::span<const uint8_t> in, int level) {
  uLongf cap = ::compressBound(static_cast<uLong>(in.size()));
  std::vector<uint8_t> out(cap);
  ::compress2(out.data(), &cap, in.data(), static_cast<uLong>(in.size()), level);
  out.resize(cap);
  return out;
}

Status zstd_decompress(std::span<const uint8_t> in, std::size_t expected, std::vector<uint8_t>& out) {
  // Frames written by this library declare their content size; check it before allocating.
  const unsigned long long declared = ZSTD_getFrameContentSize(in.data(), in.size());
  if (declared == ZSTD_CONTENTSIZE_ERROR) return {Error::corrupt_data, "zstd frame header is invalid"};
  // Spec §10: a frame must declare its content size (every encoder of this library writes it),
  // so that a hostile frame cannot make a decoder allocate a size it never checked.
  if (declared == ZSTD_CONTENTSIZE_UNKNOWN)
    return {Error::corrupt_data, "zstd frame does not declare its content size (expected " + num(expected) + " bytes)"};
  if (declared != expected)
    return {Error::corrupt_data, "zstd frame declares " + num(declared) + " bytes, expected " + num(expected)};
  out.resize(expected);
  const std::size_t rc = ZSTD_decompress(out.data(), expected, in.data(), in.size());
  if (ZSTD_isError(rc)) return {Error::corrupt_data, std::string("zstd frame is invalid (") + ZSTD_getErrorName(rc) + ")"};
  if (rc != expected)
    return {Error::corrupt_data, "zstd frame decompresses to " + num(rc) + " bytes, expected " + num(expected)};
  return Status::ok();
}

std::vector<uint8_t> zstd_compress(std::span<const uint8_t> in, int level) {
  std::vector<uint8_t> out(ZSTD_compressBound(in.size()));
  const std::size_t n = ZSTD_compress(out.data(), out.size(), in.data(), in.size(), level);
  out.resize(ZSTD_isError(n) ? 0 : n);
  return out;
}

// LZMA2 raw stream (format-spec §7.3, codec 4). The decoder needs only the dictionary size,
// which both sides derive from the raw size; lc/lp/pb travel in the stream's chunk headers.
uint32_t lzma_dict_size(std::size_t raw_size) {
  uint32_t d = 4096;
  while (d < raw_size && d < (uint32_t{1} << 26)) d <<= 1;
  return d;
}

Status lzma_decompress(std::span<const uint8_t> in, std::size_t expected, std::vector<uint8_t>& out) {
  lzma_options_lzma opt{};
  if (lzma_lzma_preset(&opt, 0)) return {Error::unsupported, "liblzma has no preset 0"};
  opt.dict_size = lzma_dict_size(expected);
  const lzma_filter filters[2] = {{LZMA_FILTER_LZMA2, &opt}, {LZMA_VLI_UNKNOWN, nullptr}};
  // Streamed into a buffer that grows with the output, so a damaged stream cannot make a
  // short payload cost its whole declared size before failing.
  lzma_stream st = LZMA_STREAM_INIT;
  if (lzma_raw_decoder(&st, filters) != LZMA_OK) return {Error::corrupt_data, "lzma decoder cannot start"};
  struct End { lzma_stream* s; ~End() { lzma_end(s); } } end{&st};
  out.resize(std::min<std::size_t>(expected, 4 * in.size() + 65536));
  st.next_in = in.data();
  st.avail_in = in.size();
  st.next_out = out.data();
  st.avail_out = out.size();
  lzma_ret rc = LZMA_OK;
  for (;;) {
    rc = lzma_code(&st, LZMA_FINISH);
    if (rc != LZMA_OK) break;
    if (st.avail_out == 0) {
      if (out.size() >= expected) {  // full: the stream must end now, with nothing after it
        uint8_t extra = 0;
        st.next_out = &extra;
        st.avail_out = 1;
        rc = lzma_code(&st, LZMA_FINISH);
        if (rc == LZMA_STREAM_END && st.avail_out == 1) break;
        return {Error::corrupt_data, "lzma stream decodes to more than " + num(expected) + " bytes"};
      }
      const std::size_t done = out.size();
      out.resize(std::min(expected, 2 * done));
      st.next_out = out.data() + done;
      st.avail_out = out.size() - done;
    } else if (st.avail_in == 0) {
      rc = LZMA_BUF_ERROR;
      break;
    }
  }
  if (rc != LZMA_STREAM_END)
    return {Error::corrupt_data, rc == LZMA_MEM_ERROR ? std::string("lzma decoder is out of memory")
                                                      : std::string("lzma stream is invalid or ends early")};
  if (st.total_out != expected)
    return {Error::corrupt_data, "lzma stream decodes to " + num(st.total_out) + " bytes, expected " + num(expected)};
  if (st.avail_in != 0) return {Error::corrupt_data, "lzma stream has trailing bytes"};
  return Status::ok();
}

namespace {
// LZMA2 settings by sample width: the default first, then the variants an encoder may also
// try. Literal context bits (lc), bytes: 3 suits smooth and piecewise-constant data, 4 noisy
// scans (1-1.5 % smaller on ironProt, neghip, HeadMRVolume whole), 2 small pages of few values
// (bolt's orthants: up to 0.9 %); a shorter nice_len (96) changes the optimal parse, up to
// 2 % either way on such pages. 16-bit samples: the high byte's context (lc 1) is 0.5-0.8 %
// smaller on CT (headsq_quarter). Wider samples keep lc 0: their low bytes are noise.
struct LcList {
  int n;
  uint32_t lc[5];
  uint32_t nice[5];  // 0: the preset's
};
LcList lc_list(std::size_t sample_bytes) {
  if (sample_bytes == 1) return {5, {3, 4, 2, 3, 2}, {0, 0, 0, 96, 96}};
  if (sample_bytes == 2) return {2, {0, 1}, {0, 0}};
  return {1, {0}, {0}};
}
}  // namespace

int lzma_variants(std::size_t sample_bytes) { return lc_list(sample_bytes).n - 1; }

std::vector<uint8_t> lzma_compress(std::span<const uint8_t> in, std::size_t sample_bytes, int preset, int variant) {
  // The dictionary is sized by the page, so presets 7-9 would equal 6: they select xz's
  // extreme variants (6e for 9, 5e for 8, 4e for 7) instead, 0.5-1 % smaller and slower.
  const LcList lcs = lc_list(sample_bytes);
  if (variant < 0 || variant >= lcs.n) return {};
  lzma_options_lzma opt{};
  const uint32_t p = preset >= 7 ? static_cast<uint32_t>(preset - 3) | LZMA_PRESET_EXTREME : static_cast<uint32_t>(preset);
  if (lzma_lzma_preset(&opt, p)) return {};
  opt.dict_size = lzma_dict_size(in.size());
  // Position bits follow the sample width (as xz's --lzma2=lp=,pb= advice for aligned data).
  const uint32_t align = sample_bytes >= 4 ? 2 : (sample_bytes == 2 ? 1 : 0);
  opt.pb = align;
  opt.lp = align;
  opt.lc = lcs.lc[variant];
  if (lcs.nice[variant] != 0) opt.nice_len = lcs.nice[variant];
  const lzma_filter filters[2] = {{LZMA_FILTER_LZMA2, &opt}, {LZMA_VLI_UNKNOWN, nullptr}};
  std::vector<uint8_t> out(in.size() + in.size() / 16 + 1024);
  std::size_t pos = 0;
  if (lzma_raw_buffer_encode(filters, nullptr, in.data(), in.size(), out.data(), &pos, out.size()) != LZMA_OK)
    return {};
  out.resize(pos);
  return out;
}

}  // namespace mdt::detail
