// MetaImage reader and writer (ITK's MetaIO text header, https://itk.org/Wiki/ITK/MetaIO):
// .mha (the data after the header, ElementDataFile = LOCAL) and .mhd (a data file named by
// ElementDataFile), raw or zlib-compressed (CompressedData), either byte order, scalar
// sample types. Offset, TransformMatrix and ElementSpacing give Volume::frame() in ITK's
// LPS space (3-D) or an unnamed space of the volume's rank.
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "internal/text.hpp"
#include "internal/volume_io.hpp"
#include "mdt/io.hpp"

namespace mdt {
namespace {

namespace fs = std::filesystem;

constexpr std::size_t kMaxLineBytes = 1 << 16;
constexpr std::size_t kMaxHeaderBytes = 1 << 20;
constexpr const char* kLps = "left-posterior-superior";
constexpr const char* kRas = "right-anterior-superior";

using internal::File;
using internal::format_double;
using internal::lower;
using internal::split_ws;
using internal::trim;
Result<File> open_file(const std::string& path) { return internal::open_regular_file(path); }

struct ElementType {
  const char* name;
  SampleType type;
};
constexpr std::array<ElementType, 8> kTypes{{{"MET_UCHAR", SampleType::u8},
                                             {"MET_CHAR", SampleType::i8},
                                             {"MET_USHORT", SampleType::u16},
                                             {"MET_SHORT", SampleType::i16},
                                             {"MET_UINT", SampleType::u32},
                                             {"MET_INT", SampleType::i32},
                                             {"MET_FLOAT", SampleType::f32},
                                             {"MET_DOUBLE", SampleType::f64}}};

struct Header {
  int ndims = 0;
  std::vector<uint64_t> dims;
  std::optional<SampleType> type;
  std::vector<double> spacing, offset, matrix;
  bool msb = false, compressed = false;
  int64_t header_size = 0;  // for a data file: bytes before the data (-1: the data end the file)
  std::string data_file;    // "LOCAL" or a file name
  std::vector<double> element_size;  // ElementSize: the spacing where ElementSpacing is absent
  std::vector<std::pair<std::string, std::string>> extra;  // fields we do not interpret
};

Status parse_err(const std::string& what, std::size_t line, const std::string& msg) {
  return {Error::parse_error, what + ": line " + std::to_string(line) + ": " + msg};
}

Status parse_numbers(const std::string& what, std::size_t line, std::string_view key, std::string_view value,
                     std::size_t count, std::vector<double>& out) {
  out.clear();
  for (auto w : split_ws(value)) {
    double d = 0;
    const auto r = std::from_chars(w.data(), w.data() + w.size(), d);
    if (r.ec != std::errc() || r.ptr != w.data() + w.size() || !std::isfinite(d))
      return parse_err(what, line, std::string(key) + ": '" + std::string(w.substr(0, 40)) + "' is not a finite number");
    out.push_back(d);
  }
  if (count && out.size() != count)
    return parse_err(what, line, std::string(key) + " has " + std::to_string(out.size()) + " values, not " +
                                     std::to_string(count));
  return Status::ok();
}

Result<bool> parse_bool(const std::string& what, std::size_t line, std::string_view key, std::string_view value) {
  const std::string v = lower(value);
  if (v == "true" || v == "1") return true;
  if (v == "false" || v == "0") return false;
  return parse_err(what, line, std::string(key) + " is '" + std::string(value.substr(0, 40)) + "', not True or False");
}

// Reads header lines up to and including ElementDataFile; `f` is left at the byte after it.
Result<Header> read_header(std::FILE* f, const std::string& what) {
  Header h;
  std::size_t line_no = 0, total = 0;
  std::string line;
  bool have_dims = false, have_type = false, have_ndims = false;
  while (true) {
    line.clear();
    int c;
    while ((c = std::fgetc(f)) != EOF && c != '\n') {
      if (line.size() >= kMaxLineBytes) return parse_err(what, line_no + 1, "line longer than 64 KiB");
      line.push_back(static_cast<char>(c));
    }
    if (c == EOF && std::ferror(f)) return Status{Error::io_read, "cannot read " + what};
    if (c == EOF && line.empty()) return Status{Error::parse_error, what + ": the header ends without ElementDataFile"};
    ++line_no;
    total += line.size() + 1;
    if (total > kMaxHeaderBytes) return Status{Error::parse_error, what + ": header longer than 1 MiB (no ElementDataFile?)"};
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::string_view l = trim(line);
    if (l.empty()) continue;
    const auto eq = l.find('=');
    if (eq == std::string_view::npos) {
      if (line_no == 1) return Status{Error::parse_error, what + ": not a MetaImage header (no 'Key = Value' first line)"};
      // Binary bytes where a field was due (a NUL, or a quarter of the bytes control codes):
      // the samples began with no ElementDataFile line.
      const auto controls = std::count_if(l.begin(), l.end(), [](char ch) {
        const auto u = static_cast<unsigned char>(ch);
        return (u < 0x20 && u != '\t' && u != '\r') || u == 0x7f;
      });
      if (l.find('\0') != std::string_view::npos || 4 * static_cast<std::size_t>(controls) >= l.size())
        return parse_err(what, line_no, "binary data before any ElementDataFile line (the header must end with one)");
      return parse_err(what, line_no, "no '=' in '" + std::string(l.substr(0, 40)) + "'");
    }
    const std::string_view key = trim(l.substr(0, eq)), value = trim(l.substr(eq + 1));
    const std::string k = lower(key);
    if (k == "objecttype") {
      if (lower(value) != "image")
        return Status{Error::unsupported, what + ": ObjectType " + std::string(value.substr(0, 40)) + " (only Image is read)"};
    } else if (k == "ndims") {
      // Once only: the fields sized by it (DimSize, ElementSpacing, ...) were checked against it.
      if (have_ndims) return parse_err(what, line_no, "NDims is given twice");
      const auto w = split_ws(value);
      int n = 0;
      if (w.size() != 1 || std::from_chars(w[0].data(), w[0].data() + w[0].size(), n).ptr != w[0].data() + w[0].size() ||
          n < 1 || n > kMaxDims)
        return parse_err(what, line_no, "NDims '" + std::string(value.substr(0, 40)) + "' is not 1..8");
      h.ndims = n;
      have_ndims = true;
    } else if (k == "dimsize") {
      if (!have_ndims) return parse_err(what, line_no, "DimSize before NDims");
      h.dims.clear();
      for (auto w : split_ws(value)) {
        uint64_t n = 0;
        if (std::from_chars(w.data(), w.data() + w.size(), n).ptr != w.data() + w.size() || n == 0)
          return parse_err(what, line_no, "DimSize '" + std::string(w.substr(0, 40)) + "' is not a positive integer");
        h.dims.push_back(n);
      }
      if (h.dims.size() != static_cast<std::size_t>(h.ndims))
        return parse_err(what, line_no, "DimSize has " + std::to_string(h.dims.size()) + " values, not NDims = " +
                                            std::to_string(h.ndims));
      have_dims = true;
    } else if (k == "elementtype") {
      const std::string v(value);
      for (const auto& t : kTypes)
        if (v == t.name) h.type = t.type;
      if (!h.type)
        return Status{Error::unsupported, what + ": ElementType " + v.substr(0, 40) +
                                              " (MET_UCHAR, MET_CHAR, MET_USHORT, MET_SHORT, MET_UINT, MET_INT, "
                                              "MET_FLOAT and MET_DOUBLE are read)"};
      have_type = true;
    } else if (k == "elementnumberofchannels") {
      if (trim(value) != "1")
        return Status{Error::unsupported, what + ": ElementNumberOfChannels " + std::string(value.substr(0, 40)) +
                                              " (scalar volumes only)"};
    } else if (k == "binarydata") {
      auto b = parse_bool(what, line_no, key, value);
      if (!b) return b.status();
      if (!*b) return Status{Error::unsupported, what + ": BinaryData = False (ASCII samples are not read)"};
    } else if (k == "binarydatabyteordermsb" || k == "elementbyteordermsb") {
      auto b = parse_bool(what, line_no, key, value);
      if (!b) return b.status();
      h.msb = *b;
    } else if (k == "compresseddata") {
      auto b = parse_bool(what, line_no, key, value);
      if (!b) return b.status();
      h.compressed = *b;
    } else if (k == "elementspacing") {
      if (!have_ndims) return parse_err(what, line_no, "ElementSpacing before NDims");
      if (auto st = parse_numbers(what, line_no, key, value, static_cast<std::size_t>(h.ndims), h.spacing); !st) return st;
      for (double s : h.spacing)
        if (!(s > 0)) return parse_err(what, line_no, "ElementSpacing values must be positive");
    } else if (k == "offset" || k == "origin" || k == "position") {
      if (!have_ndims) return parse_err(what, line_no, std::string(key) + " before NDims");
      if (auto st = parse_numbers(what, line_no, key, value, static_cast<std::size_t>(h.ndims), h.offset); !st) return st;
    } else if (k == "transformmatrix" || k == "rotation" || k == "orientation") {
      if (!have_ndims) return parse_err(what, line_no, std::string(key) + " before NDims");
      if (auto st = parse_numbers(what, line_no, key, value, static_cast<std::size_t>(h.ndims * h.ndims), h.matrix); !st)
        return st;
    } else if (k == "headersize") {
      int64_t n = 0;
      const auto w = trim(value);
      if (std::from_chars(w.data(), w.data() + w.size(), n).ptr != w.data() + w.size() || n < -1 || n > (int64_t{1} << 50))
        return parse_err(what, line_no, "HeaderSize '" + std::string(w.substr(0, 40)) + "' is not -1 or a byte count");
      h.header_size = n;
    } else if (k == "elementdatafile") {
      h.data_file = std::string(value);
      if (h.data_file.empty()) return parse_err(what, line_no, "ElementDataFile is empty");
      break;
    } else if (k == "elementsize") {
      // The voxel's extent: MetaIO takes it as the spacing where ElementSpacing is not given.
      if (!have_ndims) return parse_err(what, line_no, "ElementSize before NDims");
      if (auto st = parse_numbers(what, line_no, key, value, static_cast<std::size_t>(h.ndims), h.element_size); !st)
        return st;
      for (double s : h.element_size)
        if (!(s > 0)) return parse_err(what, line_no, "ElementSize values must be positive");
    } else if (k == "compresseddatasize" || k == "centerofrotation" || k == "anatomicalorientation" ||
               k == "elementmin" || k == "elementmax") {
      // Derived or advisory: not kept (the writer derives what it writes).
    } else {
      if (key.empty() || key.find(":=") != std::string_view::npos) return parse_err(what, line_no, "bad key");
      h.extra.emplace_back(std::string(key), std::string(value));
    }
  }
  if (!have_ndims || !have_dims) return Status{Error::parse_error, what + ": NDims and DimSize are required"};
  // Every sized field has NDims (NDims^2) values: each was checked when read, and NDims is set once.
  const auto n = static_cast<std::size_t>(h.ndims);
  if (h.dims.size() != n || (!h.spacing.empty() && h.spacing.size() != n) || (!h.offset.empty() && h.offset.size() != n) ||
      (!h.matrix.empty() && h.matrix.size() != n * n))
    return Status{Error::bound_violated, what + ": header fields disagree with NDims (a bug)"};
  if (!have_type) return Status{Error::parse_error, what + ": ElementType is required"};
  if (h.spacing.empty()) h.spacing = h.element_size;
  return h;
}

Status inflate_into(std::FILE* f, uint8_t* dst, uint64_t need, const std::string& what) {
  z_stream zs{};
  if (inflateInit2(&zs, 15 + 32) != Z_OK) return {Error::corrupt_data, "zlib inflateInit2 failed"};
  struct Guard {
    z_stream* z;
    ~Guard() { inflateEnd(z); }
  } guard{&zs};
  std::vector<uint8_t> in(1 << 16);
  uint64_t produced = 0;
  bool end = false;
  while (produced < need && !end) {
    if (zs.avail_in == 0) {
      const std::size_t got = std::fread(in.data(), 1, in.size(), f);
      if (got == 0) {
        if (std::ferror(f)) return {Error::io_read, "cannot read " + what};
        break;
      }
      zs.next_in = in.data();
      zs.avail_in = static_cast<uInt>(got);
    }
    const uint64_t room = std::min<uint64_t>(need - produced, uint64_t{1} << 30);
    zs.next_out = dst + produced;
    zs.avail_out = static_cast<uInt>(room);
    const int rc = inflate(&zs, Z_NO_FLUSH);
    produced += room - zs.avail_out;
    if (rc == Z_STREAM_END) end = true;
    else if (rc == Z_DATA_ERROR || rc == Z_NEED_DICT || rc == Z_MEM_ERROR)
      return {Error::corrupt_data, what + ": compressed data is corrupt (" + std::string(zs.msg ? zs.msg : "inflate error") + ")"};
    else if (rc == Z_BUF_ERROR && zs.avail_in != 0)
      return {Error::corrupt_data, what + ": compressed data made no progress"};
  }
  if (produced < need)
    return {Error::short_data, what + ": compressed data inflates to " + std::to_string(produced) + " bytes but " +
                                   std::to_string(need) + " are expected" + (end ? "" : " (the stream is truncated)")};
  return Status::ok();
}

Status read_exact(std::FILE* f, uint8_t* dst, uint64_t need, const std::string& what) {
  uint64_t done = 0;
  while (done < need) {
    const std::size_t n = static_cast<std::size_t>(std::min<uint64_t>(need - done, uint64_t{1} << 30));
    const std::size_t got = std::fread(dst + done, 1, n, f);
    done += got;
    if (got < n) {
      if (std::ferror(f)) return {Error::io_read, "cannot read " + what};
      return {Error::short_data, what + " holds " + std::to_string(done) + " data bytes but " + std::to_string(need) +
                                     " are expected"};
    }
  }
  return Status::ok();
}

std::string data_path(const std::string& header_path, const std::string& name) {
  fs::path p(name);
  if (p.is_relative()) p = fs::path(header_path).parent_path() / p;
  return p.string();
}

Status check_data_file_name(const Header& h, const std::string& what) {
  const std::string l = lower(h.data_file);
  if (l == "local") return Status::ok();
  if (l.rfind("list", 0) == 0 && (l.size() == 4 || std::isspace(static_cast<unsigned char>(l[4]))))
    return {Error::unsupported, what + ": ElementDataFile = LIST (one file per slice) is not read"};
  if (h.data_file.find('%') != std::string::npos && split_ws(h.data_file).size() > 1)
    return {Error::unsupported, what + ": ElementDataFile names a numbered file series, which is not read"};
  return Status::ok();
}

bool plain_key(const std::string& k) {
  if (k.empty() || k.size() > 64) return false;
  return std::all_of(k.begin(), k.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '.' || c == '-';
  });
}

}  // namespace

Result<std::string> metaimage_data_file(const std::string& path) {
  auto f = open_file(path);
  if (!f) return f.status();
  auto h = read_header(f->get(), path);
  if (!h) return h.status();
  if (lower(h->data_file) == "local") return std::string{};
  if (auto st = check_data_file_name(*h, path); !st) return st;
  return data_path(path, h->data_file);
}

Result<Volume> read_metaimage(const std::string& path, const VolumeLimits& limits) {
  auto opened = open_file(path);
  if (!opened) return opened.status();
  auto parsed = read_header(opened->get(), path);
  if (!parsed) return parsed.status();
  const Header& h = parsed.value();
  if (auto st = check_data_file_name(h, path); !st) return st;

  // The size first, the volume once the data are known to be there: a 100-byte file claiming
  // 2000^3 floats reported a failed allocation of 32 GB, not a short file.
  auto need_bytes = volume_byte_size(*h.type, h.dims, limits);
  if (!need_bytes) return need_bytes.status();
  const uint64_t need = need_bytes.value();
  std::optional<SpaceFrame> frame;
  const int k = h.ndims;
  std::vector<double> spacing = h.spacing.empty() ? std::vector<double>(static_cast<std::size_t>(k), 1.0) : h.spacing;
  if (!h.offset.empty() || !h.matrix.empty()) {
    SpaceFrame fr;
    fr.space = k == 3 ? kLps : "";
    fr.dimension = k;
    fr.origin = h.offset.empty() ? std::vector<double>(static_cast<std::size_t>(k), 0.0) : h.offset;
    for (int j = 0; j < k; ++j) {
      std::vector<double> d(static_cast<std::size_t>(k));
      for (int r = 0; r < k; ++r) {
        const double m = h.matrix.empty() ? (r == j ? 1.0 : 0.0) : h.matrix[static_cast<std::size_t>(j * k + r)];
        d[static_cast<std::size_t>(r)] = m * spacing[static_cast<std::size_t>(j)];
      }
      if (std::all_of(d.begin(), d.end(), [](double x) { return x == 0; }))
        return Status{Error::corrupt_data, path + ": TransformMatrix row " + std::to_string(j) + " is zero"};
      spacing[static_cast<std::size_t>(j)] = direction_length(d);
      fr.directions.push_back(std::move(d));
    }
    if (auto st = check_space_frame(fr, k); !st) return Status{Error::corrupt_data, path + ": " + st.message()};
    frame = std::move(fr);
  }
  if (auto st = check_metadata(h.extra); !st) return Status{Error::parse_error, path + ": " + st.message()};

  const bool local = lower(h.data_file) == "local";
  const std::string what = local ? path : data_path(path, h.data_file);
  File data;
  std::FILE* f = opened->get();
  // LOCAL data follows the header, which it may not overlap.
  uint64_t data_start = 0;
  if (local) {
    const off_t at = ftello(f);
    if (at < 0) return Status{Error::io_read, "cannot read " + what};
    data_start = static_cast<uint64_t>(at);
  } else {
    auto d = open_file(what);
    if (!d) return d.status();
    data = std::move(d.value());
    f = data.get();
  }
  // Raw data: the file must hold them all, checked before the volume is allocated (for a
  // regular file; a pipe is read to its end).
  uint64_t size = 0;
  bool sized = false;
  if (!h.compressed) {
    struct stat st{};
    if (::fstat(::fileno(f), &st) != 0) return Status{Error::io_read, "cannot stat " + what};
    size = static_cast<uint64_t>(st.st_size);
    sized = S_ISREG(st.st_mode);
  }
  auto short_data = [&] {
    return Status{Error::short_data, what + " holds " + std::to_string(size - std::min(size, data_start)) + " data bytes" +
                                         (local ? " after its header" : "") + " but " + std::to_string(need) +
                                         " are expected"};
  };
  // HeaderSize, as MetaIO reads it: the data start at that byte of the data file (for LOCAL,
  // of the .mha itself), or for -1 end the file.
  if (h.header_size == -1 && !h.compressed) {
    if (size < data_start + need) return short_data();
    data_start = size - need;
    if (fseeko(f, static_cast<off_t>(data_start), SEEK_SET) != 0) return Status{Error::io_read, "cannot seek in " + what};
  } else if (h.header_size > 0) {
    if (static_cast<uint64_t>(h.header_size) < data_start)
      return Status{Error::corrupt_data, what + ": HeaderSize " + std::to_string(h.header_size) +
                                             " falls inside the header, which ends at byte " + std::to_string(data_start)};
    if (fseeko(f, static_cast<off_t>(h.header_size), SEEK_SET) != 0) return Status{Error::io_read, "cannot seek in " + what};
    data_start = static_cast<uint64_t>(h.header_size);
  }
  if (sized && (size < data_start || size - data_start < need)) return short_data();
  auto made = Volume::create(*h.type, h.dims, limits);
  if (!made) return made.status();
  Volume v = std::move(made.value());
  // ElementSpacing values are positive and finite (read_header); a TransformMatrix row scaled
  // by them can still have a length past the double range.
  if (auto st = v.set_spacing(std::move(spacing)); !st) return Status{Error::corrupt_data, path + ": " + st.message()};
  if (frame) v.set_frame(std::move(*frame));
  v.set_metadata(h.extra);
  if (h.compressed) {
    if (auto st = inflate_into(f, v.data(), v.byte_size(), what); !st) return st;
  } else if (auto st = read_exact(f, v.data(), v.byte_size(), what); !st) {
    return st;
  }
  if ((h.msb ? Endian::big : Endian::little) != internal::host_endian())
    internal::byte_swap_samples(v.data(), v.byte_size(), sample_size(v.type()));
  return v;
}

bool internal::metaimage_keeps_frame(const Volume& v) noexcept {
  const auto& f = v.frame();
  const auto k = static_cast<std::size_t>(v.rank());
  return !f || (f->dimension == v.rank() && f->directions.size() == k &&
                std::all_of(f->directions.begin(), f->directions.end(), [k](const auto& d) { return d.size() == k; }) &&
                (f->origin.empty() || f->origin.size() == k) &&
                (f->space.empty() || f->space == kLps || f->space == kRas));
}

Status write_metaimage(const Volume& v, const std::string& path, const MetaImageWriteOptions& opt) {
  if (v.rank() == 0) return {Error::invalid_argument, "cannot write an empty volume"};
  const std::string ext = lower(fs::path(path).extension().string());
  if (ext != ".mha" && ext != ".mhd") return {Error::invalid_argument, path + ": a MetaImage file is written as .mha or .mhd"};
  const int k = v.rank();
  // The data: the samples little-endian (no copy on a little-endian host), or their zlib stream.
  std::vector<uint8_t> scratch, z;
  std::span<const uint8_t> samples = internal::samples_little_endian(v, scratch);
  if (opt.compress) {
    if (samples.size() > (uint64_t{1} << 32)) return {Error::unsupported, "compressed MetaImage data over 4 GiB"};
    uLongf n = compressBound(static_cast<uLong>(samples.size()));
    z.resize(n);
    if (compress2(z.data(), &n, samples.data(), static_cast<uLong>(samples.size()), Z_DEFAULT_COMPRESSION) != Z_OK)
      return {Error::invalid_argument, "zlib compress2 failed"};
    z.resize(n);
    scratch.clear();
    scratch.shrink_to_fit();
    samples = z;
  }
  std::string hd = "ObjectType = Image\nNDims = " + std::to_string(k) + "\nBinaryData = True\n" +
                   "BinaryDataByteOrderMSB = False\nCompressedData = " + (opt.compress ? "True" : "False") + "\n";
  if (opt.compress) hd += "CompressedDataSize = " + std::to_string(samples.size()) + "\n";
  std::vector<double> spacing = v.spacing();
  // The frame: every axis spatial, in a space of the volume's rank (3-D: LPS, or RAS flipped).
  if (const auto& f = v.frame(); f && internal::metaimage_keeps_frame(v)) {
    const bool ras = f->space == kRas;
    auto flip = [&](int r) { return ras && r < 2 ? -1.0 : 1.0; };
    std::string tm = "TransformMatrix =", off = "Offset =";
    for (int j = 0; j < k; ++j) {
      const auto& d = f->directions[static_cast<std::size_t>(j)];
      const double len = direction_length(d);
      spacing[static_cast<std::size_t>(j)] = len;
      for (int r = 0; r < k; ++r) tm.append(" ").append(format_double(flip(r) * d[static_cast<std::size_t>(r)] / len));
    }
    for (int r = 0; r < k; ++r)
      off.append(" ").append(format_double(f->origin.empty() ? 0.0 : flip(r) * f->origin[static_cast<std::size_t>(r)]));
    hd += tm + "\n" + off + "\n";
  }
  hd += "ElementSpacing =";
  for (double s : spacing) hd.append(" ").append(format_double(s));
  hd += "\nDimSize =";
  for (int j = 0; j < k; ++j) hd.append(" ").append(std::to_string(v.dim(j)));
  hd += "\n";
  for (const auto& [key, value] : v.metadata()) {
    static const char* reserved[] = {"objecttype", "ndims", "dimsize", "elementtype", "elementdatafile", "binarydata",
                                     "binarydatabyteordermsb", "elementbyteordermsb", "compresseddata",
                                     "compresseddatasize", "elementspacing", "offset", "origin", "position",
                                     "transformmatrix", "rotation", "orientation", "headersize",
                                     "elementnumberofchannels", "centerofrotation", "anatomicalorientation"};
    const std::string lkey = lower(key);
    if (!plain_key(key) || std::any_of(std::begin(reserved), std::end(reserved), [&lkey](const char* r) { return lkey == r; }))
      continue;
    hd += key + " = " + value + "\n";
  }
  const char* type_name = nullptr;
  for (const auto& t : kTypes)
    if (t.type == v.type()) type_name = t.name;
  hd += std::string("ElementType = ") + type_name + "\n";
  if (ext == ".mha") {
    hd += "ElementDataFile = LOCAL\n";
    const std::span<const uint8_t> parts[2] = {
        std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(hd.data()), hd.size()), samples};
    return internal::write_file_atomic(path, parts);
  }
  fs::path data = path;
  data.replace_extension(opt.compress ? ".zraw" : ".raw");
  if (data.filename().string().find_first_of(std::string("\n\r\0", 3)) != std::string::npos)
    return {Error::invalid_argument, "the data file name " + data.filename().string() +
                                         " holds a line break: the header's ElementDataFile could not name it"};
  hd += "ElementDataFile = " + data.filename().string() + "\n";
  // Data first, then the header: both replace their files only once both are written.
  auto tmp_data = internal::write_temp_file(data.string(), samples);
  if (!tmp_data) return tmp_data.status();
  auto tmp_head = internal::write_temp_file(path, std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(hd.data()), hd.size()));
  if (!tmp_head) {
    internal::discard_temp_file(tmp_data.value());
    return tmp_head.status();
  }
  return internal::commit_temp_pair(tmp_data.value(), data.string(), tmp_head.value(), path);
}

}  // namespace mdt
