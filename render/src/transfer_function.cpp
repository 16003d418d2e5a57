#include "mdtrender/transfer_function.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <limits>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace mdtrender {
namespace {

// A decimal number (strtod's hexadecimal "0x10" and "inf" / "nan" are not one), and why not.
enum class Parsed { ok, not_a_number, out_of_range };
Parsed parse_number(std::string_view tok, double& out) {
  if (tok.empty() || tok.find_first_of("xXpP") != std::string_view::npos) return Parsed::not_a_number;
  std::string s(tok);
  char* end = nullptr;
  errno = 0;
  out = std::strtod(s.c_str(), &end);
  if (end != s.c_str() + s.size() || (!std::isfinite(out) && errno != ERANGE)) return Parsed::not_a_number;
  if (errno == ERANGE || !std::isfinite(out)) return Parsed::out_of_range;  // 1e-400, 1e400
  return Parsed::ok;
}
bool parse_double(std::string_view tok, double& out) { return parse_number(tok, out) == Parsed::ok; }

std::vector<std::string_view> split_ws(std::string_view line) {
  std::vector<std::string_view> toks;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    std::size_t j = i;
    while (j < line.size() && line[j] != ' ' && line[j] != '\t' && line[j] != '\r') ++j;
    if (j > i) toks.push_back(line.substr(i, j - i));
    i = j;
  }
  return toks;
}

float lerp(float a, float b, double w) {
  return static_cast<float>(static_cast<double>(a) + (static_cast<double>(b) - a) * w);
}

}  // namespace

mdt::Result<TransferFunction> TransferFunction::from_points(std::vector<Point> points) {
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Point& p = points[i];
    const std::string at = "breakpoint " + std::to_string(i) + ": ";
    if (!std::isfinite(p.value)) return {mdt::Error::invalid_argument, at + "value is not finite"};
    if (i > 0 && !(p.value > points[i - 1].value)) {
      return {mdt::Error::invalid_argument, at + "values must strictly increase"};
    }
    for (float c : {p.s.r, p.s.g, p.s.b}) {
      if (!(c >= 0.0f && c <= 1.0f)) return {mdt::Error::invalid_argument, at + "colour outside [0, 1]"};
    }
    if (!(p.s.tau >= 0.0f) || !std::isfinite(p.s.tau)) {
      return {mdt::Error::invalid_argument, at + "tau must be finite and >= 0"};
    }
  }
  TransferFunction tf;
  tf.points_ = std::move(points);
  return tf;
}

mdt::Result<TransferFunction> TransferFunction::parse(std::string_view text) {
  std::vector<Point> pts;
  std::vector<double> taus;  // as written, with their lines: the scale may come after them
  std::vector<int> lines;
  double scale = 1.0;
  int scale_line = 0;
  int lineno = 0;
  std::size_t pos = 0;
  // A UTF-8 byte order mark (some Windows editors write one) is not part of the first line.
  if (text.substr(0, 3) == "\xEF\xBB\xBF") pos = 3;
  while (pos <= text.size()) {
    std::size_t nl = text.find('\n', pos);
    if (nl == std::string_view::npos) nl = text.size();
    std::string_view line = text.substr(pos, nl - pos);
    pos = nl + 1;
    ++lineno;
    if (auto h = line.find('#'); h != std::string_view::npos) line = line.substr(0, h);
    auto toks = split_ws(line);
    if (toks.empty()) continue;
    const std::string where = "line " + std::to_string(lineno) + ": ";
    if (toks[0] == "scale") {
      double s = 0;
      if (toks.size() != 2 || !parse_double(toks[1], s) || !(s >= 0)) {
        return {mdt::Error::parse_error, where + "expected \"scale S\" with S >= 0"};
      }
      if (scale_line != 0)
        return {mdt::Error::parse_error, where + "a second \"scale\" line (the first is line " + std::to_string(scale_line) + ")"};
      scale = s;
      scale_line = lineno;
      continue;
    }
    if (toks.size() != 5) {
      return {mdt::Error::parse_error, where + "expected 5 numbers (value r g b tau), got " +
                                           std::to_string(toks.size())};
    }
    double v[5];
    for (int k = 0; k < 5; ++k) {
      const std::string tok(toks[static_cast<std::size_t>(k)]);
      switch (parse_number(tok, v[k])) {
        case Parsed::ok: break;
        case Parsed::not_a_number:
          return {mdt::Error::parse_error, where + "not a finite decimal number: \"" + tok + "\""};
        case Parsed::out_of_range:
          return {mdt::Error::parse_error, where + "\"" + tok + "\" is outside double's range (about 2.2e-308 to 1.8e308 in magnitude, or 0)"};
      }
    }
    for (int k = 1; k <= 3; ++k) {
      if (v[k] < 0 || v[k] > 1) return {mdt::Error::parse_error, where + "colour outside [0, 1]"};
    }
    if (v[4] < 0) return {mdt::Error::parse_error, where + "tau must be >= 0"};
    if (!pts.empty() && !(v[0] > pts.back().value)) {
      return {mdt::Error::parse_error, where + "values must strictly increase"};
    }
    pts.push_back({v[0], {static_cast<float>(v[1]), static_cast<float>(v[2]), static_cast<float>(v[3]), 0.0f}});
    taus.push_back(v[4]);
    lines.push_back(lineno);
  }
  if (pts.empty()) return {mdt::Error::parse_error, "no breakpoints (lines \"value r g b tau\")"};
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const double t = taus[i] * scale;
    if (!(t <= static_cast<double>(std::numeric_limits<float>::max())))
      return {mdt::Error::parse_error, "line " + std::to_string(lines[i]) + ": tau" +
                                           (scale != 1.0 ? " x scale" : "") + " is beyond a float's range"};
    pts[i].s.tau = static_cast<float>(t);
  }
  return from_points(std::move(pts));
}

mdt::Result<TransferFunction> TransferFunction::load(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))
    return {mdt::Error::io_open, "cannot open transfer function " + path + ": is a directory"};
  std::ifstream in(path, std::ios::binary);
  if (!in) return {mdt::Error::io_open, "cannot open transfer function " + path};
  std::ostringstream ss;
  ss << in.rdbuf();
  auto r = parse(ss.str());
  if (!r) return {r.code(), path + ": " + r.status().message()};
  return r;
}

TransferFunction TransferFunction::default_for(double min, double max, double extent) {
  if (!(max > min)) max = min + 1;  // constant volume: any increasing range works
  const double r = max - min;
  const float tm = static_cast<float>(16.0 / (extent > 0 ? extent : 1.0));
  // value fraction, colour ramp (blue, cyan, green, yellow, red), tau fraction rising a
  // little faster than linearly.
  struct K { double f; float r, g, b, t; };
  const K keys[] = {{0.00, 0.00f, 0.00f, 0.00f, 0.000f}, {0.10, 0.00f, 0.20f, 1.00f, 0.000f},
                    {0.30, 0.00f, 0.85f, 1.00f, 0.120f}, {0.50, 0.20f, 1.00f, 0.30f, 0.320f},
                    {0.70, 1.00f, 1.00f, 0.10f, 0.580f}, {0.85, 1.00f, 0.55f, 0.05f, 0.800f},
                    {1.00, 1.00f, 0.15f, 0.10f, 1.000f}};
  TransferFunction tf;
  for (const K& k : keys) tf.points_.push_back({min + k.f * r, {k.r, k.g, k.b, k.t * tm}});
  return tf;
}

TfSample TransferFunction::operator()(double value) const noexcept {
  if (points_.empty()) return {};
  if (!(value > points_.front().value)) return points_.front().s;  // also NaN
  if (value >= points_.back().value) return points_.back().s;
  auto it = std::upper_bound(points_.begin(), points_.end(), value,
                             [](double v, const Point& p) { return v < p.value; });
  const Point& b = *it;
  const Point& a = *(it - 1);
  const double w = (value - a.value) / (b.value - a.value);
  return {lerp(a.s.r, b.s.r, w), lerp(a.s.g, b.s.g, w), lerp(a.s.b, b.s.b, w), lerp(a.s.tau, b.s.tau, w)};
}

float TransferFunction::max_tau(double lo, double hi) const noexcept {
  if (points_.empty()) return 0.0f;
  if (lo > hi) std::swap(lo, hi);
  float m = std::max((*this)(lo).tau, (*this)(hi).tau);
  for (const Point& p : points_) {
    if (p.value > lo && p.value < hi) m = std::max(m, p.s.tau);
  }
  return m;
}

std::string TransferFunction::to_text() const {
  std::ostringstream o;
  o.precision(9);
  o << "# value r g b tau (tau: extinction per unit world length)\n";
  for (const Point& p : points_) {
    o << p.value << ' ' << p.s.r << ' ' << p.s.g << ' ' << p.s.b << ' ' << p.s.tau << '\n';
  }
  return o.str();
}

}  // namespace mdtrender
