#include <gtest/gtest.h>
#include <png.h>
#include <zlib.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "mdtrender/image.hpp"
#include "mdtrender/image_difference.hpp"
#include "test_support.hpp"

using namespace mdtrender;

namespace {
Image8 rgb(int w, int h, std::vector<uint8_t> d) { return Image8{w, h, 3, std::move(d)}; }
std::vector<char> slurp(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}
}  // namespace

TEST(Quantise, RoundsOnceAndClamps) {
  EXPECT_EQ(quantise(0.0f), 0);
  EXPECT_EQ(quantise(1.0f), 255);
  EXPECT_EQ(quantise(2.0f), 255);
  EXPECT_EQ(quantise(-1.0f), 0);
  EXPECT_EQ(quantise(std::nanf("")), 0);
  EXPECT_EQ(quantise(0.49f / 255), 0);
  EXPECT_EQ(quantise(0.51f / 255), 1);
  EXPECT_EQ(quantise(127.5f / 255), 128);
}

TEST(ImageDifference, HandComputed) {
  // Pixel 0 is black in both images and is not counted; |M| = 3.
  const auto a = rgb(2, 2, {0, 0, 0, 10, 20, 30, 0, 0, 0, 100, 100, 100});
  const auto b = rgb(2, 2, {0, 0, 0, 13, 20, 30, 0, 5, 0, 100, 100, 90});
  auto d = image_difference(a, b);
  ASSERT_TRUE(d.is_ok());
  EXPECT_EQ(d->pixels, 3u);
  EXPECT_NEAR(d->rme2, std::sqrt((9.0 + 25 + 100) / 9), 1e-12);  // 3.859
  EXPECT_EQ(d->mae, 10);
  EXPECT_EQ(d->level, 2);  // rme2 > 3 fails level 1
  auto same = image_difference(a, a);
  EXPECT_EQ(same->rme2, 0);
  EXPECT_EQ(same->level, 0);
  // All black: no pixels, level 0.
  auto black = image_difference(rgb(1, 1, {0, 0, 0}), rgb(1, 1, {0, 0, 0}));
  EXPECT_EQ(black->pixels, 0u);
  EXPECT_EQ(black->level, 0);
}

TEST(ImageDifference, LevelsFollowTable3) {
  EXPECT_EQ(error_level(0, 0), 0);
  EXPECT_EQ(error_level(0, 1), 1);
  EXPECT_EQ(error_level(3, 10), 1);
  EXPECT_EQ(error_level(3.01, 10), 2);
  EXPECT_EQ(error_level(1, 11), 2);
  EXPECT_EQ(error_level(6, 20), 2);
  EXPECT_EQ(error_level(9, 40), 3);
  EXPECT_EQ(error_level(1, 41), 4);
  EXPECT_EQ(error_level(12, 80), 4);
  EXPECT_EQ(error_level(12.5, 1), 5);
  EXPECT_EQ(error_level(1, 81), 5);
}

TEST(ImageDifference, RgbaIsCompositedOverBlackAndSizesMustMatch) {
  const Image8 rgba{1, 1, 4, {200, 100, 50, 128}};
  const auto over = rgb(1, 1, {100, 50, 25});  // 200*128/255 = 100.4 -> 100, ...
  auto d = image_difference(rgba, over);
  ASSERT_TRUE(d.is_ok());
  EXPECT_EQ(d->mae, 0);
  EXPECT_EQ(image_difference(rgb(1, 1, {0, 0, 0}), rgb(2, 1, {0, 0, 0, 0, 0, 0})).code(),
            mdt::Error::invalid_argument);
}

TEST(ImageIo, PngRoundTripIsDeterministic) {
  FloatImage f{3, 2, {}};
  for (int i = 0; i < 24; ++i) f.rgba.push_back(static_cast<float>(i % 4 == 3 ? 1.0 : i / 24.0));
  const auto q = to_rgb8(f);
  const std::string dir = mdt_test::temp_dir();
  ASSERT_TRUE(write_png(dir + "/a.png", q).is_ok());
  ASSERT_TRUE(write_png(dir + "/b.png", q).is_ok());
  EXPECT_EQ(slurp(dir + "/a.png"), slurp(dir + "/b.png"));  // no timestamp
  auto back = read_png_rgb(dir + "/a.png");
  ASSERT_TRUE(back.is_ok()) << back.status().to_string();
  EXPECT_EQ(back->width, 3);
  EXPECT_EQ(back->height, 2);
  EXPECT_EQ(back->data, q.data);
  // Row order: the first row of the FloatImage is the top row of the PNG.
  EXPECT_EQ(back->data[0], quantise(f.rgba[0]));
  // RGBA with straight alpha reads back as RGB over black.
  FloatImage half{1, 1, {0.25f, 0.5f, 0.0f, 0.5f}};  // premultiplied
  ASSERT_TRUE(write_png(dir + "/c.png", to_rgba8(half)).is_ok());
  auto c = read_png_rgb(dir + "/c.png");
  ASSERT_TRUE(c.is_ok());
  EXPECT_NEAR(c->data[0], 64, 1);
  EXPECT_NEAR(c->data[1], 128, 1);
  EXPECT_EQ(read_png_rgb(dir + "/missing.png").is_ok(), false);
  std::ofstream(dir + "/junk.png") << "not a png";
  EXPECT_EQ(read_png_rgb(dir + "/junk.png").code(), mdt::Error::parse_error);
  // A 16-bit PNG is refused: libpng's simplified reader would take it as linear light and
  // gamma-convert it (a constant 100*257 read as 67 against an 8-bit 100: level 5).
  png_image w{};
  w.version = PNG_IMAGE_VERSION;
  w.width = 1;
  w.height = 1;
  w.format = PNG_FORMAT_LINEAR_RGB;
  const uint16_t px[3] = {100 * 257, 100 * 257, 100 * 257};
  ASSERT_TRUE(png_image_write_to_file(&w, (dir + "/d16.png").c_str(), 0, px, 0, nullptr));
  const auto d16 = read_png_rgb(dir + "/d16.png");
  EXPECT_EQ(d16.code(), mdt::Error::unsupported) << d16.status().to_string();
  EXPECT_NE(d16.status().message().find("16-bit"), std::string::npos);
}

// Appends a PNG chunk (length, type, data, CRC) to `out`.
static void chunk(std::string& out, const char* type, const std::string& data) {
  auto be32 = [&](uint32_t v) { for (int i = 3; i >= 0; --i) out.push_back(static_cast<char>(v >> (8 * i))); };
  be32(static_cast<uint32_t>(data.size()));
  const std::string td = std::string(type) + data;
  out += td;
  be32(static_cast<uint32_t>(crc32(0, reinterpret_cast<const Bytef*>(td.data()), static_cast<uInt>(td.size()))));
}

// A gAMA chunk other than sRGB's made libpng's simplified reader convert the levels (an 8-bit
// file marked linear, gAMA 1.0, read 100 as 170): the metrics are of the stored levels, so a
// file with gAMA 1.0 or 0.45455 reads its bytes as they are and scores level 0 against the
// same pixels without the chunk.
TEST(ImageIo, PngGammaDoesNotChangeTheLevels) {
  const std::string dir = mdt_test::temp_dir();
  auto be32s = [](uint32_t v) {
    std::string o;
    for (int i = 3; i >= 0; --i) o.push_back(static_cast<char>(v >> (8 * i)));
    return o;
  };
  std::string rows;  // 4 x 4 RGB (100, 50, 25), filter byte 0 per row
  for (int y = 0; y < 4; ++y) {
    rows.push_back('\0');
    for (int x = 0; x < 4; ++x) rows += std::string("\x64\x32\x19", 3);
  }
  std::string idat(compressBound(static_cast<uLong>(rows.size())), '\0');
  uLongf n = static_cast<uLongf>(idat.size());
  ASSERT_EQ(compress(reinterpret_cast<Bytef*>(idat.data()), &n, reinterpret_cast<const Bytef*>(rows.data()),
                     static_cast<uLong>(rows.size())), Z_OK);
  idat.resize(n);
  const std::string ihdr = be32s(4) + be32s(4) + std::string("\x08\x02\x00\x00\x00", 5);
  for (uint32_t gamma : {0u, 100000u, 45455u, 20000u}) {
    SCOPED_TRACE("gAMA " + std::to_string(gamma));
    std::string png("\x89PNG\r\n\x1a\n", 8);
    chunk(png, "IHDR", ihdr);
    if (gamma) chunk(png, "gAMA", be32s(gamma));
    chunk(png, "IDAT", idat);
    chunk(png, "IEND", "");
    const std::string path = dir + "/g" + std::to_string(gamma) + ".png";
    std::ofstream(path, std::ios::binary) << png;
    const auto r = read_png_rgb(path);
    ASSERT_TRUE(r.is_ok()) << r.status().to_string();
    ASSERT_EQ(r->data.size(), 48u);
    for (std::size_t i = 0; i < 48; i += 3) {
      EXPECT_EQ(r->data[i], 100);
      EXPECT_EQ(r->data[i + 1], 50);
      EXPECT_EQ(r->data[i + 2], 25);
    }
  }
}

// A PNG whose header claims more pixels than its bytes can inflate to (deflate: at most
// 1032:1) is refused before its buffer is allocated (74 bytes claiming 20000 x 20000 cost
// 1.6 GB); a real image that compresses about as far as deflate allows still reads.
TEST(ImageIo, PngTooShortForItsSizeIsRefused) {
  const std::string dir = mdt_test::temp_dir();
  std::string ihdr;
  for (uint32_t v : {20000u, 20000u})
    for (int i = 3; i >= 0; --i) ihdr.push_back(static_cast<char>(v >> (8 * i)));
  ihdr += std::string("\x08\x02\x00\x00\x00", 5);  // 8-bit RGB
  std::string zeros(1000, '\0'), idat(compressBound(1000), '\0');
  uLongf n = static_cast<uLongf>(idat.size());
  ASSERT_EQ(compress(reinterpret_cast<Bytef*>(idat.data()), &n, reinterpret_cast<const Bytef*>(zeros.data()), 1000), Z_OK);
  idat.resize(n);
  std::string png("\x89PNG\r\n\x1a\n", 8);
  chunk(png, "IHDR", ihdr);
  chunk(png, "IDAT", idat);
  chunk(png, "IEND", "");
  std::ofstream(dir + "/big.png", std::ios::binary) << png;
  const auto r = read_png_rgb(dir + "/big.png");
  EXPECT_EQ(r.code(), mdt::Error::parse_error) << r.status().to_string();
  // Its header alone is read by png_size (mdtrender diff compares sizes before decoding).
  const auto sz = png_size(dir + "/big.png");
  ASSERT_TRUE(sz.is_ok()) << sz.status().to_string();
  EXPECT_EQ(sz->first, 20000u);
  EXPECT_EQ(sz->second, 20000u);
  EXPECT_EQ(png_size(dir + "/missing.png").code(), mdt::Error::io_open);
  EXPECT_NE(r.status().message().find("20000 x 20000"), std::string::npos) << r.status().message();
  Image8 black{2000, 1500, 3, std::vector<uint8_t>(2000 * 1500 * 3, 0)};
  ASSERT_TRUE(write_png(dir + "/black.png", black).is_ok());
  const auto b = read_png_rgb(dir + "/black.png");
  ASSERT_TRUE(b.is_ok()) << b.status().to_string();
  EXPECT_EQ(b->data, black.data);
}

TEST(ImageIo, ExrIsWritten) {
  FloatImage f{4, 4, std::vector<float>(64, 0.25f)};
  const std::string p = mdt_test::temp_dir() + "/x.exr";
  ASSERT_TRUE(write_exr(p, f).is_ok());
  const auto bytes = slurp(p);
  ASSERT_GT(bytes.size(), 4u);
  EXPECT_EQ(static_cast<unsigned char>(bytes[0]), 0x76);  // EXR magic 76 2f 31 01
  EXPECT_EQ(static_cast<unsigned char>(bytes[1]), 0x2f);
  EXPECT_EQ(write_exr("/nonexistent-dir/x.exr", f).code(), mdt::Error::io_write);
}

// PNG and EXR outputs are written atomically: when the write fails (here: past a file size
// limit, in a child process), an existing file keeps its bytes and no temporary file is left.
TEST(ImageIo, FailedWritesKeepTheOldFile) {
  const std::string dir = mdt_test::temp_dir();
  std::ofstream(dir + "/a.png") << "old png";
  std::ofstream(dir + "/a.exr") << "old exr";
  FloatImage f{200, 200, std::vector<float>(200 * 200 * 4, 0.0f)};
  for (std::size_t i = 0; i < f.rgba.size(); ++i) f.rgba[i] = static_cast<float>((i * 7919) % 1000) / 1000.0f;
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    std::signal(SIGXFSZ, SIG_IGN);
    struct rlimit rl{};
    rl.rlim_cur = rl.rlim_max = 1024;  // bytes: far below either image
    if (::setrlimit(RLIMIT_FSIZE, &rl) != 0) ::_exit(77);
    const auto png = write_png(dir + "/a.png", to_rgb8(f));
    const auto exr = write_exr(dir + "/a.exr", f);
    ::_exit(png.code() == mdt::Error::no_space && exr.code() == mdt::Error::no_space ? 0 : 1);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status));
  ASSERT_NE(WEXITSTATUS(status), 77) << "setrlimit failed";
  EXPECT_EQ(WEXITSTATUS(status), 0) << "a write did not fail with no_space";
  const std::string png_old = "old png", exr_old = "old exr";
  EXPECT_EQ(slurp(dir + "/a.png"), std::vector<char>(png_old.begin(), png_old.end()));
  EXPECT_EQ(slurp(dir + "/a.exr"), std::vector<char>(exr_old.begin(), exr_old.end()));
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) files += e.is_regular_file();
  EXPECT_EQ(files, 2);  // no temporary file left
}

