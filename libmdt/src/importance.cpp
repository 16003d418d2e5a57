// Importance transfer function (paper section 4.3): piecewise linear, constant outside.
#include "mdt/importance.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <limits>

#include "internal/text.hpp"
#include "mdt/io.hpp"

namespace mdt {
namespace {

// f on the segment [a, b] at value x. Every step (x - a, / width, * d, + a, clamp) is
// monotone under correct rounding, so the computed f is monotone on each segment and its
// maximum over a range is attained at an end or a breakpoint: max_over is exact for the
// function as computed, not just for the ideal one. Breakpoints themselves are returned
// verbatim by the caller; the clamp keeps the value between the two importances.
// A segment wider than the largest double (breakpoints near -1.8e308 and +1.8e308) is taken at
// half scale: halving is exact there, and x - a and b - a no longer overflow to inf / inf.
double lerp_segment(const ImportanceFunction::Point& a, const ImportanceFunction::Point& b, double x) {
  const bool wide = !std::isfinite(b.value - a.value);
  const double t = wide ? (0.5 * x - 0.5 * a.value) / (0.5 * b.value - 0.5 * a.value)
                        : (x - a.value) / (b.value - a.value);
  const double y = a.importance + t * (b.importance - a.importance);
  return std::clamp(y, std::min(a.importance, b.importance), std::max(a.importance, b.importance));
}

// 1: a number; 0: not a number; -1: a number beyond the range of a double (1e400).
int parse_number(std::string_view s, double& out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  const auto* end = s.data() + s.size();
  const auto r = std::from_chars(s.data(), end, out);
  if (s.empty() || r.ptr != end) return 0;
  if (r.ec == std::errc::result_out_of_range) return -1;
  return r.ec == std::errc() ? 1 : 0;
}


Status check_point(const ImportanceFunction::Point& p, const ImportanceFunction::Point* prev,
                   const std::string& where) {
  if (!std::isfinite(p.value))
    return {Error::invalid_argument, where + "value " + internal::shortest(p.value) + " is not finite"};
  if (!(p.importance >= 0.0 && p.importance <= 1.0))
    return {Error::invalid_argument, where + "importance " + internal::shortest(p.importance) + " is outside [0, 1]"};
  if (prev && !(p.value > prev->value))
    return {Error::invalid_argument, where + "value " + internal::shortest(p.value) +
                                         " is not greater than the previous value " + internal::shortest(prev->value)};
  return Status::ok();
}

}  // namespace

Result<ImportanceFunction> ImportanceFunction::from_points(std::vector<Point> points) {
  for (std::size_t i = 0; i < points.size(); ++i) {
    auto st = check_point(points[i], i ? &points[i - 1] : nullptr, "breakpoint " + std::to_string(i) + ": ");
    if (!st) return st;
  }
  ImportanceFunction f;
  f.points_ = std::move(points);
  return f;
}

Result<ImportanceFunction> ImportanceFunction::parse(std::string_view text) {
  std::vector<Point> pts;
  std::size_t line_no = 0;
  while (!text.empty()) {
    ++line_no;
    const std::size_t nl = text.find('\n');
    std::string_view line = text.substr(0, nl);
    text = nl == std::string_view::npos ? std::string_view{} : text.substr(nl + 1);
    if (const auto hash = line.find('#'); hash != std::string_view::npos) line = line.substr(0, hash);
    // Tokens separated by white space (a comma is accepted as white space).
    std::string_view tok[3];
    int n = 0;
    std::size_t i = 0;
    auto sep = [](char c) { return std::isspace(static_cast<unsigned char>(c)) || c == ','; };
    while (i < line.size()) {
      while (i < line.size() && sep(line[i])) ++i;
      const std::size_t b = i;
      while (i < line.size() && !sep(line[i])) ++i;
      if (i > b) {
        if (n == 3) break;
        tok[n++] = line.substr(b, i - b);
      }
    }
    if (n == 0) continue;
    const std::string where = "line " + std::to_string(line_no) + ": ";
    Point p{};
    const int value_ok = n == 2 ? parse_number(tok[0], p.value) : 0;
    const int importance_ok = n == 2 ? parse_number(tok[1], p.importance) : 0;
    if (value_ok < 0 || importance_ok < 0)
      return {Error::parse_error, where + (value_ok < 0 ? "value '" + std::string(tok[0]) : "importance '" + std::string(tok[1])) +
                                      "' is beyond the range of a double"};
    if (value_ok == 0 || importance_ok == 0)
      return {Error::parse_error, where + "expected 'value importance', got '" +
                                      std::string(line.substr(0, 64)) + "'"};
    if (auto st = check_point(p, pts.empty() ? nullptr : &pts.back(), where); !st)
      return {Error::parse_error, st.message()};
    pts.push_back(p);
  }
  if (pts.empty()) return {Error::parse_error, "no breakpoints (expected 'value importance' lines)"};
  return from_points(std::move(pts));
}

Result<ImportanceFunction> ImportanceFunction::load(const std::string& path) {
  auto bytes = read_file(path, uint64_t{16} << 20);
  if (!bytes) return bytes.status();
  const auto& b = bytes.value();
  auto f = parse(std::string_view(reinterpret_cast<const char*>(b.data()), b.size()));
  if (!f) return Status(f.code(), path + ": " + f.status().message());
  return f;
}

double ImportanceFunction::operator()(double value) const noexcept {
  if (points_.empty()) return 1.0;
  if (std::isnan(value)) {
    // Conservative: the largest importance anywhere.
    double m = 0.0;
    for (const auto& p : points_) m = std::max(m, p.importance);
    return m;
  }
  if (value <= points_.front().value) return points_.front().importance;
  if (value >= points_.back().value) return points_.back().importance;
  // First breakpoint with value > x; its predecessor has value <= x.
  const auto it = std::upper_bound(points_.begin(), points_.end(), value,
                                   [](double v, const Point& p) { return v < p.value; });
  const Point& b = *it;
  const Point& a = *(it - 1);
  if (value == a.value) return a.importance;
  return lerp_segment(a, b, value);
}

double ImportanceFunction::max_over(double lo, double hi) const noexcept {
  if (points_.empty()) return 1.0;
  if (std::isnan(lo) || std::isnan(hi)) return (*this)(std::numeric_limits<double>::quiet_NaN());
  if (lo > hi) std::swap(lo, hi);
  // A piecewise linear function peaks at an end of the range or at a breakpoint inside it.
  double m = std::max((*this)(lo), (*this)(hi));
  for (const auto& p : points_)
    if (p.value > lo && p.value < hi) m = std::max(m, p.importance);
  return m;
}

uint8_t ImportanceFunction::to_byte(double importance) noexcept {
  if (std::isnan(importance) || importance >= 1.0) return 255;  // NaN: never underestimate
  if (importance <= 0.0) return 0;
  double b = std::ceil(255.0 * importance);
  // 255 * x may round down onto an integer b while the exact product is above it; the fused
  // multiply-add gives the sign of the exact 255 * x - b, so the result is the true ceiling.
  if (std::fma(255.0, importance, -b) > 0.0) b += 1.0;
  return static_cast<uint8_t>(std::min(b, 255.0));
}

}  // namespace mdt
