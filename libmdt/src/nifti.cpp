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

#include "internal/text.hpp"
#include "internal/volume_io.hpp"
#include "mdt/io.hpp"

namespace mdt {
namespace {

namespace fs = std::filesystem;

constexpr std::size_t kV1Bytes = 348, kV2Bytes = 540;
// Where a single file's data start: the header and the 4-byte extension flag.
constexpr std::size_t kV1DataOffset = 352, kV2DataOffset = 544;
constexpr const char* kRas = "right-anterior-superior";
constexpr const char* kLps = "left-posterior-superior";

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

// Header bytes with typed, byte-order-aware access.
struct Bytes {
  std::vector<uint8_t> b;
  bool big = false;  // the file's byte order
  template <class T>
  T get(std::size_t off) const {
    std::array<uint8_t, sizeof(T)> raw;
    std::memcpy(raw.data(), b.data() + off, sizeof(T));
    if (big != (std::endian::native == std::endian::big)) std::reverse(raw.begin(), raw.end());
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

// The fields this library uses, in the wider NIfTI-2 types whichever version was read.
struct Fields {
  int version = 1;
  bool single = true;  // data in this file ("n+1" / "n+2"), else a .hdr + .img pair
  int64_t dim[8]{};
  int16_t datatype = 0, bitpix = 0;
  double pixdim[8]{};
  double vox_offset = 0;
  double slope = 0, inter = 0;
  int32_t xyzt_units = 0, intent_code = 0, qform_code = 0, sform_code = 0;
  double quatern[3]{}, qoffset[3]{}, srow[3][4]{};
  double intent_p[3]{}, cal_max = 0, cal_min = 0, toffset = 0;
  std::string descrip, intent_name, aux_file;
};

// NIfTI-1 offsets (nifti1.h) and NIfTI-2 offsets (nifti2.h) of each field.
struct Layout {
  std::size_t size, dim, datatype, bitpix, pixdim, vox_offset, slope, inter, xyzt, descrip, qform, sform, quatern,
      qoffset, srow, intent_code, intent_name, magic, intent_p, cal_max, cal_min, toffset, aux_file;
};
constexpr Layout kV1{348, 40, 70, 72, 76, 108, 112, 116, 123, 148, 252, 254, 256, 268, 280, 68, 328, 344,
                     56, 124, 128, 136, 228};
constexpr Layout kV2{540, 16, 12, 14, 104, 168, 176, 184, 500, 240, 344, 348, 352, 376, 400, 504, 508, 4,
                     80, 192, 200, 216, 320};

Fields fields_of(const Bytes& h, int version) {
  Fields f;
  f.version = version;
  const Layout& L = version == 1 ? kV1 : kV2;
  const bool v1 = version == 1;
  for (std::size_t j = 0; j < 8; ++j) {
    f.dim[j] = v1 ? h.get<int16_t>(L.dim + 2 * j) : h.get<int64_t>(L.dim + 8 * j);
    f.pixdim[j] = v1 ? h.get<float>(L.pixdim + 4 * j) : h.get<double>(L.pixdim + 8 * j);
  }
  f.datatype = h.get<int16_t>(L.datatype);
  f.bitpix = h.get<int16_t>(L.bitpix);
  f.vox_offset = v1 ? h.get<float>(L.vox_offset) : static_cast<double>(h.get<int64_t>(L.vox_offset));
  f.slope = v1 ? h.get<float>(L.slope) : h.get<double>(L.slope);
  f.inter = v1 ? h.get<float>(L.inter) : h.get<double>(L.inter);
  f.xyzt_units = v1 ? h.b[L.xyzt] : h.get<int32_t>(L.xyzt);
  f.intent_code = v1 ? h.get<int16_t>(L.intent_code) : h.get<int32_t>(L.intent_code);
  f.qform_code = v1 ? h.get<int16_t>(L.qform) : h.get<int32_t>(L.qform);
  f.sform_code = v1 ? h.get<int16_t>(L.sform) : h.get<int32_t>(L.sform);
  const std::size_t w = v1 ? 4 : 8;
  auto real = [&](std::size_t off) { return v1 ? static_cast<double>(h.get<float>(off)) : h.get<double>(off); };
  for (std::size_t i = 0; i < 3; ++i) {
    f.quatern[i] = real(L.quatern + w * i);
    f.qoffset[i] = real(L.qoffset + w * i);
    for (std::size_t c = 0; c < 4; ++c) f.srow[i][c] = real(L.srow + w * (4 * i + c));
  }
  for (std::size_t i = 0; i < 3; ++i) f.intent_p[i] = real(L.intent_p + w * i);
  f.cal_max = real(L.cal_max);
  f.cal_min = real(L.cal_min);
  f.toffset = real(L.toffset);
  f.descrip = h.text(L.descrip, 80);
  f.intent_name = h.text(L.intent_name, 16);
  f.aux_file = h.text(L.aux_file, 24);
  return f;
}

// Whether the file name ends with `suffix` (lower case), in any case.
bool ends_with(const std::string& s, const char* suffix) { return internal::lower(s).ends_with(suffix); }

// Printable text of a header string (descrip, intent_name): control bytes dropped.
std::string clean(std::string s) {
  s.erase(std::remove_if(s.begin(), s.end(), [](char c) { return static_cast<unsigned char>(c) < 0x20; }), s.end());
  while (!s.empty() && s.back() == ' ') s.pop_back();
  return s;
}

// Header reals in messages and metadata: nine digits give a NIfTI-1 float exactly; a NIfTI-2
// double, the shortest text that reads back as it.
std::string number(double v, int version = 1) {
  return version == 1 ? internal::format_double(v, 9) : internal::shortest(v == 0 ? 0.0 : v);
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
Result<std::optional<SpaceFrame>> frame_of(const Fields& h, int rank, const std::string& what) {
  const int spatial = std::min(rank, 3);
  // Codes 1-5 name the space (5, NIFTI_XFORM_TEMPLATE_OTHER, came in 2019); a reader uses a
  // transform whose code is above 0, as nifti1_io does, so a later code is read too.
  if (h.sform_code < 0 || h.qform_code < 0)
    return Status{Error::corrupt_data, what + ": sform_code " + std::to_string(h.sform_code) + " / qform_code " +
                                           std::to_string(h.qform_code) + " is negative"};
  if (h.sform_code == 0 && h.qform_code == 0) return std::optional<SpaceFrame>{};
  SpaceFrame f;
  f.space = kRas;
  f.dimension = 3;
  f.origin.assign(3, 0.0);
  f.directions.assign(static_cast<std::size_t>(rank), {});
  auto finite = [&what](double v, const char* field) -> Status {
    if (std::isfinite(v)) return Status::ok();
    return {Error::corrupt_data, what + ": " + field + " is not finite"};
  };
  if (h.sform_code > 0) {
    for (std::size_t r = 0; r < 3; ++r) {
      for (std::size_t c = 0; c < 4; ++c) {
        const double v = h.srow[r][c];
        if (auto st = finite(v, "srow"); !st) return st;
        if (c == 3) f.origin[r] = v;
        else if (static_cast<int>(c) < spatial) f.directions[c].push_back(v);
      }
    }
  } else {
    const double b = h.quatern[0], c = h.quatern[1], d = h.quatern[2];
    for (double v : {b, c, d})
      if (auto st = finite(v, "quatern_b/c/d"); !st) return st;
    double a2 = 1 - (b * b + c * c + d * d);
    double bb = b, cc = c, dd = d;
    if (a2 < 1e-7) {  // a rotation by 180 degrees: (b, c, d) is the axis; normalise it
      const double n = std::sqrt(b * b + c * c + d * d);
      if (!(n > 0)) return Status{Error::corrupt_data, what + ": the qform quaternion is zero"};
      bb /= n, cc /= n, dd /= n;
      a2 = 0;
    }
    const double a = std::sqrt(a2);
    const double R[3][3] = {{a * a + bb * bb - cc * cc - dd * dd, 2 * (bb * cc - a * dd), 2 * (bb * dd + a * cc)},
                            {2 * (bb * cc + a * dd), a * a + cc * cc - bb * bb - dd * dd, 2 * (cc * dd - a * bb)},
                            {2 * (bb * dd - a * cc), 2 * (cc * dd + a * bb), a * a + dd * dd - cc * cc - bb * bb}};
    const double qfac = h.pixdim[0] < 0 ? -1.0 : 1.0;  // nifti1.h: 0 is read as 1
    for (int j = 0; j < spatial; ++j) {
      double sp = h.pixdim[j + 1];
      if (!std::isfinite(sp)) return Status{Error::corrupt_data, what + ": pixdim[" + std::to_string(j + 1) + "] is not finite"};
      sp = sp > 0 ? sp : (sp < 0 ? -sp : 1.0);
      if (j == 2) sp *= qfac;
      for (int r = 0; r < 3; ++r) f.directions[static_cast<std::size_t>(j)].push_back(R[r][j] * sp);
    }
    for (std::size_t r = 0; r < 3; ++r) {
      if (auto st = finite(h.qoffset[r], "qoffset"); !st) return st;
      f.origin[r] = h.qoffset[r];
    }
  }
  for (int j = 0; j < spatial; ++j) {
    const auto& d = f.directions[static_cast<std::size_t>(j)];
    if (std::all_of(d.begin(), d.end(), [](double v) { return v == 0; }))
      return Status{Error::corrupt_data, what + ": the " + std::string(h.sform_code > 0 ? "sform" : "qform") +
                                             " maps axis " + std::to_string(j) + " to a zero vector"};
  }
  if (const char* u = space_unit(h.xyzt_units)) f.units.assign(3, u);
  if (auto st = check_space_frame(f, rank); !st) return Status{Error::corrupt_data, what + ": " + st.message()};
  return std::optional<SpaceFrame>{std::move(f)};
}

// The quaternion (b, c, d) and qfac of the rotation whose columns are the unit directions
// `u` (3 x 3, u[j] = axis j), when they are orthonormal; nullopt otherwise. With det < 0 the
// third column is negated first and qfac is -1 (nifti1.h's convention).
std::optional<std::array<double, 4>> quaternion_of(std::array<std::array<double, 3>, 3> u) {
  auto dot = [](const std::array<double, 3>& x, const std::array<double, 3>& y) {
    return x[0] * y[0] + x[1] * y[1] + x[2] * y[2];
  };
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (std::fabs(dot(u[static_cast<std::size_t>(i)], u[static_cast<std::size_t>(j)]) - (i == j ? 1.0 : 0.0)) > 1e-6)
        return std::nullopt;
  const double det = u[0][0] * (u[1][1] * u[2][2] - u[2][1] * u[1][2]) - u[1][0] * (u[0][1] * u[2][2] - u[2][1] * u[0][2]) +
                     u[2][0] * (u[0][1] * u[1][2] - u[1][1] * u[0][2]);
  double qfac = 1;
  if (det < 0) {
    qfac = -1;
    for (auto& x : u[2]) x = -x;
  }
  // R[r][c] = u[c][r]; the largest of the four squared components sets the branch (stable).
  auto R = [&](int r, int c) { return u[static_cast<std::size_t>(c)][static_cast<std::size_t>(r)]; };
  const double tr = R(0, 0) + R(1, 1) + R(2, 2);
  double a, b, c, d;
  if (tr > 0) {
    a = 0.5 * std::sqrt(1 + tr);
    b = (R(2, 1) - R(1, 2)) / (4 * a), c = (R(0, 2) - R(2, 0)) / (4 * a), d = (R(1, 0) - R(0, 1)) / (4 * a);
  } else if (R(0, 0) >= R(1, 1) && R(0, 0) >= R(2, 2)) {
    b = 0.5 * std::sqrt(1 + R(0, 0) - R(1, 1) - R(2, 2));
    a = (R(2, 1) - R(1, 2)) / (4 * b), c = (R(0, 1) + R(1, 0)) / (4 * b), d = (R(0, 2) + R(2, 0)) / (4 * b);
  } else if (R(1, 1) >= R(2, 2)) {
    c = 0.5 * std::sqrt(1 - R(0, 0) + R(1, 1) - R(2, 2));
    a = (R(0, 2) - R(2, 0)) / (4 * c), b = (R(0, 1) + R(1, 0)) / (4 * c), d = (R(1, 2) + R(2, 1)) / (4 * c);
  } else {
    d = 0.5 * std::sqrt(1 - R(0, 0) - R(1, 1) + R(2, 2));
    a = (R(1, 0) - R(0, 1)) / (4 * d), b = (R(0, 2) + R(2, 0)) / (4 * d), c = (R(1, 2) + R(2, 1)) / (4 * d);
  }
  if (a < 0) a = -a, b = -b, c = -c, d = -d;  // the same rotation with a >= 0, as NIfTI stores it
  return std::array<double, 4>{b, c, d, qfac};
}

// The orthogonal matrix nearest to the one whose columns are `u` (its polar factor, by
// Higham's iteration Q <- (Q + Q^-T) / 2), as nifti1_io's nifti_mat44_to_quatern makes the
// qform of a sheared sform; nullopt for a (nearly) singular one.
std::optional<std::array<std::array<double, 3>, 3>> nearest_rotation(std::array<std::array<double, 3>, 3> q) {
  for (int it = 0; it < 100; ++it) {
    // q[c][r]: column c. The cofactor matrix over the determinant is the inverse transposed.
    auto m = [&](int r, int c) { return q[static_cast<std::size_t>(c)][static_cast<std::size_t>(r)]; };
    const double det = m(0, 0) * (m(1, 1) * m(2, 2) - m(1, 2) * m(2, 1)) - m(0, 1) * (m(1, 0) * m(2, 2) - m(1, 2) * m(2, 0)) +
                       m(0, 2) * (m(1, 0) * m(2, 1) - m(1, 1) * m(2, 0));
    if (!(std::fabs(det) > 1e-9)) return std::nullopt;
    std::array<std::array<double, 3>, 3> next{};
    double change = 0;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) {
        const int r1 = (r + 1) % 3, r2 = (r + 2) % 3, c1 = (c + 1) % 3, c2 = (c + 2) % 3;
        const double cof = m(r1, c1) * m(r2, c2) - m(r1, c2) * m(r2, c1);  // (Q^-T)[r][c] = cof / det
        const double x = 0.5 * (m(r, c) + cof / det);
        next[static_cast<std::size_t>(c)][static_cast<std::size_t>(r)] = x;
        change = std::max(change, std::fabs(x - m(r, c)));
      }
    q = next;
    if (change < 1e-15) break;
  }
  return q;
}

}  // namespace

Result<Volume> read_nifti(const std::string& path, const VolumeLimits& limits) {
  const bool pair = ends_with(path, ".hdr") || ends_with(path, ".hdr.gz");
  auto opened = internal::GzReader::open(path, path);
  if (!opened) return opened.status();
  internal::GzReader& in = opened.value();
  Bytes h;
  h.b.resize(kV1Bytes);
  if (auto st = in.read(h.b.data(), 4, "the NIfTI header"); !st) return st;
  // sizeof_hdr tells the version and the byte order: 348 (NIfTI-1) or 540 (NIfTI-2), either way.
  int version = 0;
  for (bool big : {false, true}) {
    h.big = big;
    const int32_t size = h.get<int32_t>(0);
    if (size == 348 || size == 540) {
      version = size == 348 ? 1 : 2;
      break;
    }
  }
  if (version == 0)
    return {Error::parse_error, path + ": not a NIfTI file (sizeof_hdr is neither 348 nor 540, in either byte order)"};
  const std::size_t header_bytes = version == 1 ? kV1Bytes : kV2Bytes;
  h.b.resize(header_bytes);
  if (auto st = in.read(h.b.data() + 4, header_bytes - 4,
                        std::string("the ") + std::to_string(header_bytes) + "-byte NIfTI-" + std::to_string(version) + " header");
      !st)
    return st;
  const std::size_t magic_at = version == 1 ? kV1.magic : kV2.magic;
  const std::string magic(reinterpret_cast<const char*>(h.b.data() + magic_at), 4);
  const std::string v = std::to_string(version);
  const bool single = magic == std::string("n+", 2) + v + std::string(1, '\0');
  if (!single && magic != std::string("ni", 2) + v + std::string(1, '\0'))
    return {Error::parse_error, path + ": no NIfTI-" + v + " magic (\"n+" + v + "\" or \"ni" + v + "\") at byte " +
                                    std::to_string(magic_at) + (version == 1 ? ": an Analyze 7.5 header or not NIfTI at all" : "")};
  if (single == pair)
    return {Error::parse_error, path + (single ? ": magic \"n+" + v + "\" (data in this file) but the name is a .hdr of a pair"
                                               : ": magic \"ni" + v + "\" (data in a separate .img) but the name is not .hdr")};
  Fields f = fields_of(h, version);
  f.single = single;

  const int64_t rank = f.dim[0];
  if (rank < 1 || rank > 7) return {Error::corrupt_data, path + ": dim[0] = " + std::to_string(rank) + ", not 1..7"};
  std::vector<uint64_t> dims;
  for (int j = 1; j <= rank; ++j) {
    const int64_t n = f.dim[j];
    if (n < 1) return {Error::corrupt_data, path + ": dim[" + std::to_string(j) + "] = " + std::to_string(n) + ", not >= 1"};
    dims.push_back(static_cast<uint64_t>(n));
  }
  // Trailing extents of 1 past the third axis carry nothing (a 3-D volume stored as 4-D).
  while (dims.size() > 3 && dims.back() == 1) dims.pop_back();
  const int k = static_cast<int>(dims.size());

  const TypeCode* tc = nullptr;
  for (const auto& t : kTypes)
    if (t.code == f.datatype) tc = &t;
  if (!tc) {
    const char* name = unsupported_type_name(f.datatype);
    return {Error::unsupported, path + ": datatype " + (name ? std::string(name) : std::to_string(f.datatype)) +
                                    " (scalar u8, i8, u16, i16, u32, i32, f32 and f64 are read)"};
  }
  if (f.bitpix != tc->bits)
    return {Error::corrupt_data, path + ": bitpix " + std::to_string(f.bitpix) + " does not match datatype " +
                                     std::to_string(f.datatype) + " (" + std::to_string(tc->bits) + " bits)"};

  const double vox = f.vox_offset;
  if (!std::isfinite(vox) || vox < 0 || vox != std::floor(vox) || vox > 1e15)
    return {Error::corrupt_data, path + ": vox_offset " + number(vox) + " is not a byte offset"};
  if (single && vox < static_cast<double>(header_bytes))
    return {Error::corrupt_data, path + ": vox_offset " + number(vox) + " lies inside the " + std::to_string(header_bytes) +
                                     "-byte header"};

  // The data: after vox_offset in this file, or in the image file beside the header (name.img
  // or name.img.gz), opened now so that a file too short for the declared samples is said
  // before they are allocated (a 352-byte .nii declaring 32767 x 32767 x 8 took gigabytes).
  std::optional<internal::GzReader> pair_data;
  uint64_t before_data = static_cast<uint64_t>(vox) - (single ? header_bytes : 0);
  if (!single) {
    const std::string base = path.substr(0, path.size() - (ends_with(path, ".gz") ? 7 : 4));
    std::string img = base + ".img";
    std::error_code ec;
    if (!fs::exists(img, ec) && fs::exists(base + ".img.gz", ec)) img = base + ".img.gz";
    auto data = internal::GzReader::open(img, img);
    if (!data) return data.status();
    pair_data.emplace(std::move(data.value()));
  }
  internal::GzReader& data_in = single ? in : *pair_data;
  auto need = volume_byte_size(tc->type, dims, limits);
  if (!need) return need.status();
  if (const auto left = data_in.plain_bytes_left(); left && (*left < before_data || *left - before_data < need.value()))
    return {Error::short_data, path + ": the " + std::to_string(need.value() / sample_size(tc->type)) + " " +
                                   sample_type_name(tc->type) + " samples need " + std::to_string(need.value()) +
                                   " bytes after vox_offset but the file holds " +
                                   std::to_string(*left < before_data ? 0 : *left - before_data)};

  auto made = Volume::create(tc->type, dims, limits);
  if (!made) return made.status();
  Volume vol = std::move(made.value());

  // Spacing: pixdim[1..]; 0 (unset) reads as 1, a negative one by its size.
  std::vector<double> spacing;
  for (int j = 0; j < k; ++j) {
    const double sp = f.pixdim[j + 1];
    if (!std::isfinite(sp)) return {Error::corrupt_data, path + ": pixdim[" + std::to_string(j + 1) + "] is not finite"};
    spacing.push_back(sp == 0 ? 1.0 : std::fabs(sp));
  }
  auto frame = frame_of(f, k, path);
  if (!frame) return frame.status();
  if (frame->has_value()) {
    for (int j = 0; j < std::min(k, 3); ++j)
      spacing[static_cast<std::size_t>(j)] = direction_length((*frame)->directions[static_cast<std::size_t>(j)]);
  }
  if (auto st = vol.set_spacing(std::move(spacing)); !st) return Status{Error::corrupt_data, path + ": " + st.message()};
  vol.set_frame(std::move(frame.value()));

  // Axes: spatial, then time (the fourth axis), with their units.
  std::vector<AxisInfo> axes(static_cast<std::size_t>(k));
  for (int j = 0; j < std::min(k, 3); ++j) axes[static_cast<std::size_t>(j)].kind = "space";
  if (k >= 4) {
    axes[3].kind = "time";
    if (const char* u = time_unit(f.xyzt_units)) axes[3].unit = u;
    // toffset is the time of the first volume: the time axis' first position, which a region
    // decode moves (it was kept as metadata, unmoved, and a cropped series kept its old start).
    if (f.toffset != 0 && std::isfinite(f.toffset)) axes[3].min = f.toffset;
  }
  if (!vol.frame()) {
    if (const char* u = space_unit(f.xyzt_units))
      for (int j = 0; j < std::min(k, 3); ++j) axes[static_cast<std::size_t>(j)].unit = u;
  }
  vol.set_axes(std::move(axes));

  SampleInfo info;
  info.content = clean(f.descrip);
  vol.set_sample_info(std::move(info));
  // What the samples mean beyond their values: kept as metadata, written back by write_nifti.
  std::vector<std::pair<std::string, std::string>> meta;
  // A valid slope with a non-finite intercept scales with intercept 0, as nifti1_io reads it.
  const double inter = std::isfinite(f.inter) ? f.inter : 0.0;
  if (std::isfinite(f.slope) && f.slope != 0 && (f.slope != 1 || inter != 0)) {
    meta.emplace_back("nifti.scl_slope", number(f.slope, f.version));
    meta.emplace_back("nifti.scl_inter", number(inter, f.version));
  }
  if (f.intent_code != 0) meta.emplace_back("nifti.intent_code", std::to_string(f.intent_code));
  // The intent's parameters (a t statistic's degrees of freedom), whenever one is set.
  for (int i = 0; i < 3; ++i)
    if (f.intent_p[i] != 0 && std::isfinite(f.intent_p[i]))
      meta.emplace_back("nifti.intent_p" + std::to_string(i + 1), number(f.intent_p[i], f.version));
  if (auto name = clean(f.intent_name); !name.empty()) meta.emplace_back("nifti.intent_name", name);
  // The space the frame is in, when it is not the scanner's (2 aligned, 3 Talairach, 4 MNI-152,
  // 5 another template): the code of the transform read, written back as the sform's and qform's.
  if (vol.frame()) {
    const int code = f.sform_code > 0 ? f.sform_code : f.qform_code;
    if (code != 1) meta.emplace_back("nifti.xform_code", std::to_string(code));
  }
  if ((f.cal_min != 0 || f.cal_max != 0) && std::isfinite(f.cal_min) && std::isfinite(f.cal_max)) {
    meta.emplace_back("nifti.cal_min", number(f.cal_min, f.version));
    meta.emplace_back("nifti.cal_max", number(f.cal_max, f.version));
  }
  if (f.toffset != 0 && std::isfinite(f.toffset) && k < 4)  // no time axis to hold it
    meta.emplace_back("nifti.toffset", number(f.toffset, f.version));
  if (auto aux = clean(f.aux_file); !aux.empty()) meta.emplace_back("nifti.aux_file", aux);
  vol.set_metadata(std::move(meta));

  const std::string part = "the " + std::to_string(vol.sample_count()) + " " + sample_type_name(vol.type()) + " samples";
  if (auto st = data_in.skip(before_data, "the bytes before vox_offset"); !st) return st;
  if (auto st = data_in.read(vol.data(), vol.byte_size(), part); !st) return st;
  if (h.big != (std::endian::native == std::endian::big))
    internal::byte_swap_samples(vol.data(), vol.byte_size(), sample_size(vol.type()));
  return vol;
}

namespace {
// Whether axis j is spatial to NIfTI: it has a space direction, or, without a frame, its kind
// is "space", "domain" or not given.
bool spatial_axis(const Volume& v, int j) {
  if (const auto& f = v.frame())
    return static_cast<std::size_t>(j) < f->directions.size() && !f->directions[static_cast<std::size_t>(j)].empty();
  if (v.axes().size() != static_cast<std::size_t>(v.rank())) return true;  // no axis information
  return internal::spatial_kind(v.axes()[static_cast<std::size_t>(j)].kind);
}
int leading_spatial_axes(const Volume& v) {
  int lead = 0;
  while (lead < v.rank() && spatial_axis(v, lead)) ++lead;
  return lead;
}
}  // namespace

bool internal::nifti_keeps_frame(const Volume& v) noexcept {
  const auto& f = v.frame();
  if (!f) return true;
  if (f->dimension != 3 || (f->space != kRas && f->space != kLps) ||
      f->directions.size() != static_cast<std::size_t>(v.rank()))
    return false;
  // The directions: those of the first one to three axes, none of the others.
  const int spatial = std::min(leading_spatial_axes(v), 3);
  for (int j = 0; j < v.rank(); ++j)
    if (const auto& d = f->directions[static_cast<std::size_t>(j)]; d.empty() != (j >= spatial) || (!d.empty() && d.size() != 3))
      return false;
  if (!f->origin.empty() && f->origin.size() != 3) return false;
  return spatial > 0;
}

Status write_nifti(const Volume& v, const std::string& path) {
  if (v.rank() == 0) return {Error::invalid_argument, "cannot write an empty volume"};
  if (auto st = check_axis_info(v.axes(), v.rank()); !st) return st;
  const bool gz = ends_with(path, ".nii.gz");
  if (!gz && !ends_with(path, ".nii"))
    return {Error::invalid_argument, path + ": a NIfTI file is written as .nii or .nii.gz"};
  // NIfTI's dim[1..3] are space, dim[4] time, dim[5..7] anything else. The spatial axes (with a
  // space direction; without a frame, of kind "space", "domain" or none) come first; fewer
  // than three of them before a time or other axis are padded with extents of 1, so that a 4-D
  // series sliced at one z keeps its time axis as dim[4] (it had become a z axis in mm).
  const int rank = v.rank();
  const int lead = leading_spatial_axes(v);
  for (int j = lead; j < rank; ++j)
    if (spatial_axis(v, j)) {
      const std::string kind = v.axes().empty() ? std::string() : v.axes()[static_cast<std::size_t>(lead)].kind;
      return {Error::unsupported, "NIfTI holds the spatial axes first, but axis " + std::to_string(lead) +
                                      (kind.empty() ? std::string(" (no space direction)") : " (kind " + kind + ")") +
                                      " comes before spatial axis " + std::to_string(j) +
                                      ": write NRRD (.nhdr, .nrrd), which keeps any axis order"};
    }
  const int spatial = std::min(lead, 3);
  const int pad = spatial < 3 && rank > spatial ? 3 - spatial : 0;
  const int out_rank = rank + pad;
  if (out_rank > 7)
    return {Error::unsupported, "NIfTI holds at most 7 axes; this volume has " + std::to_string(rank) +
                                    (pad ? " and needs " + std::to_string(pad) + " more to put its other axes after x, y, z" : "")};
  auto slot = [&](int j) { return static_cast<std::size_t>(j < spatial ? j : j + pad); };  // dim[slot + 1]
  std::array<int64_t, 7> out_dim;
  std::array<double, 7> out_pixdim;
  out_dim.fill(1);
  out_pixdim.fill(1.0);
  for (int j = 0; j < rank; ++j) {
    out_dim[slot(j)] = static_cast<int64_t>(v.dim(j));
    out_pixdim[slot(j)] = v.spacing()[static_cast<std::size_t>(j)];
  }
  // The time unit of the axis at dim[4]: NIfTI's codes (s, ms, us, Hz, ppm, rad/s), their
  // usual spellings, and minutes and hours in seconds (pixdim[4] and toffset scaled), which
  // NIfTI has no code for (a series in minutes lost its unit).
  int t_code = 0;
  double t_scale = 1;
  const int t_axis = 3 - pad;  // the axis at dim[4]
  if (t_axis < rank && v.axes().size() == static_cast<std::size_t>(rank)) {
    const std::string t = internal::lower(v.axes()[static_cast<std::size_t>(t_axis)].unit);
    if (t == "s" || t == "sec" || t == "second" || t == "seconds") t_code = 8;
    else if (t == "ms" || t == "msec") t_code = 16;
    else if (t == "us" || t == "usec" || t == "\u00b5s") t_code = 24;
    else if (t == "hz") t_code = 32;
    else if (t == "ppm") t_code = 40;
    else if (t == "rad/s") t_code = 48;
    else if (t == "min" || t == "minute" || t == "minutes") t_code = 8, t_scale = 60;
    else if (t == "h" || t == "hr" || t == "hour" || t == "hours") t_code = 8, t_scale = 3600;
    out_pixdim[slot(t_axis)] *= t_scale;
  }
  // NIfTI-1 when every extent fits its 16-bit dim[], else NIfTI-2.
  bool v2 = false;
  for (int j = 0; j < v.rank(); ++j) v2 = v2 || v.dim(j) > 32767;
  const Layout& L = v2 ? kV2 : kV1;
  Bytes h;
  h.b.assign(v2 ? kV2DataOffset : kV1DataOffset, 0);  // the header, then the extension flag 0: no extensions
  const std::size_t w = v2 ? 8 : 4;
  auto put_real = [&](std::size_t off, double x) {
    if (v2) h.put<double>(off, x);
    else h.put<float>(off, static_cast<float>(x));
  };
  auto put_int = [&](std::size_t off, int64_t x, bool wide) {  // wide: int64/int32 in NIfTI-2
    if (!v2) h.put<int16_t>(off, static_cast<int16_t>(x));
    else if (wide) h.put<int64_t>(off, x);
    else h.put<int32_t>(off, static_cast<int32_t>(x));
  };
  h.put<int32_t>(0, v2 ? 540 : 348);
  if (!v2) h.b[38] = 'r';  // "regular", as nifti1.h asks for compatibility
  put_int(L.dim, out_rank, true);
  for (std::size_t j = 0; j < 7; ++j) put_int(L.dim + (v2 ? 8 : 2) * (j + 1), out_dim[j], true);
  const TypeCode* tc = nullptr;
  for (const auto& t : kTypes)
    if (t.type == v.type()) tc = &t;
  h.put<int16_t>(L.datatype, tc->code);
  h.put<int16_t>(L.bitpix, tc->bits);
  put_real(L.pixdim, 1.0);  // qfac, set below with a qform
  for (std::size_t j = 0; j < 7; ++j) put_real(L.pixdim + w * (j + 1), out_pixdim[j]);
  if (v2) h.put<int64_t>(L.vox_offset, static_cast<int64_t>(kV2DataOffset));
  else h.put<float>(L.vox_offset, static_cast<float>(kV1DataOffset));
  // Units: the frame's (or the spatial axes') length unit and the time axis' unit.
  auto unit_code = [](const std::string& u) -> int {
    if (u == "m") return 1;
    if (u == "mm") return 2;
    if (u == "um" || u == "micron") return 3;
    return 0;
  };
  int units = 0;
  if (v.frame() && !v.frame()->units.empty()) units = unit_code(v.frame()->units[0]);
  else if (!v.axes().empty()) units = unit_code(v.axes()[0].unit);
  units |= t_code;
  if (v2) h.put<int32_t>(L.xyzt, units);
  else h.b[L.xyzt] = static_cast<uint8_t>(units);
  // toffset: the time axis' first position (below, it overrides a "nifti.toffset" entry).
  std::optional<double> toffset;
  if (t_axis < rank && v.axes().size() == static_cast<std::size_t>(rank))
    if (const auto& mn = v.axes()[static_cast<std::size_t>(t_axis)].min; mn && std::isfinite(*mn)) toffset = *mn * t_scale;
  // Scaling, intent, display range and the rest kept from a NIfTI input (read_nifti's keys).
  int xform_code = 1;  // NIFTI_XFORM_SCANNER_ANAT
  for (const auto& [key, value] : v.metadata()) {
    char* end = nullptr;
    const double real = std::strtod(value.c_str(), &end);
    const bool is_real = end != value.c_str() && std::isfinite(real);
    if (key == "nifti.scl_slope" && is_real) put_real(L.slope, real);
    if (key == "nifti.scl_inter" && is_real) put_real(L.inter, real);
    if (key == "nifti.cal_min" && is_real) put_real(L.cal_min, real);
    if (key == "nifti.cal_max" && is_real) put_real(L.cal_max, real);
    if (key == "nifti.toffset" && is_real) put_real(L.toffset, real);
    for (int i = 0; i < 3; ++i)
      if (key == "nifti.intent_p" + std::to_string(i + 1) && is_real) put_real(L.intent_p + w * static_cast<std::size_t>(i), real);
    if (key == "nifti.intent_code") put_int(L.intent_code, std::strtol(value.c_str(), &end, 10), false);
    if (key == "nifti.xform_code") {
      const long code = std::strtol(value.c_str(), &end, 10);
      if (code >= 1 && code <= 32767) xform_code = static_cast<int>(code);
    }
    if (key == "nifti.intent_name") std::memcpy(h.b.data() + L.intent_name, value.data(), std::min<std::size_t>(value.size(), 15));
    if (key == "nifti.aux_file") std::memcpy(h.b.data() + L.aux_file, value.data(), std::min<std::size_t>(value.size(), 23));
  }
  if (toffset) put_real(L.toffset, *toffset);
  const std::string& content = v.sample_info().content;
  std::memcpy(h.b.data() + L.descrip, content.data(), std::min<std::size_t>(content.size(), 79));
  // The frame, when it is a 3-D RAS or LPS frame of the spatial axes only: the sform
  // (sform_code 1, or the code read_nifti kept), and the qform too when the directions are
  // orthogonal.
  if (const auto& f = v.frame(); f && internal::nifti_keeps_frame(v)) {
    const double flip = f->space == kLps ? -1.0 : 1.0;  // LPS -> RAS: negate x and y
    std::array<std::array<double, 3>, 3> unit{};        // unit[c]: axis c's direction in RAS
    std::array<double, 3> len{1, 1, 1}, origin{};
    for (std::size_t c = 0; c < 3; ++c) {
      if (static_cast<int>(c) < spatial) {
        const auto& d = f->directions[c];
        len[c] = direction_length(d);
        for (std::size_t r = 0; r < 3; ++r) unit[c][r] = (r < 2 ? flip : 1.0) * d[r] / len[c];
      } else {
        // A missing axis (a 2-D slice of a 3-D frame): the unit vector along it orthogonal to
        // the axes before it, so that an orthogonal slice keeps its qform (e_c when that is).
        for (std::size_t e : {c, std::size_t{0}, std::size_t{1}, std::size_t{2}}) {
          std::array<double, 3> u{};
          u[e] = 1;
          for (std::size_t i = 0; i < c; ++i) {
            const double d = unit[i][0] * u[0] + unit[i][1] * u[1] + unit[i][2] * u[2];
            for (std::size_t r = 0; r < 3; ++r) u[r] -= d * unit[i][r];
          }
          const double n = std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
          if (n > 0.5) {
            for (std::size_t r = 0; r < 3; ++r) unit[c][r] = u[r] / n;
            break;
          }
        }
      }
    }
    for (std::size_t r = 0; r < 3; ++r) origin[r] = f->origin.empty() ? 0.0 : (r < 2 ? flip : 1.0) * f->origin[r];
    for (std::size_t r = 0; r < 3; ++r) {
      for (std::size_t c = 0; c < 3; ++c) put_real(L.srow + w * (4 * r + c), unit[c][r] * len[c]);
      put_real(L.srow + w * (4 * r + 3), origin[r]);
    }
    put_int(L.sform, xform_code, false);
    // A sheared sform gets the qform of its nearest rotation, as nifti1_io writes it: readers
    // that take only a rigid qform (ITK) keep an orientation.
    std::optional<std::array<double, 4>> q = quaternion_of(unit);
    if (!q)
      if (auto rot = nearest_rotation(unit)) q = quaternion_of(*rot);
    if (q) {
      for (std::size_t i = 0; i < 3; ++i) put_real(L.quatern + w * i, (*q)[i]);
      for (std::size_t i = 0; i < 3; ++i) put_real(L.qoffset + w * i, origin[i]);
      put_real(L.pixdim, (*q)[3]);  // qfac
      for (std::size_t j = 0; j < static_cast<std::size_t>(spatial); ++j) put_real(L.pixdim + w * (j + 1), len[j]);
      put_int(L.qform, xform_code, false);
    }
  }
  std::memcpy(h.b.data() + L.magic, v2 ? "n+2\0\r\n\032\n" : "n+1\0", v2 ? 8 : 4);

  std::vector<uint8_t> bytes = std::move(h.b);
  std::vector<uint8_t> scratch;
  const auto samples = internal::samples_little_endian(v, scratch);
  // Header and samples one after the other: no copy of the volume into one buffer.
  const std::span<const uint8_t> parts[2] = {bytes, samples};
  if (!gz) return internal::write_file_atomic(path, parts);
  auto z = internal::gzip_bytes(parts);
  if (!z) return z.status();
  return write_file_atomic(path, z.value());
}

}  // namespace mdt
