// NIfTI-1 reader and writer (https://nifti.nimh.nih.gov/nifti-1/, the nifti1.h header's
// field list): single files (.nii, magic "n+1") and header/image pairs (.hdr + .img, magic
// "ni1"), either gzip-compressed, either byte order, scalar sample types. The voxel-to-world
// transform (sform, else qform) becomes Volume::frame() in RAS space.
#include <zlib.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "internal/volume_io.hpp"
#include "mdt/io.hpp"

namespace mdt {
namespace {

namespace fs = std::filesystem;

constexpr std::size_t kHeaderBytes = 348;
constexpr std::size_t kSingleFileOffset = 352;  // header + the 4-byte extension flag
constexpr const char* kRas = "right-anterior-superior";
constexpr const char* kLps = "left-posterior-superior";

// Offsets of the fields we use (nifti1.h).
enum Off : std::size_t {
  kSizeofHdr = 0, kDimInfo = 39, kDim = 40, kIntentCode = 68, kDatatype = 70, kBitpix = 72, kPixdim = 76,
  kVoxOffset = 108, kSclSlope = 112, kSclInter = 116, kXyztUnits = 123, kDescrip = 148, kQformCode = 252,
  kSformCode = 254, kQuaternB = 256, kQoffsetX = 268, kSrowX = 280, kIntentName = 328, kMagic = 344,
};

struct TypeCode {
  int16_t code;
  int16_t bits;
  SampleType type;
};
constexpr std::array<TypeCode, 8> kTypes{{{2, 8, SampleType::u8},
                                          {256, 8, SampleType::i8},
                                          {4, 16, SampleType::i16},
                                          {512, 16, SampleType::u16},
                                          {8, 32, SampleType::i32},
                                          {768, 32, SampleType::u32},
                                          {16, 32, SampleType::f32},
                                          {64, 64, SampleType::f64}}};

const char* unsupported_type_name(int code) {
  switch (code) {
    case 0: return "unknown (0)";
    case 1: return "binary (1)";
    case 32: return "complex64 (32)";
    case 128: return "RGB24 (128)";
    case 1024: return "int64 (1024)";
    case 1280: return "uint64 (1280)";
    case 1536: return "float128 (1536)";
    case 1792: return "complex128 (1792)";
    case 2048: return "complex256 (2048)";
    case 2304: return "RGBA32 (2304)";
    default: return nullptr;
  }
}

// The header's bytes with typed, byte-order-aware access.
struct Hdr {
  std::array<uint8_t, kHeaderBytes> b{};
  bool swap = false;
  template <class T>
  T get(std::size_t off) const {
    std::array<uint8_t, sizeof(T)> raw;
    std::memcpy(raw.data(), b.data() + off, sizeof(T));
    if (swap != (std::endian::native == std::endian::big)) std::reverse(raw.begin(), raw.end());
    return std::bit_cast<T>(raw);
  }
  template <class T>
  void put(std::size_t off, T v) {  // little-endian, as this library writes
    auto raw = std::bit_cast<std::array<uint8_t, sizeof(T)>>(v);
    if (std::endian::native == std::endian::big) std::reverse(raw.begin(), raw.end());
    std::memcpy(b.data() + off, raw.data(), sizeof(T));
  }
  std::string text(std::size_t off, std::size_t n) const {
    std::string s(reinterpret_cast<const char*>(b.data() + off), n);
    s.resize(std::strlen(s.c_str()));
    return s;
  }
};

bool ends_with(const std::string& s, const char* suffix) {
  const std::size_t n = std::strlen(suffix);
  if (s.size() < n) return false;
  for (std::size_t i = 0; i < n; ++i)
    if (std::tolower(static_cast<unsigned char>(s[s.size() - n + i])) != suffix[i]) return false;
  return true;
}

// Printable text of a header string (descrip, intent_name): control bytes dropped.
std::string clean(std::string s) {
  s.erase(std::remove_if(s.begin(), s.end(), [](char c) { return static_cast<unsigned char>(c) < 0x20; }), s.end());
  while (!s.empty() && s.back() == ' ') s.pop_back();
  return s;
}

std::string number(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}

const char* space_unit(int code) {
  switch (code & 7) {
    case 1: return "m";
    case 2: return "mm";
    case 3: return "um";
    default: return nullptr;
  }
}
const char* time_unit(int code) {
  switch (code & 0x38) {
    case 8: return "s";
    case 16: return "ms";
    case 24: return "us";
    case 32: return "Hz";
    case 40: return "ppm";
    case 48: return "rad/s";
    default: return nullptr;
  }
}

// The voxel-to-world frame of the spatial axes (the first min(rank, 3)), or nullopt when the
// header gives none (sform_code and qform_code 0: NIfTI's "method 1", spacing only).
Result<std::optional<SpaceFrame>> frame_of(const Hdr& h, int rank, const std::string& what) {
  const int spatial = std::min(rank, 3);
  const int16_t sform = h.get<int16_t>(kSformCode), qform = h.get<int16_t>(kQformCode);
  if (sform < 0 || sform > 4 || qform < 0 || qform > 4)
    return Status{Error::corrupt_data, what + ": sform_code " + std::to_string(sform) + " / qform_code " +
                                           std::to_string(qform) + " is not 0..4"};
  if (sform == 0 && qform == 0) return std::optional<SpaceFrame>{};
  SpaceFrame f;
  f.space = kRas;
  f.dimension = 3;
  f.origin.assign(3, 0.0);
  f.directions.assign(static_cast<std::size_t>(rank), {});
  auto finite = [&](double v, const char* field) -> Status {
    if (std::isfinite(v)) return Status::ok();
    return {Error::corrupt_data, what + ": " + field + " is not finite"};
  };
  if (sform > 0) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) {
        const double v = h.get<float>(kSrowX + static_cast<std::size_t>(16 * r + 4 * c));
        if (auto st = finite(v, "srow"); !st) return st;
        if (c == 3) f.origin[static_cast<std::size_t>(r)] = v;
        else if (c < spatial) f.directions[static_cast<std::size_t>(c)].push_back(v);
      }
    }
  } else {
    const double b = h.get<float>(kQuaternB), c = h.get<float>(kQuaternB + 4), d = h.get<float>(kQuaternB + 8);
    for (double v : {b, c, d})
      if (auto st = finite(v, "quatern_b/c/d"); !st) return st;
    double a2 = 1 - (b * b + c * c + d * d);
    double bb = b, cc = c, dd = d;
    if (a2 < 1e-7) {  // a rotation by 180 degrees: (b, c, d) is the axis; normalise it
      const double n = std::sqrt(b * b + c * c + d * d);
      if (n <= 0) return Status{Error::corrupt_data, what + ": the qform quaternion is zero"};
      bb /= n, cc /= n, dd /= n;
      a2 = 0;
    }
    const double a = std::sqrt(a2);
    const double R[3][3] = {{a * a + bb * bb - cc * cc - dd * dd, 2 * (bb * cc - a * dd), 2 * (bb * dd + a * cc)},
                            {2 * (bb * cc + a * dd), a * a + cc * cc - bb * bb - dd * dd, 2 * (cc * dd - a * bb)},
                            {2 * (bb * dd - a * cc), 2 * (cc * dd + a * bb), a * a + dd * dd - cc * cc - bb * bb}};
    double qfac = h.get<float>(kPixdim);
    qfac = qfac < 0 ? -1.0 : 1.0;  // nifti1.h: 0 is read as 1
    for (int j = 0; j < spatial; ++j) {
      double s = h.get<float>(kPixdim + static_cast<std::size_t>(4 * (j + 1)));
      if (!std::isfinite(s)) return Status{Error::corrupt_data, what + ": pixdim[" + std::to_string(j + 1) + "] is not finite"};
      s = s > 0 ? s : (s < 0 ? -s : 1.0);
      if (j == 2) s *= qfac;
      for (int r = 0; r < 3; ++r) f.directions[static_cast<std::size_t>(j)].push_back(R[r][j] * s);
    }
    for (int r = 0; r < 3; ++r) {
      const double v = h.get<float>(kQoffsetX + static_cast<std::size_t>(4 * r));
      if (auto st = finite(v, "qoffset"); !st) return st;
      f.origin[static_cast<std::size_t>(r)] = v;
    }
  }
  for (int j = 0; j < spatial; ++j) {
    const auto& d = f.directions[static_cast<std::size_t>(j)];
    if (std::all_of(d.begin(), d.end(), [](double v) { return v == 0; }))
      return Status{Error::corrupt_data, what + ": the " + std::string(sform > 0 ? "sform" : "qform") +
                                             " maps axis " + std::to_string(j) + " to a zero vector"};
  }
  if (const char* u = space_unit(h.b[kXyztUnits])) f.units.assign(3, u);
  if (auto st = check_space_frame(f, rank); !st) return Status{Error::corrupt_data, what + ": " + st.message()};
  return std::optional<SpaceFrame>{std::move(f)};
}

}  // namespace

Result<Volume> read_nifti(const std::string& path, const VolumeLimits& limits) {
  const bool pair = ends_with(path, ".hdr") || ends_with(path, ".hdr.gz");
  auto opened = internal::GzReader::open(path, path);
  if (!opened) return opened.status();
  internal::GzReader& in = opened.value();
  Hdr h;
  if (auto st = in.read(h.b.data(), kHeaderBytes, "the 348-byte NIfTI-1 header"); !st) return st;
  // sizeof_hdr tells the byte order: 348 one way or the other (540: NIfTI-2).
  const int32_t size = h.get<int32_t>(kSizeofHdr);
  if (size != 348) h.swap = true;
  const int32_t swapped = h.get<int32_t>(kSizeofHdr);
  if (size == 540 || swapped == 540)
    return {Error::unsupported, path + ": a NIfTI-2 file (540-byte header); this reader takes NIfTI-1"};
  if (size != 348 && swapped != 348)
    return {Error::parse_error, path + ": not a NIfTI-1 file (sizeof_hdr is neither 348 nor 348 byte-swapped)"};
  const std::string magic(reinterpret_cast<const char*>(h.b.data() + kMagic), 4);
  const bool single = magic == std::string("n+1\0", 4);
  if (!single && magic != std::string("ni1\0", 4))
    return {Error::parse_error, path + ": no NIfTI-1 magic (\"n+1\" or \"ni1\") at byte 344: an Analyze 7.5 header "
                                       "or not NIfTI at all"};
  if (single == pair)
    return {Error::parse_error, path + (single ? ": magic \"n+1\" (data in this file) but the name is a .hdr of a pair"
                                               : ": magic \"ni1\" (data in a separate .img) but the name is not .hdr")};

  const int16_t rank = h.get<int16_t>(kDim);
  if (rank < 1 || rank > 7) return {Error::corrupt_data, path + ": dim[0] = " + std::to_string(rank) + ", not 1..7"};
  std::vector<uint64_t> dims;
  for (int j = 1; j <= rank; ++j) {
    const int16_t n = h.get<int16_t>(kDim + static_cast<std::size_t>(2 * j));
    if (n < 1) return {Error::corrupt_data, path + ": dim[" + std::to_string(j) + "] = " + std::to_string(n) + ", not >= 1"};
    dims.push_back(static_cast<uint64_t>(n));
  }
  // Trailing extents of 1 past the third axis carry nothing (a 3-D volume stored as 4-D).
  while (dims.size() > 3 && dims.back() == 1) dims.pop_back();
  const int k = static_cast<int>(dims.size());

  const int16_t dt = h.get<int16_t>(kDatatype), bits = h.get<int16_t>(kBitpix);
  const TypeCode* tc = nullptr;
  for (const auto& t : kTypes)
    if (t.code == dt) tc = &t;
  if (!tc) {
    const char* name = unsupported_type_name(dt);
    return {Error::unsupported, path + ": datatype " + (name ? std::string(name) : std::to_string(dt)) +
                                    " (scalar u8, i8, u16, i16, u32, i32, f32 and f64 are read)"};
  }
  if (bits != tc->bits)
    return {Error::corrupt_data, path + ": bitpix " + std::to_string(bits) + " does not match datatype " +
                                     std::to_string(dt) + " (" + std::to_string(tc->bits) + " bits)"};

  const double vox = h.get<float>(kVoxOffset);
  if (!std::isfinite(vox) || vox < 0 || vox != std::floor(vox) || vox > 1e15)
    return {Error::corrupt_data, path + ": vox_offset " + number(vox) + " is not a byte offset"};
  if (single && vox < static_cast<double>(kHeaderBytes))
    return {Error::corrupt_data, path + ": vox_offset " + number(vox) + " lies inside the 348-byte header"};

  auto made = Volume::create(tc->type, dims, limits);
  if (!made) return made.status();
  Volume v = std::move(made.value());

  // Spacing: pixdim[1..]; 0 (unset) reads as 1, a negative one by its size.
  std::vector<double> spacing;
  for (int j = 0; j < k; ++j) {
    const double s = h.get<float>(kPixdim + static_cast<std::size_t>(4 * (j + 1)));
    if (!std::isfinite(s)) return {Error::corrupt_data, path + ": pixdim[" + std::to_string(j + 1) + "] is not finite"};
    spacing.push_back(s == 0 ? 1.0 : std::fabs(s));
  }
  auto frame = frame_of(h, k, path);
  if (!frame) return frame.status();
  if (frame->has_value()) {
    for (int j = 0; j < std::min(k, 3); ++j)
      spacing[static_cast<std::size_t>(j)] = direction_length((*frame)->directions[static_cast<std::size_t>(j)]);
  }
  v.set_spacing(std::move(spacing));
  v.set_frame(std::move(frame.value()));

  // Axes: spatial, then time (the fourth axis), with their units.
  std::vector<AxisInfo> axes(static_cast<std::size_t>(k));
  for (int j = 0; j < std::min(k, 3); ++j) axes[static_cast<std::size_t>(j)].kind = "space";
  if (k >= 4) {
    axes[3].kind = "time";
    if (const char* u = time_unit(h.b[kXyztUnits])) axes[3].unit = u;
  }
  if (!v.frame()) {
    if (const char* u = space_unit(h.b[kXyztUnits]))
      for (int j = 0; j < std::min(k, 3); ++j) axes[static_cast<std::size_t>(j)].unit = u;
  }
  v.set_axes(std::move(axes));

  SampleInfo info;
  info.content = clean(h.text(kDescrip, 80));
  v.set_sample_info(std::move(info));
  // What the samples mean beyond their values: kept as metadata, written back by write_nifti.
  std::vector<std::pair<std::string, std::string>> meta;
  const double slope = h.get<float>(kSclSlope), inter = h.get<float>(kSclInter);
  if (std::isfinite(slope) && slope != 0 && std::isfinite(inter) && (slope != 1 || inter != 0)) {
    meta.emplace_back("nifti.scl_slope", number(slope));
    meta.emplace_back("nifti.scl_inter", number(inter));
  }
  if (const int16_t ic = h.get<int16_t>(kIntentCode); ic != 0) meta.emplace_back("nifti.intent_code", std::to_string(ic));
  if (auto name = clean(h.text(kIntentName, 16)); !name.empty()) meta.emplace_back("nifti.intent_name", name);
  v.set_metadata(std::move(meta));

  const std::string part = std::to_string(v.sample_count()) + " " + sample_type_name(v.type()) + " samples";
  if (single) {
    if (auto st = in.skip(static_cast<uint64_t>(vox) - kHeaderBytes, "the bytes before vox_offset"); !st) return st;
    if (auto st = in.read(v.data(), v.byte_size(), "the " + part); !st) return st;
  } else {
    // The image file beside the header: name.img, or name.img.gz.
    std::string base = path.substr(0, path.size() - (ends_with(path, ".gz") ? 7 : 4));
    std::string img = base + ".img";
    std::error_code ec;
    if (!fs::exists(img, ec) && fs::exists(base + ".img.gz", ec)) img = base + ".img.gz";
    auto data = internal::GzReader::open(img, img);
    if (!data) return data.status();
    if (auto st = data->skip(static_cast<uint64_t>(vox), "the bytes before vox_offset"); !st) return st;
    if (auto st = data->read(v.data(), v.byte_size(), "the " + part); !st) return st;
  }
  if (h.swap) internal::byte_swap_samples(v.data(), v.byte_size(), sample_size(v.type()));
  return v;
}

Status write_nifti(const Volume& v, const std::string& path) {
  if (v.rank() == 0) return {Error::invalid_argument, "cannot write an empty volume"};
  const bool gz = ends_with(path, ".nii.gz");
  if (!gz && !ends_with(path, ".nii"))
    return {Error::invalid_argument, path + ": a NIfTI-1 file is written as .nii or .nii.gz"};
  if (v.rank() > 7) return {Error::unsupported, "NIfTI-1 holds at most 7 axes; this volume has " + std::to_string(v.rank())};
  for (int j = 0; j < v.rank(); ++j)
    if (v.dim(j) > 32767)
      return {Error::unsupported, "NIfTI-1 extents are at most 32767; axis " + std::to_string(j) + " has " +
                                      std::to_string(v.dim(j))};
  Hdr h;
  h.put<int32_t>(kSizeofHdr, 348);
  h.b[38] = 'r';  // "regular", as nifti1.h asks for compatibility
  h.put<int16_t>(kDim, static_cast<int16_t>(v.rank()));
  for (int j = 0; j < 7; ++j)
    h.put<int16_t>(kDim + static_cast<std::size_t>(2 * (j + 1)), static_cast<int16_t>(j < v.rank() ? v.dim(j) : 1));
  const TypeCode* tc = nullptr;
  for (const auto& t : kTypes)
    if (t.type == v.type()) tc = &t;
  h.put<int16_t>(kDatatype, tc->code);
  h.put<int16_t>(kBitpix, tc->bits);
  h.put<float>(kPixdim, 1.0f);  // qfac
  for (int j = 0; j < 7; ++j) {
    const double s = j < v.rank() ? v.spacing()[static_cast<std::size_t>(j)] : 1.0;
    h.put<float>(kPixdim + static_cast<std::size_t>(4 * (j + 1)), static_cast<float>(s));
  }
  h.put<float>(kVoxOffset, static_cast<float>(kSingleFileOffset));
  // Units: the frame's (or the spatial axes') length unit and the time axis' unit.
  uint8_t units = 0;
  auto unit_code = [](const std::string& u) -> uint8_t {
    if (u == "m") return 1;
    if (u == "mm") return 2;
    if (u == "um" || u == "micron") return 3;
    return 0;
  };
  if (v.frame() && !v.frame()->units.empty()) units = unit_code(v.frame()->units[0]);
  else if (!v.axes().empty()) units = unit_code(v.axes()[0].unit);
  if (v.rank() >= 4 && !v.axes().empty()) {
    const std::string& t = v.axes()[3].unit;
    const int code = t == "s" ? 8 : t == "ms" ? 16 : t == "us" ? 24 : t == "Hz" ? 32 : t == "ppm" ? 40 : t == "rad/s" ? 48 : 0;
    units = static_cast<uint8_t>(units | code);
  }
  h.b[kXyztUnits] = units;
  // Scaling and intent kept from a NIfTI input.
  for (const auto& [key, value] : v.metadata()) {
    char* end = nullptr;
    if (key == "nifti.scl_slope") h.put<float>(kSclSlope, std::strtof(value.c_str(), &end));
    if (key == "nifti.scl_inter") h.put<float>(kSclInter, std::strtof(value.c_str(), &end));
    if (key == "nifti.intent_code") h.put<int16_t>(kIntentCode, static_cast<int16_t>(std::strtol(value.c_str(), &end, 10)));
    if (key == "nifti.intent_name") std::memcpy(h.b.data() + kIntentName, value.data(), std::min<std::size_t>(value.size(), 15));
  }
  const std::string& content = v.sample_info().content;
  std::memcpy(h.b.data() + kDescrip, content.data(), std::min<std::size_t>(content.size(), 79));
  // The frame as an sform, when it is a 3-D RAS or LPS frame of the first three axes only.
  if (const auto& f = v.frame(); f && f->dimension == 3 && (f->space == kRas || f->space == kLps)) {
    const int spatial = std::min(v.rank(), 3);
    bool ok = true;
    for (int j = 0; j < v.rank(); ++j) {
      const bool has = !f->directions[static_cast<std::size_t>(j)].empty();
      ok = ok && has == (j < spatial);
    }
    if (ok) {
      const double flip = f->space == kLps ? -1.0 : 1.0;  // LPS -> RAS: negate x and y
      for (int r = 0; r < 3; ++r) {
        const double sgn = r < 2 ? flip : 1.0;
        for (int c = 0; c < 3; ++c) {
          const double d = c < spatial ? f->directions[static_cast<std::size_t>(c)][static_cast<std::size_t>(r)] : (r == c ? 1.0 : 0.0);
          h.put<float>(kSrowX + static_cast<std::size_t>(16 * r + 4 * c), static_cast<float>(sgn * d));
        }
        const double o = f->origin.empty() ? 0.0 : f->origin[static_cast<std::size_t>(r)];
        h.put<float>(kSrowX + static_cast<std::size_t>(16 * r + 12), static_cast<float>(sgn * o));
      }
      h.put<int16_t>(kSformCode, 1);  // NIFTI_XFORM_SCANNER_ANAT
    }
  }
  std::memcpy(h.b.data() + kMagic, "n+1\0", 4);

  std::vector<uint8_t> bytes(h.b.begin(), h.b.end());
  bytes.resize(kSingleFileOffset, 0);  // the extension flag: no extensions
  const auto samples = internal::samples_in_order(v, Endian::little);
  bytes.insert(bytes.end(), samples.begin(), samples.end());
  if (!gz) return write_file_atomic(path, bytes);
  auto z = internal::gzip_bytes(bytes);
  if (!z) return z.status();
  return write_file_atomic(path, z.value());
}

}  // namespace mdt
