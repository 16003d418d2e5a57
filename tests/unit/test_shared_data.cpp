// Every shared real volume (../shared/data, see its README) loads through read_nrrd with the
// documented dims, type and spacing, its raw bytes hash to the README's SHA-256 prefix, and
// compute_stats reproduces the README's statistics table to its printed precision.
#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "mdt/io.hpp"
#include "mdt/volume.hpp"
#include "test_support.hpp"

namespace {

using mdt::SampleType;

// Compact SHA-256 (FIPS 180-4), enough to check the README's checksums.
class Sha256 {
 public:
  void update(const uint8_t* p, std::size_t n) {
    for (std::size_t i = 0; i < n; ++i) {
      buf_[len_++ % 64] = p[i];
      if (len_ % 64 == 0) block(buf_);
    }
  }
  std::string hex() {
    const uint64_t bits = len_ * 8;
    const uint8_t one = 0x80, zero = 0;
    update(&one, 1);
    while (len_ % 64 != 56) update(&zero, 1);
    uint8_t l[8];
    for (int i = 0; i < 8; ++i) l[i] = static_cast<uint8_t>(bits >> (56 - 8 * i));
    update(l, 8);
    std::string out;
    char b[9];
    for (uint32_t v : h_) {
      std::snprintf(b, sizeof b, "%08x", v);
      out += b;
    }
    return out;
  }

 private:
  static uint32_t rotr(uint32_t x, int n) { return (x >> n) | (x << (32 - n)); }
  void block(const uint8_t* p) {
    static constexpr uint32_t k[64] = {
        0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4, 0xab1c5ed5,
        0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe, 0x9bdc06a7, 0xc19bf174,
        0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f, 0x4a7484aa, 0x5cb0a9dc, 0x76f988da,
        0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7, 0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967,
        0x27b70a85, 0x2e1b2138, 0x4d2c6dfc, 0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85,
        0xa2bfe8a1, 0xa81a664b, 0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070,
        0x19a4c116, 0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
        0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7, 0xc67178f2};
    uint32_t w[64];
    for (int i = 0; i < 16; ++i)
      w[i] = uint32_t{p[4 * i]} << 24 | uint32_t{p[4 * i + 1]} << 16 | uint32_t{p[4 * i + 2]} << 8 | p[4 * i + 3];
    for (int i = 16; i < 64; ++i) {
      const uint32_t s0 = rotr(w[i - 15], 7) ^ rotr(w[i - 15], 18) ^ (w[i - 15] >> 3);
      const uint32_t s1 = rotr(w[i - 2], 17) ^ rotr(w[i - 2], 19) ^ (w[i - 2] >> 10);
      w[i] = w[i - 16] + s0 + w[i - 7] + s1;
    }
    uint32_t a = h_[0], b = h_[1], c = h_[2], d = h_[3], e = h_[4], f = h_[5], g = h_[6], h = h_[7];
    for (int i = 0; i < 64; ++i) {
      const uint32_t t1 = h + (rotr(e, 6) ^ rotr(e, 11) ^ rotr(e, 25)) + ((e & f) ^ (~e & g)) + k[i] + w[i];
      const uint32_t t2 = (rotr(a, 2) ^ rotr(a, 13) ^ rotr(a, 22)) + ((a & b) ^ (a & c) ^ (b & c));
      h = g; g = f; f = e; e = d + t1; d = c; c = b; b = a; a = t1 + t2;
    }
    h_[0] += a; h_[1] += b; h_[2] += c; h_[3] += d; h_[4] += e; h_[5] += f; h_[6] += g; h_[7] += h;
  }
  uint32_t h_[8] = {0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a, 0x510e527f, 0x9b05688c, 0x1f83d9ab, 0x5be0cd19};
  uint8_t buf_[64] = {};
  uint64_t len_ = 0;
};

TEST(Sha256Self, KnownVectors) {
  Sha256 a;
  EXPECT_EQ(a.hex(), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  Sha256 b;
  b.update(reinterpret_cast<const uint8_t*>("abc"), 3);
  EXPECT_EQ(b.hex(), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

struct Row {
  const char* name;
  std::vector<uint64_t> dims;
  SampleType type;
  std::vector<double> spacing;
  const char* min;
  const char* max;
  const char* mean;
  const char* stddev;
  uint64_t bytes;
  const char* sha_prefix;
};

// The README's statistics and checksum tables, verbatim (values as printed).
const std::vector<Row>& rows() {
  static const std::vector<Row> r = {
      {"ironProt", {68, 68, 68}, SampleType::u8, {1, 1, 1}, "0", "255", "13.1383", "39.6846", 314432, "e55377a16495bebf"},
      {"neghip", {66, 66, 66}, SampleType::u8, {1, 1, 1}, "0", "255", "16.7800", "43.0719", 287496, "a8032bb45132a1a8"},
      {"bolt", {70, 123, 66}, SampleType::u8, {1, 1, 1}, "0", "255", "33.4425", "81.4176", 568260, "a162f0550b4b6682"},
      {"embryo", {256, 256, 256}, SampleType::u8, {1, 1, 1}, "0", "197", "3.79828", "15.2715", 16777216, "19ebb1000ca48552"},
      {"headsq_quarter", {64, 64, 93}, SampleType::i16, {3.2, 3.2, 1.5}, "0", "3926", "507.687", "579.966", 761856, "74011a3339b1a56c"},
      {"HeadMRVolume", {48, 62, 42}, SampleType::u8, {4, 4, 4}, "0", "255", "24.4682", "35.6058", 124992, "714ff5b2db59d386"},
      {"hydrogen", {64, 64, 64}, SampleType::f32, {1, 1, 1}, "0", "1", "0.0185242", "0.0655666", 1048576, "789756a94c4e8b43"},
      {"foot", {256, 256}, SampleType::u8, {1, 1}, "0", "218", "31.3614", "28.4357", 65536, "8c58f0409d867b2f"},
      {"frogtissue_crop", {256, 256, 128}, SampleType::u8, {1, 1, 1.5}, "0", "29", "1.10791", "3.44597", 8388608, "ec587e17690c20cd"},
  };
  return r;
}

// Half a unit in the last printed place: "13.1383" -> 5e-5, "255" -> 0.5.
double half_ulp_printed(const char* s) {
  const char* dot = std::strchr(s, '.');
  const int decimals = dot ? static_cast<int>(std::strlen(dot + 1)) : 0;
  return 0.5 * std::pow(10.0, -decimals);
}

void expect_printed(double got, const char* printed, const char* what, const char* name) {
  const double want = std::strtod(printed, nullptr);
  EXPECT_LE(std::fabs(got - want), half_ulp_printed(printed) * (1 + 1e-9))
      << name << " " << what << ": computed " << got << ", README prints " << printed;
}

class SharedVolume : public ::testing::TestWithParam<std::size_t> {};

TEST_P(SharedVolume, LoadsWithTableStatisticsAndChecksum) {
  MDT_REQUIRE_SHARED_DATA();
  const Row& row = rows()[GetParam()];
  const std::string base = mdt_test::shared_data_dir() + "/" + row.name;
  auto r = mdt::read_volume(base + ".nhdr");
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  const mdt::Volume& v = r.value();
  EXPECT_EQ(v.dims(), row.dims);
  EXPECT_EQ(v.rank(), static_cast<int>(row.dims.size()));
  EXPECT_EQ(v.type(), row.type);
  EXPECT_EQ(v.spacing(), row.spacing);
  EXPECT_EQ(v.byte_size(), row.bytes);
  EXPECT_TRUE(mdt::check_finite(v).is_ok());

  // The loaded samples are the .raw bytes (little-endian files, little-endian host assumed
  // by the README's checksums of the files themselves).
  auto raw = mdt::read_file(base + ".raw");
  ASSERT_TRUE(raw.is_ok()) << raw.status().to_string();
  Sha256 sha;
  sha.update(raw->data(), raw->size());
  EXPECT_EQ(sha.hex().substr(0, 16), row.sha_prefix) << row.name;
  if (std::endian::native == std::endian::little) {
    ASSERT_EQ(raw->size(), v.byte_size());
    EXPECT_EQ(std::memcmp(raw->data(), v.data(), v.byte_size()), 0);
  }

  const auto s = mdt::compute_stats(v);
  EXPECT_EQ(s.count, v.sample_count());
  expect_printed(s.min, row.min, "min", row.name);
  expect_printed(s.max, row.max, "max", row.name);
  expect_printed(s.mean, row.mean, "mean", row.name);
  expect_printed(s.stddev, row.stddev, "stddev", row.name);

  // And against an independent long-double two-pass computation, much tighter.
  long double sum = 0;
  for (uint64_t i = 0; i < v.sample_count(); ++i) sum += v.get(i);
  const long double mean = sum / v.sample_count();
  long double ss = 0;
  for (uint64_t i = 0; i < v.sample_count(); ++i) {
    const long double d = v.get(i) - mean;
    ss += d * d;
  }
  const double sd = static_cast<double>(std::sqrt(ss / v.sample_count()));
  EXPECT_NEAR(s.mean, static_cast<double>(mean), 1e-12 * std::fabs(static_cast<double>(mean)) + 1e-300);
  EXPECT_NEAR(s.stddev, sd, 1e-11 * sd);
}

INSTANTIATE_TEST_SUITE_P(Readme, SharedVolume, ::testing::Range<std::size_t>(0, 9),
                         [](const ::testing::TestParamInfo<std::size_t>& i) { return std::string(rows()[i.param].name); });

TEST(SharedData, FootIsTwoDimensional) {
  MDT_REQUIRE_SHARED_DATA();
  auto r = mdt::read_nrrd(mdt_test::shared_data_dir() + "/foot.nhdr");
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  EXPECT_EQ(r->rank(), 2);
  EXPECT_EQ(r->dims(), (std::vector<uint64_t>{256, 256}));
}

TEST(SharedData, RoundTripsThroughGzipNrrd) {
  MDT_REQUIRE_SHARED_DATA();
  auto r = mdt::read_volume(mdt_test::shared_data_dir() + "/headsq_quarter.nhdr");
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  const std::string dir = mdt_test::temp_dir();
  for (bool detached : {true, false}) {
    const std::string p = dir + (detached ? "/h.nhdr" : "/h.nrrd");
    ASSERT_TRUE(mdt::write_nrrd(*r, p, {.gzip = true, .detached = detached}).is_ok());
    auto back = mdt::read_volume(p);
    ASSERT_TRUE(back.is_ok()) << back.status().to_string();
    EXPECT_EQ(back->dims(), r->dims());
    EXPECT_EQ(back->spacing(), r->spacing());
    ASSERT_EQ(back->byte_size(), r->byte_size());
    EXPECT_EQ(std::memcmp(back->data(), r->data(), r->byte_size()), 0);
  }
}

TEST(SharedData, ShortDataFileIsShortData) {
  MDT_REQUIRE_SHARED_DATA();
  // A copy of ironProt's header pointing at a truncated copy of its data.
  auto raw = mdt::read_file(mdt_test::shared_data_dir() + "/ironProt.raw");
  ASSERT_TRUE(raw.is_ok());
  const std::string dir = mdt_test::temp_dir();
  std::vector<uint8_t> half(raw->begin(), raw->begin() + 1000);
  ASSERT_TRUE(mdt::write_file_atomic(dir + "/ironProt.raw", half).is_ok());
  auto hdr = mdt::read_file(mdt_test::shared_data_dir() + "/ironProt.nhdr");
  ASSERT_TRUE(hdr.is_ok());
  ASSERT_TRUE(mdt::write_file_atomic(dir + "/ironProt.nhdr", *hdr).is_ok());
  auto r = mdt::read_nrrd(dir + "/ironProt.nhdr");
  EXPECT_EQ(r.code(), mdt::Error::short_data);
  EXPECT_NE(r.status().message().find("1000"), std::string::npos) << r.status().message();
  EXPECT_NE(r.status().message().find("314432"), std::string::npos) << r.status().message();
}

}  // namespace
