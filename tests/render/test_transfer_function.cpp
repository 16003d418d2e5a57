#include <gtest/gtest.h>

#include <fstream>

#include "mdtrender/transfer_function.hpp"
#include "test_support.hpp"

using mdtrender::TransferFunction;

TEST(TransferFunction, ParsesAndInterpolates) {
  auto tf = TransferFunction::parse(
      "# a comment\n"
      "\n"
      "0   0 0 0   0     # trailing comment\n"
      "10  1 0.5 0 2\r\n"
      "  20  0 1 1 4\n");
  ASSERT_TRUE(tf.is_ok()) << tf.status().to_string();
  ASSERT_EQ(tf->points().size(), 3u);
  auto s = (*tf)(5);
  EXPECT_FLOAT_EQ(s.r, 0.5f);
  EXPECT_FLOAT_EQ(s.g, 0.25f);
  EXPECT_FLOAT_EQ(s.tau, 1.0f);
  s = (*tf)(15);
  EXPECT_FLOAT_EQ(s.r, 0.5f);
  EXPECT_FLOAT_EQ(s.b, 0.5f);
  EXPECT_FLOAT_EQ(s.tau, 3.0f);
  EXPECT_FLOAT_EQ((*tf)(-100).tau, 0.0f);  // held beyond the ends
  EXPECT_FLOAT_EQ((*tf)(1e9).tau, 4.0f);
  EXPECT_FLOAT_EQ(tf->max_tau(0, 12), 2.4f);
  EXPECT_FLOAT_EQ(tf->max_tau(0, 20), 4.0f);
  // Round trip through the text form.
  auto again = TransferFunction::parse(tf->to_text());
  ASSERT_TRUE(again.is_ok());
  EXPECT_FLOAT_EQ((*again)(15).tau, 3.0f);
}

TEST(TransferFunction, ScaleLine) {
  auto tf = TransferFunction::parse("scale 0.5\n0 0 0 0 1\n1 1 1 1 3\n");
  ASSERT_TRUE(tf.is_ok());
  EXPECT_FLOAT_EQ((*tf)(1).tau, 1.5f);
}

TEST(TransferFunction, ErrorsNameTheLine) {
  struct Case { const char* text; const char* expect; };
  const Case cases[] = {
      {"0 0 0 0 0\n1 1 1 1\n", "line 2: expected 5 numbers"},
      {"# c\n0 0 0 0 0\n1 1 x 1 1\n", "line 3: not a finite decimal number: \"x\""},
      // strtod's hexadecimal floats are not read as numbers (0x10 was 16).
      {"0x10 0 0 0 0\n", "line 1: not a finite decimal number: \"0x10\""},
      // Beyond double's range is said as such (1e-400 was "not a finite number").
      {"1e-400 0 0 0 0\n", "line 1: \"1e-400\" is outside double's range"},
      {"0 0 0 0 1e400\n", "line 1: \"1e400\" is outside double's range"},
      {"0 0 0 0 0\n5 1 1 1 1\n5 1 1 1 1\n", "line 3: values must strictly increase"},
      {"0 0 1.5 0 0\n", "line 1: colour outside [0, 1]"},
      {"0 0 0 0 -1\n", "line 1: tau must be >= 0"},
      {"0 0 0 0 nan\n", "line 1: not a finite decimal number"},
      {"scale -2\n", "line 1: expected \"scale S\""},
      {"# nothing\n\n", "no breakpoints"},
      {"\n", "no breakpoints"},  // not "line 2": the file has one line
      {"scale 2\n0 0 0 0 1\nscale 3\n", "line 3: a second \"scale\" line (the first is line 1)"},
      // tau, or tau x scale, past a float's range names its line (it said "breakpoint 1").
      {"0 0 0 0 1\n1 1 1 1 1e300\n", "line 2: tau is beyond a float's range"},
      {"0 0 0 0 1\n# x\n1 1 1 1 1e30\nscale 1e300\n", "line 1: tau x scale is beyond a float's range"},
  };
  for (const Case& c : cases) {
    auto tf = TransferFunction::parse(c.text);
    ASSERT_FALSE(tf.is_ok()) << c.text;
    EXPECT_EQ(tf.code(), mdt::Error::parse_error);
    EXPECT_NE(tf.status().message().find(c.expect), std::string::npos) << tf.status().message();
  }
}

// A UTF-8 byte order mark before the first line (as some Windows editors save text) is skipped;
// it made the first value "not a finite number".
TEST(TransferFunction, ByteOrderMarkIsSkipped) {
  auto tf = TransferFunction::parse("\xEF\xBB\xBF" "0 0 0 0 0\n1 1 1 1 2\n");
  ASSERT_TRUE(tf.is_ok()) << tf.status().to_string();
  EXPECT_FLOAT_EQ((*tf)(1).tau, 2.0f);
  EXPECT_FALSE(TransferFunction::parse("0 0 0 0 0\n\xEF\xBB\xBF" "1 1 1 1 2\n").is_ok());  // only at the start
}

TEST(TransferFunction, LoadNamesPathAndLine) {
  EXPECT_EQ(TransferFunction::load("/nonexistent/tf.txt").code(), mdt::Error::io_open);
  const auto dir = TransferFunction::load(mdt_test::temp_dir());  // a directory: not a parse error
  EXPECT_EQ(dir.code(), mdt::Error::io_open);
  EXPECT_NE(dir.status().message().find("is a directory"), std::string::npos) << dir.status().message();
  const std::string p = mdt_test::temp_dir() + "/bad.tf";
  std::ofstream(p) << "0 0 0 0 0\n1 2\n";
  auto tf = TransferFunction::load(p);
  ASSERT_FALSE(tf.is_ok());
  EXPECT_NE(tf.status().message().find(p + ": line 2"), std::string::npos) << tf.status().message();
}

TEST(TransferFunction, FromPointsValidates) {
  using P = TransferFunction::Point;
  EXPECT_EQ(TransferFunction::from_points({P{1, {}}, P{0, {}}}).code(), mdt::Error::invalid_argument);
  EXPECT_EQ(TransferFunction::from_points({P{0, {0, 0, 0, -1}}}).code(), mdt::Error::invalid_argument);
  EXPECT_TRUE(TransferFunction::from_points({}).is_ok());  // empty: transparent
}

TEST(TransferFunction, DefaultIsTransparentLowAndOpaqueHigh) {
  const auto tf = TransferFunction::default_for(100, 300, 64);
  EXPECT_FLOAT_EQ(tf(100).tau, 0.0f);
  EXPECT_FLOAT_EQ(tf(115).tau, 0.0f);  // lowest 10 %
  EXPECT_FLOAT_EQ(tf(300).tau, 16.0f / 64);
  float prev = -1;
  for (double v = 100; v <= 300; v += 5) {
    EXPECT_GE(tf(v).tau, prev);
    prev = tf(v).tau;
  }
  // A constant volume still gets a valid function.
  const auto flat = TransferFunction::default_for(5, 5, 10);
  EXPECT_EQ(flat.points().size(), 7u);
}
