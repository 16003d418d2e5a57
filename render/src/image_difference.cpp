#include "mdtrender/image_difference.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>

namespace mdtrender {

int error_level(double rme2, double mae) noexcept {
  if (rme2 == 0 && mae == 0) return 0;
  for (int l = 1; l <= 4; ++l) {
    if (rme2 <= kRme2Bound[l] && mae <= kMaeBound[l]) return l;
  }
  return 5;
}

namespace {
// RGB over black for either channel layout.
uint8_t channel(const Image8& im, std::size_t pixel, std::size_t c) {
  if (im.channels == 3) return im.data[pixel * 3 + c];
  const unsigned a = im.data[pixel * 4 + 3];
  return static_cast<uint8_t>((im.data[pixel * 4 + c] * a + 127) / 255);
}
}  // namespace

mdt::Status same_size(uint64_t aw, uint64_t ah, uint64_t bw, uint64_t bh) {
  if (aw == bw && ah == bh) return mdt::Status::ok();
  return {mdt::Error::invalid_argument, "image sizes differ: " + std::to_string(aw) + "x" + std::to_string(ah) + " vs " +
                                            std::to_string(bw) + "x" + std::to_string(bh)};
}

mdt::Result<ImageDifference> image_difference(const Image8& a, const Image8& b) {
  if (mdt::Status st = same_size(static_cast<uint64_t>(a.width), static_cast<uint64_t>(a.height),
                                 static_cast<uint64_t>(b.width), static_cast<uint64_t>(b.height));
      !st)
    return st;
  for (const Image8* im : {&a, &b}) {
    if ((im->channels != 3 && im->channels != 4) ||
        im->data.size() != static_cast<std::size_t>(im->width) * im->height * im->channels) {
      return {mdt::Error::invalid_argument, "inconsistent image buffer"};
    }
  }
  const std::size_t n = static_cast<std::size_t>(a.width) * static_cast<std::size_t>(a.height);
  ImageDifference d;
  double sum2 = 0;
  int mae = 0;
  for (std::size_t p = 0; p < n; ++p) {
    int pa[3], pb[3];
    bool nonblack = false;
    for (std::size_t c = 0; c < 3; ++c) {
      pa[c] = channel(a, p, c);
      pb[c] = channel(b, p, c);
      nonblack = nonblack || pa[c] > 0 || pb[c] > 0;
    }
    if (!nonblack) continue;
    d.pixels++;
    for (int c = 0; c < 3; ++c) {
      const int e = std::abs(pa[c] - pb[c]);
      sum2 += static_cast<double>(e) * e;
      mae = std::max(mae, e);
    }
  }
  d.rme2 = d.pixels ? std::sqrt(sum2 / (3.0 * static_cast<double>(d.pixels))) : 0.0;
  d.mae = mae;
  d.level = error_level(d.rme2, d.mae);
  return d;
}

}  // namespace mdtrender
