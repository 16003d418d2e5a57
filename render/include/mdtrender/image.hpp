// Images: the renderer's float RGBA result, its one-time 8-bit quantisation, PNG and EXR
// output, PNG input (for `mdtrender diff`).
#pragma once

#include <cstdint>
#include <utility>
#include <string>
#include <vector>

#include "mdt/error.hpp"

namespace mdtrender {

// Premultiplied (colour already multiplied by alpha), i.e. composited over black when
// alpha is dropped. Rows top-down, 4 floats per pixel.
struct FloatImage {
  int width = 0, height = 0;
  std::vector<float> rgba;
};

// 8-bit, rows top-down; channels = 3 (RGB over black) or 4 (RGBA, straight alpha).
struct Image8 {
  int width = 0, height = 0, channels = 3;
  std::vector<uint8_t> data;
};

// q = floor(clamp(v, 0, 1) * 255 + 0.5) (renderer-notes 2.10).
uint8_t quantise(float v) noexcept;
// RGB over black (alpha dropped) or RGBA with straight alpha (colour / alpha, quantised).
Image8 to_rgb8(const FloatImage& img);
Image8 to_rgba8(const FloatImage& img);

// PNG via libpng, 8-bit, no timestamp. Errors: invalid_argument, io_write.
mdt::Status write_png(const std::string& path, const Image8& img);
// Reads any 8-bit-convertible PNG as RGB composited over black.
// Errors: io_open, parse_error (not a PNG / corrupt).
mdt::Result<Image8> read_png_rgb(const std::string& path);
// The width and height a PNG's header declares, nothing decoded (so that two images of
// different sizes are told apart before either is read whole). Errors as read_png_rgb.
mdt::Result<std::pair<uint32_t, uint32_t>> png_size(const std::string& path);
// Float RGBA OpenEXR (32-bit float channels R G B A, premultiplied as EXR expects, ZIP).
// Errors: io_write.
mdt::Status write_exr(const std::string& path, const FloatImage& img);

}  // namespace mdtrender
