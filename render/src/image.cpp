#include "mdtrender/image.hpp"

#include "mdt/io.hpp"

#include <png.h>

#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfOutputFile.h>
#include <OpenEXR/ImfStdIO.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

namespace mdtrender {

uint8_t quantise(float v) noexcept {
  const double c = std::clamp(static_cast<double>(v), 0.0, 1.0);  // NaN -> 0 below
  if (!(c >= 0)) return 0;
  return static_cast<uint8_t>(std::floor(c * 255.0 + 0.5));
}

Image8 to_rgb8(const FloatImage& img) {
  Image8 out{img.width, img.height, 3, {}};
  const std::size_t n = static_cast<std::size_t>(img.width) * static_cast<std::size_t>(img.height);
  out.data.resize(n * 3);
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t c = 0; c < 3; ++c) out.data[i * 3 + c] = quantise(img.rgba[i * 4 + c]);
  }
  return out;
}

Image8 to_rgba8(const FloatImage& img) {
  Image8 out{img.width, img.height, 4, {}};
  const std::size_t n = static_cast<std::size_t>(img.width) * static_cast<std::size_t>(img.height);
  out.data.resize(n * 4);
  for (std::size_t i = 0; i < n; ++i) {
    const float a = img.rgba[i * 4 + 3];
    for (std::size_t c = 0; c < 3; ++c) {
      out.data[i * 4 + c] = a > 0 ? quantise(img.rgba[i * 4 + c] / a) : 0;
    }
    out.data[i * 4 + 3] = quantise(a);
  }
  return out;
}

mdt::Status write_png(const std::string& path, const Image8& img) {
  if (img.width < 1 || img.height < 1 || (img.channels != 3 && img.channels != 4) ||
      img.data.size() != static_cast<std::size_t>(img.width) * img.height * img.channels) {
    return {mdt::Error::invalid_argument, "write_png: inconsistent image"};
  }
  png_image pi{};
  pi.version = PNG_IMAGE_VERSION;
  pi.width = static_cast<png_uint_32>(img.width);
  pi.height = static_cast<png_uint_32>(img.height);
  pi.format = img.channels == 4 ? PNG_FORMAT_RGBA : PNG_FORMAT_RGB;
  // The simplified API writes no tIME chunk, so identical pixels give identical files. The
  // PNG is made in memory, then written atomically (an old file survives a failed write).
  png_alloc_size_t size = 0;
  std::vector<uint8_t> bytes;
  bool ok = png_image_write_get_memory_size(pi, size, 0, img.data.data(), 0, nullptr) != 0;
  if (ok) {
    bytes.resize(static_cast<std::size_t>(size));
    ok = png_image_write_to_memory(&pi, bytes.data(), &size, 0, img.data.data(), 0, nullptr) != 0;
    bytes.resize(static_cast<std::size_t>(size));
  }
  if (!ok) {
    std::string msg = pi.message;
    png_image_free(&pi);
    return {mdt::Error::io_write, "cannot make PNG " + path + ": " + msg};
  }
  return mdt::write_file_atomic(path, bytes);
}

namespace {
// Reads a PNG's header into `pi` (freed on failure): io_open or parse_error.
mdt::Status begin_read(png_image& pi, const std::string& path) {
  pi = png_image{};
  pi.version = PNG_IMAGE_VERSION;
  if (png_image_begin_read_from_file(&pi, path.c_str())) return mdt::Status::ok();
  std::string msg = pi.message;
  png_image_free(&pi);
  if (msg.find("open") != std::string::npos || msg.find("No such") != std::string::npos)
    return {mdt::Error::io_open, "cannot open PNG " + path + ": " + msg};
  return {mdt::Error::parse_error, "cannot read PNG " + path + ": " + msg};
}
}  // namespace

mdt::Result<std::pair<uint32_t, uint32_t>> png_size(const std::string& path) {
  png_image pi;
  if (mdt::Status st = begin_read(pi, path); !st) return st;
  const std::pair<uint32_t, uint32_t> wh{pi.width, pi.height};
  png_image_free(&pi);
  return wh;
}

namespace {
// A PNG's bytes without its gAMA chunks. libpng's simplified API converts the levels of a file
// whose gamma is not sRGB's (gAMA 1.0: linear light) to sRGB, and the image metrics are of the
// stored 8-bit levels: a linear-light file identical to another scored level 5 against it.
// Chunks are self-delimiting and checksummed one by one, so the rest stays a valid PNG.
void strip_gamma(std::vector<uint8_t>& b) {
  std::size_t p = 8;  // past the signature
  while (p + 12 <= b.size()) {
    const uint32_t len = (uint32_t{b[p]} << 24) | (uint32_t{b[p + 1]} << 16) | (uint32_t{b[p + 2]} << 8) | b[p + 3];
    if (len > b.size() - p - 12) return;  // libpng reports the damage
    const std::string type(b.begin() + static_cast<std::ptrdiff_t>(p + 4), b.begin() + static_cast<std::ptrdiff_t>(p + 8));
    if (type == "IDAT" || type == "IEND") return;  // gAMA must come before IDAT
    if (type == "gAMA") {
      b.erase(b.begin() + static_cast<std::ptrdiff_t>(p), b.begin() + static_cast<std::ptrdiff_t>(p + 12 + len));
      continue;
    }
    p += 12 + len;
  }
}
}  // namespace

mdt::Result<Image8> read_png_rgb(const std::string& path) {
  auto read = mdt::read_file(path);
  if (!read) return {read.code(), "PNG: " + read.status().message()};
  std::vector<uint8_t> bytes = std::move(read).value();
  strip_gamma(bytes);
  png_image pi{};
  pi.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_memory(&pi, bytes.data(), bytes.size())) {
    std::string msg = pi.message;
    png_image_free(&pi);
    return {mdt::Error::parse_error, "cannot read PNG " + path + ": " + msg};
  }
  // 16-bit PNGs: libpng's simplified API takes them as linear light and converts them to
  // 8-bit sRGB (a gamma curve), which would change every level; the metrics are of 8-bit images.
  if (pi.format & PNG_FORMAT_FLAG_LINEAR) {
    png_image_free(&pi);
    return {mdt::Error::unsupported, "PNG " + path + " has 16-bit samples: the image metrics compare 8-bit images"};
  }
  // Deflate inflates at most 1032:1, and every PNG row is a filter byte and at least one bit
  // a pixel: a file too short for the size its header claims is refused before the buffer is
  // allocated (a 74-byte file claiming 20000 x 20000 pixels cost 1.6 GB before failing).
  const uintmax_t file_bytes = bytes.size();
  const double least_raw = static_cast<double>(pi.height) * (1.0 + std::ceil(static_cast<double>(pi.width) / 8.0));
  if (static_cast<double>(file_bytes) * 1032.0 < least_raw) {
    png_image_free(&pi);
    return {mdt::Error::parse_error, "PNG " + path + " claims " + std::to_string(pi.width) + " x " +
                                         std::to_string(pi.height) + " pixels, more than its " +
                                         std::to_string(file_bytes) + " bytes can hold"};
  }
  pi.format = PNG_FORMAT_RGBA;
  std::vector<uint8_t> rgba(PNG_IMAGE_SIZE(pi));
  if (!png_image_finish_read(&pi, nullptr, rgba.data(), 0, nullptr)) {
    std::string msg = pi.message;
    png_image_free(&pi);
    return {mdt::Error::parse_error, "cannot decode PNG " + path + ": " + msg};
  }
  Image8 out{static_cast<int>(pi.width), static_cast<int>(pi.height), 3, {}};
  const std::size_t n = static_cast<std::size_t>(pi.width) * pi.height;
  out.data.resize(n * 3);
  for (std::size_t i = 0; i < n; ++i) {
    const unsigned a = rgba[i * 4 + 3];
    for (std::size_t c = 0; c < 3; ++c) {
      out.data[i * 3 + c] = static_cast<uint8_t>((rgba[i * 4 + c] * a + 127) / 255);  // over black
    }
  }
  return out;
}

mdt::Status write_exr(const std::string& path, const FloatImage& img) {
  if (img.width < 1 || img.height < 1 ||
      img.rgba.size() != static_cast<std::size_t>(img.width) * img.height * 4) {
    return {mdt::Error::invalid_argument, "write_exr: inconsistent image"};
  }
  try {
    Imf::Header header(img.width, img.height);
    header.compression() = Imf::ZIP_COMPRESSION;
    const char* names[4] = {"R", "G", "B", "A"};
    for (const char* nm : names) header.channels().insert(nm, Imf::Channel(Imf::FLOAT));
    Imf::FrameBuffer fb;
    const std::size_t xs = 4 * sizeof(float), ys = xs * static_cast<std::size_t>(img.width);
    // EXR rows go top-down like ours; the pointer arithmetic is the library's (const cast).
    char* base = reinterpret_cast<char*>(const_cast<float*>(img.rgba.data()));
    for (int c = 0; c < 4; ++c) {
      fb.insert(names[c], Imf::Slice(Imf::FLOAT, base + c * sizeof(float), xs, ys));
    }
    // Made in memory, then written atomically (an old file survives a failed write).
    Imf::StdOSStream os;
    {
      Imf::OutputFile file(os, header);
      file.setFrameBuffer(fb);
      file.writePixels(img.height);
    }
    const std::string bytes = os.str();
    return mdt::write_file_atomic(
        path, std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()));
  } catch (const std::exception& e) {
    return {mdt::Error::io_write, "cannot make EXR " + path + ": " + e.what()};
  }
}

}  // namespace mdtrender
