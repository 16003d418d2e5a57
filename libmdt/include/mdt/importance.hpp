// Importance transfer function (paper §4.3): maps a data value to an importance in [0, 1],
// piecewise linear between breakpoints, constant beyond the first and last breakpoint.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "mdt/error.hpp"

namespace mdt {

class ImportanceFunction {
 public:
  struct Point { double value; double importance; };

  ImportanceFunction() = default;  // empty: importance 1 everywhere
  // Breakpoints must have strictly increasing values and importances in [0, 1].
  static Result<ImportanceFunction> from_points(std::vector<Point> points);
  // Text format: one "value importance" pair per line, separated by white space or a comma
  // (CSV), '#' starts a comment, blank lines ignored. parse_error names the offending line.
  static Result<ImportanceFunction> parse(std::string_view text);
  static Result<ImportanceFunction> load(const std::string& path);

  double operator()(double value) const noexcept;
  // Importance of the value range [lo, hi]: the maximum of the function over it.
  double max_over(double lo, double hi) const noexcept;
  // One byte, rounded up so it never underestimates: ceil(255 * importance).
  static uint8_t to_byte(double importance) noexcept;
  const std::vector<Point>& points() const noexcept { return points_; }
  bool empty() const noexcept { return points_.empty(); }

 private:
  std::vector<Point> points_;
};

}  // namespace mdt
