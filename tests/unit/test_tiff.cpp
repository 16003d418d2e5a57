// TIFF stacks: files written here with libtiff directly (strips and tiles, LZW and Deflate,
// big-endian, BigTIFF, ImageJ descriptions) read by mdt::read_tiff; the writer's files
// checked tag by tag with libtiff; every type round-tripped; hostile files refused.
#include <gtest/gtest.h>
#include <tiffio.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "mdt/io.hpp"
#include "mdt/volume.hpp"
#include "test_support.hpp"
#include "volume_files.hpp"

namespace {

namespace fs = std::filesystem;
using mdt::Error;
using mdt::SampleType;
using mdt::Volume;
using namespace mdt_test_files;

int quiet(TIFF*, void*, const char*, const char*, va_list) { return 1; }

// A TIFF opened for writing here, with libtiff's messages silenced.
struct Writer {
  TIFF* t = nullptr;
  TIFFOpenOptions* o = TIFFOpenOptionsAlloc();
  Writer(const std::string& path, const char* mode) {
    TIFFOpenOptionsSetErrorHandlerExtR(o, quiet, nullptr);
    TIFFOpenOptionsSetWarningHandlerExtR(o, quiet, nullptr);
    t = TIFFOpenExt(path.c_str(), mode, o);
  }
  ~Writer() {
    if (t) TIFFClose(t);
    TIFFOpenOptionsFree(o);
  }
};

struct PageSpec {
  uint32_t w = 5, h = 4;
  uint16_t bits = 16, format = SAMPLEFORMAT_UINT, compression = COMPRESSION_NONE, spp = 1;
  uint32_t tile = 0;       // 0: strips of `rows` rows
  uint32_t rows = 3;
  std::string description;  // on the first page
  float xres = 0, yres = 0;
  uint16_t orientation = 0;  // 0: no Orientation tag
};

// Writes `pages` pages of spec.w x spec.h samples, page p's samples `sample(p, x, y)`
// converted to the type (bytes of one sample in host order, as libtiff takes them).
void write_stack(const std::string& path, const char* mode, const PageSpec& s, int pages,
                 const std::function<double(int, uint32_t, uint32_t)>& sample) {
  Writer wr(path, mode);
  ASSERT_NE(wr.t, nullptr) << path;
  const std::size_t ss = s.bits / 8;
  for (int p = 0; p < pages; ++p) {
    TIFF* t = wr.t;
    TIFFSetField(t, TIFFTAG_IMAGEWIDTH, s.w);
    TIFFSetField(t, TIFFTAG_IMAGELENGTH, s.h);
    TIFFSetField(t, TIFFTAG_SAMPLESPERPIXEL, s.spp);
    TIFFSetField(t, TIFFTAG_BITSPERSAMPLE, s.bits);
    TIFFSetField(t, TIFFTAG_SAMPLEFORMAT, s.format);
    TIFFSetField(t, TIFFTAG_PHOTOMETRIC, s.spp == 3 ? PHOTOMETRIC_RGB : PHOTOMETRIC_MINISBLACK);
    TIFFSetField(t, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
    TIFFSetField(t, TIFFTAG_COMPRESSION, s.compression);
    if (s.xres > 0) TIFFSetField(t, TIFFTAG_XRESOLUTION, s.xres), TIFFSetField(t, TIFFTAG_YRESOLUTION, s.yres);
    if (s.xres > 0) TIFFSetField(t, TIFFTAG_RESOLUTIONUNIT, RESUNIT_CENTIMETER);
    if (p == 0 && !s.description.empty()) TIFFSetField(t, TIFFTAG_IMAGEDESCRIPTION, s.description.c_str());
    if (s.orientation) TIFFSetField(t, TIFFTAG_ORIENTATION, s.orientation);
    std::vector<uint8_t> page(std::size_t{s.w} * s.h * ss * s.spp);
    for (uint32_t y = 0; y < s.h; ++y)
      for (uint32_t x = 0; x < s.w; ++x) {
        const double v = sample(p, x, y);
        uint8_t* d = page.data() + (std::size_t{y} * s.w + x) * ss * s.spp;
        for (uint16_t c = 0; c < s.spp; ++c, d += ss) {
          if (s.format == SAMPLEFORMAT_IEEEFP && s.bits == 32) { const float f = static_cast<float>(v); std::memcpy(d, &f, 4); }
          else if (s.format == SAMPLEFORMAT_IEEEFP) std::memcpy(d, &v, 8);
          else if (s.bits == 8) { const auto i = static_cast<int8_t>(static_cast<int>(v)); std::memcpy(d, &i, 1); }
          else if (s.bits == 16) { const auto i = static_cast<int16_t>(static_cast<int>(v)); std::memcpy(d, &i, 2); }
          else { const auto i = static_cast<int32_t>(static_cast<int64_t>(v)); std::memcpy(d, &i, 4); }
        }
      }
    if (s.tile) {
      TIFFSetField(t, TIFFTAG_TILEWIDTH, s.tile);
      TIFFSetField(t, TIFFTAG_TILELENGTH, s.tile);
      std::vector<uint8_t> tile(std::size_t{s.tile} * s.tile * ss, 0);
      for (uint32_t y0 = 0; y0 < s.h; y0 += s.tile)
        for (uint32_t x0 = 0; x0 < s.w; x0 += s.tile) {
          std::fill(tile.begin(), tile.end(), 0xAB);  // padding past the image: must be ignored
          for (uint32_t y = 0; y < s.tile && y0 + y < s.h; ++y)
            for (uint32_t x = 0; x < s.tile && x0 + x < s.w; ++x)
              std::memcpy(tile.data() + (std::size_t{y} * s.tile + x) * ss, page.data() + (std::size_t{y0 + y} * s.w + x0 + x) * ss, ss);
          ASSERT_GE(TIFFWriteTile(t, tile.data(), x0, y0, 0, 0), 0);
        }
    } else {
      TIFFSetField(t, TIFFTAG_ROWSPERSTRIP, s.rows);
      for (uint32_t y0 = 0, strip = 0; y0 < s.h; y0 += s.rows, ++strip) {
        const uint32_t n = std::min(s.rows, s.h - y0);
        ASSERT_GE(TIFFWriteEncodedStrip(t, strip, page.data() + std::size_t{y0} * s.w * ss * s.spp,
                                        static_cast<tmsize_t>(std::size_t{n} * s.w * ss * s.spp)), 0);
      }
    }
    ASSERT_TRUE(TIFFWriteDirectory(t));
  }
}

double pattern(int p, uint32_t x, uint32_t y) { return static_cast<double>(p * 100 + static_cast<int>(y) * 10 + static_cast<int>(x)) - 50; }

TEST(Tiff, StacksWrittenByLibtiffInEveryLayout) {
  const auto dir = mdt_test::temp_dir();
  struct Case {
    const char* name;
    const char* mode;  // "w" little-endian, "wb" big-endian, "w8" BigTIFF
    PageSpec spec;
    SampleType type;
  };
  std::vector<Case> cases;
  auto spec = [](uint16_t bits, uint16_t format) {
    PageSpec s;
    s.bits = bits, s.format = format;
    return s;
  };
  cases.push_back({"u8", "w", spec(8, SAMPLEFORMAT_UINT), SampleType::u8});
  cases.push_back({"i8", "w", spec(8, SAMPLEFORMAT_INT), SampleType::i8});
  cases.push_back({"i16be", "wb", spec(16, SAMPLEFORMAT_INT), SampleType::i16});
  cases.push_back({"u16lzw", "w", spec(16, SAMPLEFORMAT_UINT), SampleType::u16});
  cases.back().spec.compression = COMPRESSION_LZW;
  cases.push_back({"i32zip", "wb", spec(32, SAMPLEFORMAT_INT), SampleType::i32});
  cases.back().spec.compression = COMPRESSION_ADOBE_DEFLATE;
  cases.push_back({"f32tiled", "w", spec(32, SAMPLEFORMAT_IEEEFP), SampleType::f32});
  cases.back().spec.tile = 16;
  cases.back().spec.w = 37, cases.back().spec.h = 20;
  cases.push_back({"f64big", "w8", spec(64, SAMPLEFORMAT_IEEEFP), SampleType::f64});
  cases.push_back({"u32packbits", "w", spec(32, SAMPLEFORMAT_UINT), SampleType::u32});
  cases.back().spec.compression = COMPRESSION_PACKBITS;
  for (const auto& c : cases) {
    const std::string path = dir + "/" + c.name + ".tif";
    write_stack(path, c.mode, c.spec, 3, [&](int p, uint32_t x, uint32_t y) {
      const double v = pattern(p, x, y);
      return c.spec.format == SAMPLEFORMAT_UINT ? v + 50 : v;
    });
    auto r = mdt::read_volume(path);
    ASSERT_TRUE(r.is_ok()) << c.name << ": " << r.status().to_string();
    ASSERT_EQ(r->type(), c.type) << c.name;
    EXPECT_EQ(r->dims(), (std::vector<uint64_t>{c.spec.w, c.spec.h, 3})) << c.name;
    for (int p = 0; p < 3; ++p)
      for (uint32_t y = 0; y < c.spec.h; ++y)
        for (uint32_t x = 0; x < c.spec.w; ++x) {
          const uint64_t i = (uint64_t(p) * c.spec.h + y) * c.spec.w + x;
          double want = pattern(p, x, y) + (c.spec.format == SAMPLEFORMAT_UINT ? 50 : 0);
          if (c.spec.bits == 8) want = c.type == SampleType::u8 ? static_cast<uint8_t>(static_cast<int>(want)) : static_cast<int8_t>(static_cast<int>(want));
          ASSERT_EQ(r->get(i), want) << c.name << " page " << p << " (" << x << "," << y << ")";
        }
  }
}

TEST(Tiff, ImageJHyperstackAndResolution) {
  const auto dir = mdt_test::temp_dir();
  PageSpec s;
  s.bits = 8;
  s.description = "ImageJ=1.53t\nimages=6\nslices=3\nframes=2\nhyperstack=true\nunit=micron\nspacing=2.5\nfinterval=0.5\nloop=false\n";
  s.xres = 4, s.yres = 2;  // pixels per unit: spacing 0.25 and 0.5
  write_stack(dir + "/h.tif", "w", s, 6, [](int p, uint32_t x, uint32_t) { return p * 10 + static_cast<int>(x); });
  auto r = mdt::read_tiff(dir + "/h.tif");
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  EXPECT_EQ(r->dims(), (std::vector<uint64_t>{5, 4, 3, 2}));
  EXPECT_EQ(r->spacing(), (std::vector<double>{0.25, 0.5, 2.5, 0.5}));
  ASSERT_EQ(r->axes().size(), 4u);
  EXPECT_EQ(r->axes()[0].unit, "micron");
  EXPECT_EQ(r->axes()[3].kind, "time");
  EXPECT_EQ(r->get(uint64_t{5} * 4 * 3 + 1), 31);  // page 3 = z 0 of frame 1, x = 1
  // Without a description: a 3-D stack, spacing from the resolution in cm.
  s.description.clear();
  write_stack(dir + "/p.tif", "w", s, 2, [](int, uint32_t, uint32_t) { return 7; });
  auto p = mdt::read_tiff(dir + "/p.tif");
  ASSERT_TRUE(p.is_ok());
  EXPECT_EQ(p->dims(), (std::vector<uint64_t>{5, 4, 2}));
  EXPECT_EQ(p->axes()[0].unit, "cm");
  // One page: a 2-D volume.
  write_stack(dir + "/one.tif", "w", s, 1, [](int, uint32_t, uint32_t) { return 7; });
  auto one = mdt::read_tiff(dir + "/one.tif");
  ASSERT_TRUE(one.is_ok());
  EXPECT_EQ(one->dims(), (std::vector<uint64_t>{5, 4}));
}

// The Orientation tag is kept, not applied: the samples stay in stored order (as ImageJ and
// tifffile read them), the tag becomes metadata and a written TIFF carries it again; the
// default (1, top-left) adds nothing.
TEST(Tiff, OrientationIsKeptNotApplied) {
  const auto dir = mdt_test::temp_dir();
  for (uint16_t orientation : {0, 1, 3, 6, 8}) {
    SCOPED_TRACE(orientation);
    PageSpec s;
    s.format = SAMPLEFORMAT_INT;  // the pattern has negative samples
    s.orientation = orientation;
    write_stack(dir + "/o.tif", "w", s, 2, pattern);
    auto r = mdt::read_tiff(dir + "/o.tif");
    ASSERT_TRUE(r.is_ok()) << r.status().to_string();
    EXPECT_EQ(r->dims(), (std::vector<uint64_t>{5, 4, 2}));
    for (uint64_t i = 0; i < 40; ++i) EXPECT_EQ(r->get(i), pattern(static_cast<int>(i / 20), i % 5, i / 5 % 4)) << i;
    using Meta = std::vector<std::pair<std::string, std::string>>;
    const Meta want = orientation > 1 ? Meta{{"tiff.orientation", std::to_string(orientation)}} : Meta{};
    EXPECT_EQ(r->metadata(), want);
    ASSERT_TRUE(mdt::write_tiff(*r, dir + "/back.tif").is_ok());
    Writer rd(dir + "/back.tif", "r");
    ASSERT_NE(rd.t, nullptr);
    uint16_t got = 0;
    const bool has = TIFFGetField(rd.t, TIFFTAG_ORIENTATION, &got);
    EXPECT_EQ(has, orientation > 1);
    if (has) EXPECT_EQ(got, orientation);
  }
}

TEST(Tiff, WriterFilesReadByLibtiffAndRoundTrip) {
  const auto dir = mdt_test::temp_dir();
  for (SampleType t : kAllTypes) {
    for (bool deflate : {false, true}) {
      Volume v = noise(t, {6, 5, 4, 2});
      ASSERT_TRUE(v.set_spacing({0.5, 0.75, 3, 2}).is_ok());
      std::vector<mdt::AxisInfo> axes(4);
      axes[0].unit = "um";
      v.set_axes(axes);
      const std::string path = dir + "/w.tif";
      mdt::TiffWriteOptions o;
      o.deflate = deflate;
      ASSERT_TRUE(mdt::write_tiff(v, path, o).is_ok());
      {
        // libtiff's own view of the file: 8 pages, the tags, ImageJ's description.
        Writer rd(path, "r");
        ASSERT_NE(rd.t, nullptr);
        EXPECT_EQ(TIFFNumberOfDirectories(rd.t), 8);
        uint16_t comp = 0, bits = 0;
        TIFFGetField(rd.t, TIFFTAG_COMPRESSION, &comp);
        TIFFGetField(rd.t, TIFFTAG_BITSPERSAMPLE, &bits);
        EXPECT_EQ(comp, deflate ? COMPRESSION_ADOBE_DEFLATE : COMPRESSION_NONE);
        EXPECT_EQ(bits, 8 * mdt::sample_size(t));
        char* desc = nullptr;
        ASSERT_TRUE(TIFFGetField(rd.t, TIFFTAG_IMAGEDESCRIPTION, &desc));
        const std::string d = desc;
        for (const char* part : {"ImageJ=", "images=8\n", "slices=4\n", "frames=2\n", "unit=um\n", "spacing=3\n"})
          EXPECT_NE(d.find(part), std::string::npos) << part << " in " << d;
      }
      auto r = mdt::read_tiff(path);
      ASSERT_TRUE(r.is_ok()) << r.status().to_string();
      EXPECT_EQ(r->type(), t);
      EXPECT_EQ(r->dims(), v.dims());
      EXPECT_EQ(bytes_of(*r), bytes_of(v)) << mdt::sample_type_name(t) << deflate;
      for (std::size_t j = 0; j < 4; ++j) EXPECT_NEAR(r->spacing()[j], v.spacing()[j], 1e-6);
    }
  }
  EXPECT_EQ(mdt::write_tiff(noise(SampleType::u8, {9}), dir + "/x.tif").code(), Error::unsupported);
  EXPECT_EQ(mdt::write_tiff(noise(SampleType::u8, {2, 2, 2, 2, 2}), dir + "/x.tif").code(), Error::unsupported);
  EXPECT_FALSE(fs::exists(dir + "/x.tif"));
}

// Axis kinds place the axes: a 2-D + time cine is ImageJ frames of one slice, its interval in
// its own unit (tunit=), and reads back as x, y, 1, t (it was written as z slices 40 mm apart);
// a list-first or x, y, t, z volume is refused, as NIfTI refuses it.
TEST(Tiff, TimeAxesAreFramesAndOtherOrdersAreRefused) {
  const auto dir = mdt_test::temp_dir();
  Volume cine = noise(SampleType::f32, {6, 5, 7});
  ASSERT_TRUE(cine.set_spacing({0.5, 0.5, 40}).is_ok());
  std::vector<mdt::AxisInfo> axes(3);
  axes[0].kind = axes[1].kind = "space";
  axes[0].unit = axes[1].unit = "mm";
  axes[2].kind = "time";
  axes[2].unit = "ms";
  cine.set_axes(axes);
  ASSERT_TRUE(mdt::write_tiff(cine, dir + "/c.tif").is_ok());
  {
    Writer rd(dir + "/c.tif", "r");
    ASSERT_NE(rd.t, nullptr);
    char* desc = nullptr;
    ASSERT_TRUE(TIFFGetField(rd.t, TIFFTAG_IMAGEDESCRIPTION, &desc));
    const std::string d = desc;
    for (const char* part : {"images=7\n", "slices=1\n", "frames=7\n", "finterval=40\n", "tunit=ms\n", "unit=mm\n"})
      EXPECT_NE(d.find(part), std::string::npos) << part << " in " << d;
    EXPECT_EQ(d.find("spacing="), std::string::npos) << d;
  }
  auto r = mdt::read_tiff(dir + "/c.tif");
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  EXPECT_EQ(r->dims(), (std::vector<uint64_t>{6, 5, 1, 7}));
  EXPECT_EQ(bytes_of(*r), bytes_of(cine));
  EXPECT_NEAR(r->spacing()[3], 40, 1e-12);
  ASSERT_EQ(r->axes().size(), 4u);
  EXPECT_EQ(r->axes()[3].kind, "time");
  EXPECT_EQ(r->axes()[3].unit, "ms");
  // The same axes in orders TIFF cannot hold.
  for (const std::vector<std::string>& kinds : std::vector<std::vector<std::string>>{
           {"list", "space", "space", "space"}, {"space", "space", "time", "space"}, {"space", "time", "space"},
           {"space", "space", "time", "list"}}) {
    Volume v = noise(SampleType::u8, std::vector<uint64_t>(kinds.size(), 3));
    std::vector<mdt::AxisInfo> a(kinds.size());
    for (std::size_t j = 0; j < kinds.size(); ++j) a[j].kind = kinds[j];
    v.set_axes(a);
    const auto st = mdt::write_tiff(v, dir + "/bad.tif");
    EXPECT_EQ(st.code(), Error::unsupported) << kinds[0] << kinds[1] << kinds[2];
    EXPECT_NE(st.message().find("write NRRD"), std::string::npos) << st.message();
    EXPECT_FALSE(fs::exists(dir + "/bad.tif"));
  }
  // A 2-D volume is one page whatever its axes: an x by t kymograph is an image.
  Volume kymo = noise(SampleType::u8, {8, 5});
  std::vector<mdt::AxisInfo> ka(2);
  ka[0].kind = "space";
  ka[1].kind = "time";
  kymo.set_axes(ka);
  EXPECT_TRUE(mdt::write_tiff(kymo, dir + "/k.tif").is_ok());
}

TEST(Tiff, HostileFilesFailWithNamedErrors) {
  const auto dir = mdt_test::temp_dir();
  // RGB pages, 12-bit samples, complex floats, pages that differ.
  PageSpec rgb;
  rgb.bits = 8, rgb.spp = 3;
  write_stack(dir + "/rgb.tif", "w", rgb, 1, [](int, uint32_t, uint32_t) { return 1; });
  auto r = mdt::read_tiff(dir + "/rgb.tif");
  EXPECT_EQ(r.code(), Error::unsupported);
  EXPECT_NE(r.status().message().find("3 samples per pixel"), std::string::npos) << r.status().to_string();
  {
    Writer w(dir + "/mixed.tif", "w");
    for (uint32_t width : {5u, 6u}) {
      TIFFSetField(w.t, TIFFTAG_IMAGEWIDTH, width);
      TIFFSetField(w.t, TIFFTAG_IMAGELENGTH, 2u);
      TIFFSetField(w.t, TIFFTAG_BITSPERSAMPLE, 8);
      TIFFSetField(w.t, TIFFTAG_SAMPLESPERPIXEL, 1);
      TIFFSetField(w.t, TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_MINISBLACK);
      TIFFSetField(w.t, TIFFTAG_ROWSPERSTRIP, 2u);
      std::vector<uint8_t> px(width * 2, 1);
      TIFFWriteEncodedStrip(w.t, 0, px.data(), static_cast<tmsize_t>(px.size()));
      TIFFWriteDirectory(w.t);
    }
  }
  r = mdt::read_tiff(dir + "/mixed.tif");
  EXPECT_EQ(r.code(), Error::unsupported);
  EXPECT_NE(r.status().message().find("page 1 is 6x2"), std::string::npos) << r.status().to_string();
  // Not TIFF, truncated TIFF, a damaged strip, a declared size over the limits.
  write_bytes(dir + "/text.tif", std::vector<uint8_t>(100, 'x'));
  EXPECT_EQ(mdt::read_tiff(dir + "/text.tif").code(), Error::parse_error);
  PageSpec big;
  big.w = 200, big.h = 100, big.rows = 100, big.compression = COMPRESSION_ADOBE_DEFLATE;
  write_stack(dir + "/full.tif", "w", big, 2, pattern);
  auto bytes = slurp(dir + "/full.tif");
  // The samples come first in libtiff's files, the directories after: cutting the file in
  // half leaves no second directory; damaging the first strip's bytes breaks its inflate.
  write_bytes(dir + "/cut.tif", std::vector<uint8_t>(bytes.begin(), bytes.begin() + static_cast<long>(bytes.size() / 2)));
  auto cut = mdt::read_tiff(dir + "/cut.tif");
  EXPECT_FALSE(cut.is_ok());
  for (std::size_t i = 20; i < 60; ++i) bytes[i] ^= 0x5A;
  write_bytes(dir + "/bad.tif", bytes);
  auto bad = mdt::read_tiff(dir + "/bad.tif");
  EXPECT_FALSE(bad.is_ok());
  for (const auto& st : {cut.status(), bad.status()}) {
    EXPECT_TRUE(st.code() == Error::corrupt_data || st.code() == Error::short_data || st.code() == Error::parse_error)
        << st.to_string();
    EXPECT_EQ(st.message().find('\n'), std::string::npos) << st.to_string();
  }
  mdt::VolumeLimits lim;
  lim.max_samples = 1000;
  EXPECT_EQ(mdt::read_tiff(dir + "/full.tif", lim).code(), Error::limit_exceeded);
  EXPECT_EQ(mdt::read_tiff(dir + "/missing.tif").code(), Error::io_open);
}

}  // namespace
