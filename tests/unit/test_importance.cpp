// Importance transfer function: evaluation, exact range maxima, the text format, and a byte
// quantisation that never underestimates (checked against exact integer arithmetic).
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <limits>
#include <vector>

#include "mdt/importance.hpp"
#include "test_support.hpp"

namespace {

using mdt::Error;
using mdt::ImportanceFunction;
using P = ImportanceFunction::Point;

ImportanceFunction make(std::vector<P> pts) {
  auto r = ImportanceFunction::from_points(std::move(pts));
  EXPECT_TRUE(r.is_ok()) << r.status().to_string();
  return std::move(r).value();
}

// Exact ceil(255 * x) for a double x in (0, 1): x = m * 2^-s with integer m < 2^53, so
// 255 * m < 2^61 is exact in 64-bit integers.
int exact_ceil255(double x) {
  int e = 0;
  const double f = std::frexp(x, &e);  // x = f * 2^e, f in [0.5, 1)
  const auto m = static_cast<uint64_t>(std::ldexp(f, 53));
  const int s = 53 - e;  // x = m / 2^s, s >= 53 for x < 1
  const uint64_t p = 255 * m;
  if (s >= 64) return p == 0 ? 0 : 1;
  const uint64_t q = p >> s;
  const bool rem = (p & ((uint64_t{1} << s) - 1)) != 0;
  return static_cast<int>(q + (rem ? 1 : 0));
}

TEST(Importance, EmptyIsOneEverywhere) {
  ImportanceFunction f;
  EXPECT_TRUE(f.empty());
  EXPECT_EQ(f(-1e9), 1.0);
  EXPECT_EQ(f(0.0), 1.0);
  EXPECT_EQ(f.max_over(-5, 5), 1.0);
}

TEST(Importance, FromPointsValidates) {
  EXPECT_EQ(ImportanceFunction::from_points({{0, 0}, {0, 1}}).code(), Error::invalid_argument);
  EXPECT_EQ(ImportanceFunction::from_points({{1, 0}, {0, 1}}).code(), Error::invalid_argument);
  EXPECT_EQ(ImportanceFunction::from_points({{0, 1.5}}).code(), Error::invalid_argument);
  EXPECT_EQ(ImportanceFunction::from_points({{0, -0.1}}).code(), Error::invalid_argument);
  EXPECT_EQ(ImportanceFunction::from_points({{0, std::nan("")}}).code(), Error::invalid_argument);
  EXPECT_EQ(ImportanceFunction::from_points({{INFINITY, 0.5}}).code(), Error::invalid_argument);
  EXPECT_TRUE(ImportanceFunction::from_points({}).is_ok());
  EXPECT_TRUE(ImportanceFunction::from_points({{-1, 0}, {2, 1}}).is_ok());
}

TEST(Importance, PiecewiseLinearConstantOutside) {
  auto f = make({{10, 0.0}, {20, 1.0}, {40, 0.5}});
  EXPECT_EQ(f(-100), 0.0);
  EXPECT_EQ(f(10), 0.0);
  EXPECT_DOUBLE_EQ(f(15), 0.5);
  EXPECT_EQ(f(20), 1.0);
  EXPECT_DOUBLE_EQ(f(30), 0.75);
  EXPECT_EQ(f(40), 0.5);
  EXPECT_EQ(f(1e300), 0.5);
  // Exact at every breakpoint, approached from either side.
  EXPECT_EQ(f(std::nextafter(20.0, 0.0)) <= 1.0, true);
  auto g = make({{0, 0.1}, {0.3, 0.7}, {0.7, 0.3}});
  EXPECT_EQ(g(0.3), 0.7);
  EXPECT_EQ(g(0.7), 0.3);
  EXPECT_EQ(g(0.0), 0.1);
  // A single point is a constant.
  auto c = make({{5, 0.25}});
  EXPECT_EQ(c(-1), 0.25);
  EXPECT_EQ(c(99), 0.25);
}

// A segment spanning nearly the whole double range (its width overflows) still interpolates:
// it used to give inf / inf = NaN between the breakpoints (to_byte then said 255).
TEST(Importance, SegmentWiderThanTheDoubleRange) {
  const double big = 1.7e308;
  auto f = make({{-big, 0.0}, {big, 1.0}});
  EXPECT_DOUBLE_EQ(f(0.0), 0.5);
  EXPECT_DOUBLE_EQ(f(big / 2), 0.75);
  EXPECT_DOUBLE_EQ(f(-big / 2), 0.25);
  const double near_end = f(std::nextafter(big, 0.0));
  EXPECT_FALSE(std::isnan(near_end));
  EXPECT_LE(near_end, 1.0);
  EXPECT_GE(near_end, 0.99);
  EXPECT_EQ(mdt::ImportanceFunction::to_byte(f(0.0)), 128);
  EXPECT_DOUBLE_EQ(f.max_over(-1.0, 1.0), f(1.0));
}

TEST(Importance, MaxOverIsExact) {
  auto f = make({{10, 0.0}, {20, 1.0}, {40, 0.5}, {50, 0.9}, {60, 0.2}});
  EXPECT_EQ(f.max_over(0, 5), 0.0);
  EXPECT_EQ(f.max_over(15, 25), 1.0);   // peak inside
  EXPECT_EQ(f.max_over(25, 15), 1.0);   // reversed bounds
  EXPECT_DOUBLE_EQ(f.max_over(12, 14), f(14));  // rising segment: right end
  EXPECT_DOUBLE_EQ(f.max_over(22, 30), f(22));  // falling segment: left end
  EXPECT_EQ(f.max_over(41, 59), 0.9);
  EXPECT_EQ(f.max_over(20, 20), 1.0);
  EXPECT_EQ(f.max_over(70, 80), 0.2);
  EXPECT_EQ(f.max_over(-1e300, 1e300), 1.0);
  // Against a brute-force reference: max of f at the ends and at breakpoints strictly inside,
  // and never below any sampled value.
  uint64_t s = 99;
  auto rnd = [&]() {
    s = s * 6364136223846793005ull + 1442695040888963407ull;
    return static_cast<double>(s >> 11) * 0x1.0p-53 * 80.0 - 5.0;
  };
  for (int t = 0; t < 2000; ++t) {
    double lo = rnd(), hi = rnd();
    if (lo > hi) std::swap(lo, hi);
    double ref = std::max(f(lo), f(hi));
    for (const auto& p : f.points())
      if (p.value > lo && p.value < hi) ref = std::max(ref, p.importance);
    const double m = f.max_over(lo, hi);
    EXPECT_EQ(m, ref);
    for (int k = 0; k <= 64; ++k) ASSERT_GE(m, f(std::min(hi, lo + (hi - lo) * k / 64.0))) << lo << " " << hi;
    // Dense sampling next to the breakpoints, where rounding would show first.
    for (const auto& p : f.points()) {
      double x = p.value;
      for (int k = 0; k < 50; ++k, x = std::nextafter(x, -INFINITY))
        if (x >= lo && x <= hi) {
          ASSERT_GE(m, f(x));
        }
      x = p.value;
      for (int k = 0; k < 50; ++k, x = std::nextafter(x, INFINITY))
        if (x >= lo && x <= hi) {
          ASSERT_GE(m, f(x));
        }
    }
  }
}

TEST(Importance, ParseTextFormat) {
  auto r = ImportanceFunction::parse(
      "# importance for a CT\n"
      "\n"
      "   0    0.0   # air\n"
      "100\t0.25\r\n"
      "1e3 1\n"
      "+2000, 0.5\n");
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  ASSERT_EQ(r->points().size(), 4u);
  EXPECT_EQ(r->points()[2].value, 1000.0);
  EXPECT_EQ(r->points()[3].importance, 0.5);
  EXPECT_DOUBLE_EQ((*r)(50), 0.125);
}

// A comma may separate the two numbers (CSV), as the header says.
TEST(Importance, ParseTakesCommaSeparatedPairs) {
  auto r = ImportanceFunction::parse("0,0\n10, 1\n");
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  EXPECT_EQ(r->points().size(), 2u);
  EXPECT_DOUBLE_EQ((*r)(5), 0.5);
}

TEST(Importance, ParseErrorsNameTheLine) {
  struct Case { const char* text; const char* part; };
  const Case cases[] = {
      {"0 0\n1 1\nfoo 0.5\n", "line 3: expected 'value importance'"},
      {"0 0\n\n1\n", "line 3: expected"},
      {"0 0 0\n", "line 1: expected"},
      {"0 0\n# c\n5 1.5\n", "line 3: importance"},
      {"0 0\n5 1\n5 0.5\n", "line 3: value 5"},
      {"0 0\n5 1\n4 0.5\n", "line 3: value 4"},
      {"0 -0.5\n", "line 1: importance"},
      {"nan 0.5\n", "line 1:"},
      // Out of a double's range: said as such (it read as "expected 'value importance'").
      {"0 0\n1e400 1\n", "line 2: value '1e400' is beyond the range of a double"},
      {"0 1e-400\n", "line 1: importance '1e-400' is beyond the range of a double"},
      // Values in their shortest form (to_string showed both as 0.000000).
      {"0 0\n1e-7 0.5\n1e-8 1\n", "line 3: value 1e-08 is not greater than the previous value 1e-07"},
      {"", "no breakpoints"},
      {"# only comments\n\n", "no breakpoints"},
  };
  for (const auto& c : cases) {
    auto r = ImportanceFunction::parse(c.text);
    EXPECT_EQ(r.code(), Error::parse_error) << c.text;
    EXPECT_NE(r.status().message().find(c.part), std::string::npos)
        << "'" << r.status().message() << "' lacks '" << c.part << "'";
  }
}

TEST(Importance, LoadFromFile) {
  const std::string dir = mdt_test::temp_dir();
  {
    std::ofstream f(dir + "/tf.txt");
    f << "0 0\n255 1\n";
  }
  auto r = ImportanceFunction::load(dir + "/tf.txt");
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  EXPECT_DOUBLE_EQ((*r)(127.5), 0.5);
  EXPECT_EQ(ImportanceFunction::load(dir + "/missing.txt").code(), Error::io_open);
  {
    std::ofstream f(dir + "/bad.txt");
    f << "0 0\nx y\n";
  }
  auto b = ImportanceFunction::load(dir + "/bad.txt");
  EXPECT_EQ(b.code(), Error::parse_error);
  EXPECT_NE(b.status().message().find("bad.txt"), std::string::npos);
  EXPECT_NE(b.status().message().find("line 2"), std::string::npos);
}

TEST(Importance, ToByteEnds) {
  EXPECT_EQ(ImportanceFunction::to_byte(0.0), 0);
  EXPECT_EQ(ImportanceFunction::to_byte(-0.0), 0);
  EXPECT_EQ(ImportanceFunction::to_byte(-3.0), 0);
  EXPECT_EQ(ImportanceFunction::to_byte(1.0), 255);
  EXPECT_EQ(ImportanceFunction::to_byte(7.0), 255);
  EXPECT_EQ(ImportanceFunction::to_byte(std::nan("")), 255);
  EXPECT_EQ(ImportanceFunction::to_byte(std::numeric_limits<double>::denorm_min()), 1);
  EXPECT_EQ(ImportanceFunction::to_byte(1e-300), 1);
  EXPECT_EQ(ImportanceFunction::to_byte(std::nextafter(1.0, 0.0)), 255);
}

TEST(Importance, ToByteIsTheExactCeiling) {
  // The double nearest 0.4 is a little above 0.4, so 255 * it is a little above 102: 103,
  // although the rounded product 255 * 0.4 is exactly 102.0 in double arithmetic.
  EXPECT_EQ(255.0 * 0.4, 102.0);
  EXPECT_EQ(exact_ceil255(0.4), 103);
  EXPECT_EQ(ImportanceFunction::to_byte(0.4), 103);
  // Every k/255 and its neighbours, then random values, against exact integer arithmetic.
  for (int k = 1; k < 255; ++k) {
    const double x = k / 255.0;
    for (double y : {std::nextafter(x, 0.0), x, std::nextafter(x, 1.0)}) {
      ASSERT_EQ(ImportanceFunction::to_byte(y), exact_ceil255(y)) << "x = " << y;
    }
  }
  uint64_t s = 12345;
  for (int t = 0; t < 200000; ++t) {
    s = s * 6364136223846793005ull + 1442695040888963407ull;
    const double x = static_cast<double>(s >> 11) * 0x1.0p-53;
    if (x == 0) continue;
    ASSERT_EQ(ImportanceFunction::to_byte(x), exact_ceil255(x)) << "x = " << x;
  }
  // Decimal fractions a user would type.
  for (int d = 1; d < 1000; ++d) {
    const double x = d / 1000.0;
    ASSERT_EQ(ImportanceFunction::to_byte(x), exact_ceil255(x)) << "x = " << x;
  }
}

}  // namespace
