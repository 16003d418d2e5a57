// Transfer functions: data value -> colour and extinction (renderer-notes 2.1).
//
// Text format, one breakpoint per line:
//
//     # value  r    g    b    tau
//     0        0    0    0    0
//     80       0.1  0.3  1.0  0.02
//     255      1.0  0.9  0.2  0.4
//
// r g b are straight (not premultiplied) colour in [0, 1]. The fifth number is the
// EXTINCTION COEFFICIENT tau >= 0 per unit of world length (world coordinates are sample
// indices times the file's spacing), so a layer of thickness t has opacity 1 - exp(-tau t).
// Values must strictly increase; between breakpoints everything is linear in the value;
// beyond the ends the end breakpoints hold. '#' starts a comment, blank lines are ignored.
// An optional line "scale S" multiplies every tau by S (handy to re-use colour maps).
#pragma once

#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "mdt/error.hpp"

namespace mdtrender {

struct TfSample {
  float r = 0, g = 0, b = 0;  // straight colour
  float tau = 0;              // extinction per unit world length
};

class TransferFunction {
 public:
  struct Point {
    double value;
    TfSample s;
  };

  TransferFunction() = default;  // empty: fully transparent everywhere
  // Errors: invalid_argument (values not strictly increasing, colour outside [0,1],
  // negative or non-finite tau).
  static mdt::Result<TransferFunction> from_points(std::vector<Point> points);
  // Errors: parse_error naming the line ("line 3: expected 5 numbers, got 4").
  static mdt::Result<TransferFunction> parse(std::string_view text);
  // Errors: io_open, plus parse's, prefixed with the path.
  static mdt::Result<TransferFunction> load(const std::string& path);

  // A default that gives a useful image of any volume: a blue-cyan-green-yellow-red ramp
  // over [min, max], transparent in the lowest 10 % of the range, extinction rising a
  // little faster than linearly to 16 / extent at max, so that a maximal feature an eighth
  // of the volume across is about 86 % opaque. `extent` is the volume's world diagonal.
  static TransferFunction default_for(double min, double max, double extent);

  TfSample operator()(double value) const noexcept;
  // Largest tau over the value range [lo, hi] (exact for the piecewise-linear function).
  float max_tau(double lo, double hi) const noexcept;
  const std::vector<Point>& points() const noexcept { return points_; }
  bool empty() const noexcept { return points_.empty(); }
  // The text format above (round-trips through parse()).
  std::string to_text() const;

 private:
  std::vector<Point> points_;
};

}  // namespace mdtrender
