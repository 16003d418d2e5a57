// The paper's image error (§7, Table 3; renderer-notes 2.11): pixel-by-pixel colour
// difference on the 0-255 scale between two 8-bit RGB images, over the pixels that are
// non-black (any channel > 0) in EITHER image.
#pragma once

#include <array>
#include <cstdint>

#include "mdt/error.hpp"
#include "mdtrender/image.hpp"

namespace mdtrender {

struct ImageDifference {
  double rme2 = 0;      // sqrt(sum over masked pixels and R,G,B of diff^2 / (3 |M|))
  double mae = 0;       // max over masked pixels and channels of |diff|
  uint64_t pixels = 0;  // |M|
  int level = 0;        // error_level(rme2, mae)
};

// Table 3 bounds: level L in 1..4 allows RME2 <= rme2_bound[L] and MAE <= mae_bound[L].
inline constexpr std::array<double, 5> kRme2Bound = {0, 3, 6, 9, 12};
inline constexpr std::array<double, 5> kMaeBound = {0, 10, 20, 40, 80};
// 0 for identical images (rme2 = mae = 0), else the smallest level 1..4 whose two bounds
// hold, else 5 ("worse than level 4").
int error_level(double rme2, double mae) noexcept;

// Both images must have the same size (invalid_argument otherwise). RGBA inputs are
// composited over black first (colour * alpha / 255, rounded).
mdt::Result<ImageDifference> image_difference(const Image8& a, const Image8& b);
// ok() when two images of these sizes can be compared, else the invalid_argument
// image_difference gives ("image sizes differ: AxB vs CxD").
mdt::Status same_size(uint64_t aw, uint64_t ah, uint64_t bw, uint64_t bh);

}  // namespace mdtrender
