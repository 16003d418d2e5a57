// TIFF stacks through libtiff: each page (image file directory) of one sample per pixel is a
// z slice; an ImageJ hyperstack description ("slices=", "frames=") makes a 4-D series; the
// resolution tags and ImageJ's "spacing=" and "unit=" give the spacing. libtiff's messages go
// to a per-file handler (the library never prints): the first error names the problem.
#include <tiffio.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "internal/text.hpp"
#include "internal/volume_io.hpp"
#include "mdt/io.hpp"

namespace mdt {
namespace {

// The first error (and warning) libtiff reports for one open file.
struct Messages {
  std::string error;
};
int on_error(TIFF*, void* user, const char* module, const char* fmt, va_list ap) {
  auto* m = static_cast<Messages*>(user);
  if (m && m->error.empty()) {
    char buf[512];
    std::vsnprintf(buf, sizeof buf, fmt, ap);
    m->error = (module && *module ? std::string(module) + ": " : std::string()) + buf;
    std::replace(m->error.begin(), m->error.end(), '\n', ' ');
  }
  return 1;  // handled: nothing reaches libtiff's global handler (stderr)
}
int on_warning(TIFF*, void*, const char*, const char*, va_list) { return 1; }

struct Options {
  TIFFOpenOptions* o = TIFFOpenOptionsAlloc();
  explicit Options(Messages& m) {
    TIFFOpenOptionsSetErrorHandlerExtR(o, on_error, &m);
    TIFFOpenOptionsSetWarningHandlerExtR(o, on_warning, &m);
  }
  ~Options() { TIFFOpenOptionsFree(o); }
  Options(const Options&) = delete;
  Options& operator=(const Options&) = delete;
};

struct Closer {
  void operator()(TIFF* t) const noexcept { TIFFClose(t); }
};
using Tiff = std::unique_ptr<TIFF, Closer>;

std::string with_libtiff(const std::string& what, const Messages& m) {
  return m.error.empty() ? what : what + " (libtiff: " + m.error + ")";
}

Result<SampleType> type_of(uint16_t bits, uint16_t format, const std::string& what) {
  struct Row {
    uint16_t bits, format;
    SampleType t;
  };
  static constexpr Row rows[] = {{8, SAMPLEFORMAT_UINT, SampleType::u8},    {8, SAMPLEFORMAT_INT, SampleType::i8},
                                 {16, SAMPLEFORMAT_UINT, SampleType::u16},  {16, SAMPLEFORMAT_INT, SampleType::i16},
                                 {32, SAMPLEFORMAT_UINT, SampleType::u32},  {32, SAMPLEFORMAT_INT, SampleType::i32},
                                 {32, SAMPLEFORMAT_IEEEFP, SampleType::f32}, {64, SAMPLEFORMAT_IEEEFP, SampleType::f64}};
  for (const auto& r : rows)
    if (r.bits == bits && r.format == format) return r.t;
  const char* kind = format == SAMPLEFORMAT_UINT ? "unsigned" : format == SAMPLEFORMAT_INT ? "signed"
                     : format == SAMPLEFORMAT_IEEEFP ? "float" : "complex or undefined";
  return Status{Error::unsupported, what + ": " + std::to_string(bits) + "-bit " + kind +
                                        " samples (8/16/32-bit integers and 32/64-bit floats are read)"};
}

// What a stack's pages must share: extents and sample layout (libtiff's defaults where absent).
struct PageShape {
  uint32_t w = 0, h = 0;
  uint16_t spp = 1, bits = 8, format = SAMPLEFORMAT_UINT;
  bool operator==(const PageShape&) const = default;
};
PageShape shape_of(TIFF* t) {
  PageShape s;
  TIFFGetField(t, TIFFTAG_IMAGEWIDTH, &s.w);
  TIFFGetField(t, TIFFTAG_IMAGELENGTH, &s.h);
  TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLESPERPIXEL, &s.spp);
  TIFFGetFieldDefaulted(t, TIFFTAG_BITSPERSAMPLE, &s.bits);
  TIFFGetFieldDefaulted(t, TIFFTAG_SAMPLEFORMAT, &s.format);
  return s;
}

// One value of ImageJ's description ("key=value" lines), or "" when absent.
std::string imagej_value(const std::string& desc, const std::string& key) {
  std::size_t at = 0;
  while (at < desc.size()) {
    const std::size_t end = std::min(desc.find('\n', at), desc.size());
    const std::string line = desc.substr(at, end - at);
    if (line.rfind(key + "=", 0) == 0) return line.substr(key.size() + 1);
    at = end + 1;
  }
  return {};
}

uint64_t imagej_count(const std::string& desc, const std::string& key) {
  const std::string v = imagej_value(desc, key);
  if (v.empty() || v.size() > 12 || !std::all_of(v.begin(), v.end(), [](char c) { return c >= '0' && c <= '9'; })) return 0;
  return std::stoull(v);
}

// ---- An in-memory file for libtiff's writer (so the result goes through write_file_atomic).
struct MemFile {
  std::vector<uint8_t> bytes;
  uint64_t pos = 0;
};
tmsize_t mem_read(thandle_t h, void* buf, tmsize_t n) {
  auto* m = static_cast<MemFile*>(h);
  const uint64_t avail = m->pos < m->bytes.size() ? m->bytes.size() - m->pos : 0;
  const uint64_t k = std::min<uint64_t>(avail, static_cast<uint64_t>(n));
  std::memcpy(buf, m->bytes.data() + m->pos, k);
  m->pos += k;
  return static_cast<tmsize_t>(k);
}
tmsize_t mem_write(thandle_t h, void* buf, tmsize_t n) {
  auto* m = static_cast<MemFile*>(h);
  const uint64_t end = m->pos + static_cast<uint64_t>(n);
  if (end > m->bytes.size()) m->bytes.resize(end);
  std::memcpy(m->bytes.data() + m->pos, buf, static_cast<std::size_t>(n));
  m->pos = end;
  return n;
}
toff_t mem_seek(thandle_t h, toff_t off, int whence) {
  auto* m = static_cast<MemFile*>(h);
  const uint64_t base = whence == SEEK_CUR ? m->pos : whence == SEEK_END ? m->bytes.size() : 0;
  m->pos = base + off;
  return m->pos;
}
int mem_close(thandle_t) { return 0; }
toff_t mem_size(thandle_t h) { return static_cast<MemFile*>(h)->bytes.size(); }
int mem_map(thandle_t, void**, toff_t*) { return 0; }
void mem_unmap(thandle_t, void*, toff_t) {}

}  // namespace

Result<Volume> read_tiff(const std::string& path, const VolumeLimits& limits) {
  auto fd = internal::open_regular_nowait(path);
  if (!fd) return fd.status();
  Messages msg;
  Options opt(msg);
  // A hostile header may declare huge strips: no single allocation above the volume's size.
  TIFFOpenOptionsSetMaxSingleMemAlloc(opt.o, static_cast<tmsize_t>(std::min<uint64_t>(limits.max_samples * 8 + (1 << 20),
                                                                                        uint64_t{1} << 40)));
  Tiff t(TIFFFdOpenExt(fd.value(), path.c_str(), "rm", opt.o));  // "m": read, no memory mapping
  if (!t) {
    ::close(fd.value());
    return {Error::parse_error, with_libtiff(path + ": not a readable TIFF file", msg)};
  }
  // The pages: every directory, each one slice of the same size and type.
  const tdir_t pages = TIFFNumberOfDirectories(t.get());
  if (pages == 0) return {Error::parse_error, with_libtiff(path + ": the TIFF file has no image", msg)};
  const PageShape first = shape_of(t.get());
  const uint32_t w = first.w, h = first.h;
  const uint16_t spp = first.spp, bits = first.bits, format = first.format;
  if (w == 0 || h == 0) return {Error::corrupt_data, with_libtiff(path + ": page 0 has no width or height", msg)};
  if (spp != 1)
    return {Error::unsupported, path + ": " + std::to_string(spp) + " samples per pixel (RGB or multi-channel); scalar "
                                           "pages (one sample per pixel) are read"};
  auto type = type_of(bits, format, path);
  if (!type) return type.status();

  std::vector<uint64_t> dims{w, h};
  char* desc_c = nullptr;
  std::string desc;
  if (TIFFGetField(t.get(), TIFFTAG_IMAGEDESCRIPTION, &desc_c) && desc_c) desc = desc_c;
  const bool imagej = desc.rfind("ImageJ=", 0) == 0;
  const uint64_t channels = imagej ? std::max<uint64_t>(1, imagej_count(desc, "channels")) : 1;
  const uint64_t frames = imagej ? std::max<uint64_t>(1, imagej_count(desc, "frames")) : 1;
  if (channels != 1) return {Error::unsupported, path + ": an ImageJ hyperstack of " + std::to_string(channels) + " channels"};
  if (pages > 1) {
    if (frames > 1 && pages % frames == 0) {
      dims.push_back(pages / frames);
      dims.push_back(frames);
    } else {
      dims.push_back(pages);
    }
  }
  auto made = Volume::create(*type, dims, limits);
  if (!made) return made.status();
  Volume v = std::move(made.value());

  // Spacing: 1 / resolution in x and y; ImageJ's spacing= in z (and finterval= in t).
  std::vector<double> spacing(dims.size(), 1.0);
  float xr = 0, yr = 0;
  if (TIFFGetField(t.get(), TIFFTAG_XRESOLUTION, &xr) && std::isfinite(xr) && xr > 0) spacing[0] = 1.0 / xr;
  if (TIFFGetField(t.get(), TIFFTAG_YRESOLUTION, &yr) && std::isfinite(yr) && yr > 0) spacing[1] = 1.0 / yr;
  std::string unit;
  uint16_t res_unit = RESUNIT_INCH;
  TIFFGetFieldDefaulted(t.get(), TIFFTAG_RESOLUTIONUNIT, &res_unit);
  // The ResolutionUnit names a unit only when there is a resolution to measure.
  if (xr > 0 || yr > 0) unit = res_unit == RESUNIT_CENTIMETER ? "cm" : res_unit == RESUNIT_INCH ? "in" : "";
  if (imagej) {
    if (std::string u = imagej_value(desc, "unit"); !u.empty() && u.size() < 256) unit = u == "\\u00B5m" ? "um" : u;
    // A positive finite number under `key`, else 0.
    auto positive = [&desc](const char* key) {
      const std::string text = imagej_value(desc, key);
      const double x = text.empty() ? 0 : std::strtod(text.c_str(), nullptr);
      return std::isfinite(x) && x > 0 ? x : 0.0;
    };
    if (const double z = positive("spacing"); dims.size() >= 3 && z > 0) spacing[2] = z;
    if (const double f = positive("finterval"); dims.size() == 4 && f > 0) spacing[3] = f;
  }
  // Every entry is 1 or a positive finite value read above.
  if (auto st = v.set_spacing(std::move(spacing)); !st) return Status{Error::corrupt_data, path + ": " + st.message()};
  // The Orientation tag (where row 0 and column 0 lie on a display) is kept, not applied: the
  // samples stay in stored order, as ImageJ, Fiji and tifffile read them, and write_tiff
  // writes the tag back.
  uint16_t orientation = ORIENTATION_TOPLEFT;
  if (TIFFGetField(t.get(), TIFFTAG_ORIENTATION, &orientation) && orientation != ORIENTATION_TOPLEFT &&
      orientation >= ORIENTATION_TOPLEFT && orientation <= ORIENTATION_LEFTBOT)
    v.set_metadata({{"tiff.orientation", std::to_string(orientation)}});
  std::vector<AxisInfo> axes(dims.size());
  for (std::size_t j = 0; j < std::min<std::size_t>(dims.size(), 3); ++j) {
    axes[j].kind = "space";
    axes[j].unit = unit;
  }
  if (dims.size() == 4) {
    axes[3].kind = "time";
    if (imagej)
      if (std::string u = imagej_value(desc, "tunit"); !u.empty() && u.size() < 256) axes[3].unit = u;
  }
  v.set_axes(std::move(axes));

  // The samples, page by page, strips or tiles, decoded (and byte-swapped) by libtiff.
  const std::size_t ss = sample_size(*type);
  const uint64_t page_bytes = uint64_t{w} * h * ss;
  std::vector<uint8_t> buf;
  for (tdir_t p = 0; p < pages; ++p) {
    if (p > 0 && !TIFFReadDirectory(t.get()))
      return {Error::corrupt_data, with_libtiff(path + ": cannot read page " + std::to_string(p), msg)};
    if (const PageShape ps = shape_of(t.get()); ps != first)
      return {Error::unsupported, path + ": page " + std::to_string(p) + " is " + std::to_string(ps.w) + "x" +
                                      std::to_string(ps.h) + " of " + std::to_string(ps.bits) + "-bit samples, page 0 is " +
                                      std::to_string(w) + "x" + std::to_string(h) + " of " + std::to_string(bits) +
                                      "-bit samples: a stack needs pages alike"};
    uint8_t* dst = v.data() + page_bytes * p;
    if (TIFFIsTiled(t.get())) {
      uint32_t tw = 0, th = 0;
      TIFFGetField(t.get(), TIFFTAG_TILEWIDTH, &tw);
      TIFFGetField(t.get(), TIFFTAG_TILELENGTH, &th);
      const tmsize_t tsize = TIFFTileSize(t.get());
      if (tw == 0 || th == 0 || tsize <= 0 || static_cast<uint64_t>(tsize) < uint64_t{tw} * th * ss)
        return {Error::corrupt_data, with_libtiff(path + ": page " + std::to_string(p) + " has bad tiles", msg)};
      buf.resize(static_cast<std::size_t>(tsize));
      for (uint32_t y0 = 0; y0 < h; y0 += th) {
        for (uint32_t x0 = 0; x0 < w; x0 += tw) {
          const ttile_t tile = TIFFComputeTile(t.get(), x0, y0, 0, 0);
          if (TIFFReadEncodedTile(t.get(), tile, buf.data(), tsize) < 0)
            return {Error::corrupt_data, with_libtiff(path + ": page " + std::to_string(p) + ": tile " +
                                                          std::to_string(tile) + " cannot be decoded", msg)};
          const uint32_t cw = std::min(tw, w - x0), ch = std::min(th, h - y0);
          for (uint32_t y = 0; y < ch; ++y)
            std::memcpy(dst + ((uint64_t{y0} + y) * w + x0) * ss, buf.data() + uint64_t{y} * tw * ss, uint64_t{cw} * ss);
        }
      }
    } else {
      uint32_t rps = h;
      TIFFGetFieldDefaulted(t.get(), TIFFTAG_ROWSPERSTRIP, &rps);
      rps = std::clamp<uint32_t>(rps, 1, h);
      const uint64_t row_bytes = uint64_t{w} * ss;
      for (uint32_t y0 = 0; y0 < h; y0 += rps) {
        const uint32_t rows = std::min(rps, h - y0);
        const tstrip_t strip = TIFFComputeStrip(t.get(), y0, 0);
        const tmsize_t want = static_cast<tmsize_t>(row_bytes * rows);
        const tmsize_t got = TIFFReadEncodedStrip(t.get(), strip, dst + row_bytes * y0, want);
        if (got != want)
          return {got < 0 ? Error::corrupt_data : Error::short_data,
                  with_libtiff(path + ": page " + std::to_string(p) + ": strip " + std::to_string(strip) +
                                   (got < 0 ? " cannot be decoded" : " is short"), msg)};
      }
    }
  }
  return v;
}

Status write_tiff(const Volume& v, const std::string& path, const TiffWriteOptions& opt) {
  if (v.rank() < 2 || v.rank() > 4)
    return {Error::unsupported, "a TIFF stack holds 2 to 4 axes (x, y, z pages, ImageJ frames); this volume has " +
                                    std::to_string(v.rank())};
  for (int j = 0; j < 2; ++j)
    if (v.dim(j) > std::numeric_limits<uint32_t>::max())
      return {Error::unsupported, "TIFF pages are at most 2^32 - 1 samples wide"};
  // Pages are x by y, stacked along z, then ImageJ frames along t. With axis descriptions, the
  // axes must come in that order: x, y (and z) spatial (kind space, domain or none), then at
  // most one other (time) axis, so a 2-D + time cine is frames of one slice (it was written as
  // z slices in mm), and a list-first file is refused as NIfTI refuses it.
  // A 2-D volume is one page whatever its axes are (an x by t kymograph is an image).
  bool cine = false;  // x, y, t: frames of one slice
  if (v.rank() >= 3 && v.axes().size() == static_cast<std::size_t>(v.rank())) {
    auto spatial = [&](int j) { return internal::spatial_kind(v.axes()[static_cast<std::size_t>(j)].kind); };
    int lead = 0;
    while (lead < v.rank() && spatial(lead)) ++lead;
    for (int j = 0; j < v.rank(); ++j) {
      // The axis out of place: a non-spatial one among x, y, or before a spatial one, or a
      // second non-spatial one.
      const int bad = j < 2 && !spatial(j) ? j : j > lead && spatial(j) ? lead : j > lead ? j : -1;
      if (bad >= 0)
        return {Error::unsupported,
                "a TIFF stack holds x, y pages, then z and time; axis " + std::to_string(bad) + " (kind " +
                    v.axes()[static_cast<std::size_t>(bad)].kind +
                    ") cannot be placed there: write NRRD (.nhdr, .nrrd), which keeps any axis order"};
    }
    cine = v.rank() == 3 && lead == 2;
  }
  const uint64_t nz = v.rank() >= 3 && !cine ? v.dim(2) : 1, nt = v.rank() == 4 ? v.dim(3) : cine ? v.dim(2) : 1;
  const int t_axis = v.rank() == 4 ? 3 : cine ? 2 : -1;
  if (nz * nt > 65535 * 16) return {Error::unsupported, "a TIFF stack of over a million pages"};
  struct TypeRow {
    SampleType t;
    uint16_t bits, format;
  };
  static constexpr TypeRow rows[] = {{SampleType::u8, 8, SAMPLEFORMAT_UINT},     {SampleType::i8, 8, SAMPLEFORMAT_INT},
                                     {SampleType::u16, 16, SAMPLEFORMAT_UINT},   {SampleType::i16, 16, SAMPLEFORMAT_INT},
                                     {SampleType::u32, 32, SAMPLEFORMAT_UINT},   {SampleType::i32, 32, SAMPLEFORMAT_INT},
                                     {SampleType::f32, 32, SAMPLEFORMAT_IEEEFP}, {SampleType::f64, 64, SAMPLEFORMAT_IEEEFP}};
  const TypeRow* tr = nullptr;
  for (const auto& r : rows)
    if (r.t == v.type()) tr = &r;
  Messages msg;
  Options o(msg);
  // The file in memory: the samples, and per page its directory and strip tables (a few
  // hundred bytes, and 16 per strip of about 8 KiB). Reserved whole, since a vector that grows
  // past its capacity holds two copies while it moves: 4 KiB of slack for 512 directories
  // made a 512^3 decode to .tif peak at 3x the volume.
  const uint64_t pages_total = nz * nt, page_bytes = v.byte_size() / std::max<uint64_t>(pages_total, 1);
  MemFile mem;
  mem.bytes.reserve(v.byte_size() + pages_total * (1024 + 16 * (page_bytes / 8192 + 1)) + 65536);
  // BigTIFF once the file may pass 4 GiB.
  const bool big = v.byte_size() > (uint64_t{4000} << 20);
  Tiff t(TIFFClientOpenExt(path.c_str(), big ? "w8" : "w", &mem, mem_read, mem_write, mem_seek, mem_close, mem_size,
                           mem_map, mem_unmap, o.o));
  if (!t) return {Error::io_write, with_libtiff("cannot start a TIFF file for " + path, msg)};
  const uint32_t w = static_cast<uint32_t>(v.dim(0)), h = static_cast<uint32_t>(v.dim(1));
  const std::size_t ss = sample_size(v.type());
  // ImageJ's description: the stack's shape, z spacing and unit (Fiji opens it as a hyperstack).
  std::string unit = v.axes().empty() ? std::string() : v.axes()[0].unit;
  if (unit.find_first_of("\n\r=") != std::string::npos) unit.clear();
  std::string desc = "ImageJ=1.11a\nimages=" + std::to_string(nz * nt) + "\n";
  if (nt > 1) desc += "slices=" + std::to_string(nz) + "\nframes=" + std::to_string(nt) + "\nhyperstack=true\n";
  else if (nz > 1) desc += "slices=" + std::to_string(nz) + "\n";
  if (!unit.empty()) desc += "unit=" + unit + "\n";
  if (v.rank() >= 3 && !cine) desc += "spacing=" + internal::format_double(v.spacing()[2]) + "\n";
  if (t_axis >= 0) {
    desc += "finterval=" + internal::format_double(v.spacing()[static_cast<std::size_t>(t_axis)]) + "\n";
    // ImageJ takes finterval in seconds unless tunit= says otherwise (a 1.5 ms interval read
    // as 1.5 s).
    std::string tunit = v.axes().size() == static_cast<std::size_t>(v.rank()) ? v.axes()[static_cast<std::size_t>(t_axis)].unit : "";
    if (!tunit.empty() && tunit.find_first_of("\n\r=") == std::string::npos) desc += "tunit=" + tunit + "\n";
  }
  desc += "loop=false\n";
  uint16_t orientation = ORIENTATION_TOPLEFT;  // kept by read_tiff from a TIFF input
  for (const auto& [key, value] : v.metadata())
    if (key == "tiff.orientation" && value.size() == 1 && value[0] >= '2' && value[0] <= '8')
      orientation = static_cast<uint16_t>(value[0] - '0');
  for (uint64_t p = 0; p < nz * nt; ++p) {
    TIFFSetField(t.get(), TIFFTAG_IMAGEWIDTH, w);
    TIFFSetField(t.get(), TIFFTAG_IMAGELENGTH, h);
    TIFFSetField(t.get(), TIFFTAG_SAMPLESPERPIXEL, uint16_t{1});
    TIFFSetField(t.get(), TIFFTAG_BITSPERSAMPLE, tr->bits);
    TIFFSetField(t.get(), TIFFTAG_SAMPLEFORMAT, tr->format);
    TIFFSetField(t.get(), TIFFTAG_PHOTOMETRIC, uint16_t{PHOTOMETRIC_MINISBLACK});
    TIFFSetField(t.get(), TIFFTAG_PLANARCONFIG, uint16_t{PLANARCONFIG_CONTIG});
    TIFFSetField(t.get(), TIFFTAG_COMPRESSION, static_cast<uint16_t>(opt.deflate ? COMPRESSION_ADOBE_DEFLATE : COMPRESSION_NONE));
    TIFFSetField(t.get(), TIFFTAG_XRESOLUTION, static_cast<float>(1.0 / v.spacing()[0]));
    TIFFSetField(t.get(), TIFFTAG_YRESOLUTION, static_cast<float>(1.0 / v.spacing()[1]));
    TIFFSetField(t.get(), TIFFTAG_RESOLUTIONUNIT, uint16_t{RESUNIT_NONE});
    if (orientation != ORIENTATION_TOPLEFT) TIFFSetField(t.get(), TIFFTAG_ORIENTATION, orientation);
    if (p == 0) TIFFSetField(t.get(), TIFFTAG_IMAGEDESCRIPTION, desc.c_str());
    if (nz * nt > 1) {
      TIFFSetField(t.get(), TIFFTAG_SUBFILETYPE, uint32_t{FILETYPE_PAGE});
      TIFFSetField(t.get(), TIFFTAG_PAGENUMBER, static_cast<uint16_t>(std::min<uint64_t>(p, 65535)),
                   static_cast<uint16_t>(std::min<uint64_t>(nz * nt, 65535)));
    }
    const uint32_t rps = TIFFDefaultStripSize(t.get(), 0);
    TIFFSetField(t.get(), TIFFTAG_ROWSPERSTRIP, rps);
    const uint8_t* src = v.data() + uint64_t{w} * h * ss * p;
    for (uint32_t y0 = 0, s = 0; y0 < h; y0 += rps, ++s) {
      const uint32_t rows_here = std::min(rps, h - y0);
      if (TIFFWriteEncodedStrip(t.get(), s, const_cast<uint8_t*>(src + uint64_t{y0} * w * ss),
                                static_cast<tmsize_t>(uint64_t{rows_here} * w * ss)) < 0)
        return {Error::io_write, with_libtiff("cannot encode page " + std::to_string(p) + " of " + path, msg)};
    }
    if (!TIFFWriteDirectory(t.get())) return {Error::io_write, with_libtiff("cannot finish page " + std::to_string(p) + " of " + path, msg)};
  }
  t.reset();  // TIFFClose flushes into `mem`
  return write_file_atomic(path, mem.bytes);
}

}  // namespace mdt
