// NIfTI-1 and MetaImage I/O: headers built byte by byte here from the format descriptions
// (nifti1.h's field offsets, MetaIO's key list), not by the library's writers, read with
// hand-computed frames; round trips of every sample type through the writers; hostile
// headers with their error codes.
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <zlib.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include "mdt/codec.hpp"
#include "mdt/io.hpp"
#include "mdt/synth.hpp"
#include "mdt/volume.hpp"
#include "test_support.hpp"
#include "volume_files.hpp"

namespace {

namespace fs = std::filesystem;
using mdt::Error;
using mdt::SampleType;
using mdt::Volume;

using namespace mdt_test_files;

// ---- A NIfTI-1 header, field by field (nifti1.h offsets) --------------------------------

struct Nifti {
  std::vector<uint8_t> b = std::vector<uint8_t>(352, 0);
  bool big = false;
  template <class T>
  void put(std::size_t off, T v) {
    auto raw = std::bit_cast<std::array<uint8_t, sizeof(T)>>(v);
    if (big != (std::endian::native == std::endian::big)) std::reverse(raw.begin(), raw.end());
    std::memcpy(b.data() + off, raw.data(), sizeof(T));
  }
  Nifti(std::vector<int16_t> dims, int16_t datatype, int16_t bitpix, bool big_endian = false) : big(big_endian) {
    put<int32_t>(0, 348);
    put<int16_t>(40, static_cast<int16_t>(dims.size()));
    for (std::size_t j = 0; j < 7; ++j) put<int16_t>(42 + 2 * j, j < dims.size() ? dims[j] : int16_t{1});
    put<int16_t>(70, datatype);
    put<int16_t>(72, bitpix);
    for (std::size_t j = 0; j < 8; ++j) put<float>(76 + 4 * j, 1.0f);
    put<float>(108, 352.0f);
    std::memcpy(b.data() + 344, "n+1\0", 4);
  }
  void pixdim(std::size_t j, float v) { put<float>(76 + 4 * j, v); }
  void srow(int r, float a, float c1, float c2, float o) {
    const std::size_t base = 280 + 16 * static_cast<std::size_t>(r);
    put<float>(base, a), put<float>(base + 4, c1), put<float>(base + 8, c2), put<float>(base + 12, o);
  }
  std::vector<uint8_t> with(const std::vector<uint8_t>& data) const {
    auto out = b;
    out.insert(out.end(), data.begin(), data.end());
    return out;
  }
};

std::vector<uint8_t> le_i16(std::initializer_list<int16_t> v, bool big = false) {
  std::vector<uint8_t> out;
  for (int16_t x : v) {
    const auto u = static_cast<uint16_t>(x);
    if (big) out.push_back(static_cast<uint8_t>(u >> 8)), out.push_back(static_cast<uint8_t>(u & 0xff));
    else out.push_back(static_cast<uint8_t>(u & 0xff)), out.push_back(static_cast<uint8_t>(u >> 8));
  }
  return out;
}

TEST(Nifti, HandBuiltHeaderWithSformBothByteOrders) {
  const auto dir = mdt_test::temp_dir();
  for (bool big : {false, true}) {
    // 3 x 2 x 1 i16 samples -1..4 (dim[0] = 4 with a trailing extent of 1), an sform that
    // swaps the first two axes and scales z, xyzt_units mm + s, a description, a slope.
    Nifti h({3, 2, 1, 1}, 4, 16, big);
    h.srow(0, 0, 2, 0, 10);   // x = 2 j + 10
    h.srow(1, -1, 0, 0, 20);  // y = -i + 20
    h.srow(2, 0, 0, 3, 30);   // z = 3 k + 30
    h.put<int16_t>(254, 1);   // sform_code
    h.b[123] = 2 | 8;         // mm, s
    std::memcpy(h.b.data() + 148, "hand made", 9);
    h.put<float>(112, 0.5f);   // scl_slope
    h.put<float>(116, -1.0f);  // scl_inter
    const std::string path = dir + (big ? "/big.nii" : "/little.nii");
    write_bytes(path, h.with(le_i16({-1, 0, 1, 2, 3, 4}, big)));
    auto r = mdt::read_nifti(path);
    ASSERT_TRUE(r.is_ok()) << r.status().to_string();
    const Volume& v = r.value();
    EXPECT_EQ(v.dims(), (std::vector<uint64_t>{3, 2, 1}));  // the 4th extent of 1 is dropped
    ASSERT_EQ(v.type(), SampleType::i16);
    for (int i = 0; i < 6; ++i) EXPECT_EQ(v.as<int16_t>()[i], i - 1) << i;
    ASSERT_TRUE(v.frame().has_value());
    const auto& f = *v.frame();
    EXPECT_EQ(f.space, "right-anterior-superior");
    EXPECT_EQ(f.origin, (std::vector<double>{10, 20, 30}));
    ASSERT_EQ(f.directions.size(), 3u);
    EXPECT_EQ(f.directions[0], (std::vector<double>{0, -1, 0}));  // column 0 of the sform
    EXPECT_EQ(f.directions[1], (std::vector<double>{2, 0, 0}));
    EXPECT_EQ(f.directions[2], (std::vector<double>{0, 0, 3}));
    EXPECT_EQ(v.spacing(), (std::vector<double>{1, 2, 3}));
    EXPECT_EQ(f.units, (std::vector<std::string>{"mm", "mm", "mm"}));
    EXPECT_EQ(v.sample_info().content, "hand made");
    const auto& m = v.metadata();
    ASSERT_EQ(m.size(), 2u);
    EXPECT_EQ(m[0], (std::pair<std::string, std::string>{"nifti.scl_slope", "0.5"}));
    EXPECT_EQ(m[1], (std::pair<std::string, std::string>{"nifti.scl_inter", "-1"}));
  }
}

TEST(Nifti, QformQuaternionGivesTheRotation) {
  // A rotation by 90 degrees about z: quaternion (a, b, c, d) = (cos 45, 0, 0, sin 45), so
  // b = c = 0, d = sqrt(1/2). R maps x to y and y to -x. pixdim 2, 3, 4 and qfac -1 (the
  // third axis flipped). Hand-computed: axis 0 -> (0, 2, 0), axis 1 -> (-3, 0, 0),
  // axis 2 -> (0, 0, -4), origin (qoffset) (1, 2, 3).
  Nifti h({2, 2, 2}, 2, 8);
  h.pixdim(0, -1.0f);
  h.pixdim(1, 2.0f), h.pixdim(2, 3.0f), h.pixdim(3, 4.0f);
  h.put<int16_t>(252, 1);  // qform_code
  h.put<float>(264, static_cast<float>(std::sqrt(0.5)));
  h.put<float>(268, 1.0f), h.put<float>(272, 2.0f), h.put<float>(276, 3.0f);
  const auto path = mdt_test::temp_dir() + "/q.nii";
  write_bytes(path, h.with({1, 2, 3, 4, 5, 6, 7, 8}));
  auto r = mdt::read_nifti(path);
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  const auto& f = *r->frame();
  const std::vector<std::vector<double>> want{{0, 2, 0}, {-3, 0, 0}, {0, 0, -4}};
  for (std::size_t j = 0; j < 3; ++j)
    for (std::size_t c = 0; c < 3; ++c) EXPECT_NEAR(f.directions[j][c], want[j][c], 1e-6) << j << "," << c;
  EXPECT_EQ(f.origin, (std::vector<double>{1, 2, 3}));
  for (std::size_t j = 0; j < 3; ++j) EXPECT_NEAR(r->spacing()[j], 2.0 + static_cast<double>(j), 1e-6);
  for (int i = 0; i < 8; ++i) EXPECT_EQ(r->as<uint8_t>()[i], i + 1);
}

TEST(Nifti, NoTransformKeepsPixdimAsSpacingAndTimeAxis) {
  Nifti h({2, 1, 1, 3}, 16, 32);
  h.pixdim(1, 0.5f), h.pixdim(2, 0.0f) /* unset: 1 */, h.pixdim(3, -2.0f), h.pixdim(4, 1.5f);
  h.b[123] = 3 | 16;  // um, ms
  std::vector<uint8_t> data;
  for (float x : {1.f, 2.f, 3.f, 4.f, 5.f, 6.f}) {
    const auto raw = std::bit_cast<std::array<uint8_t, 4>>(x);
    data.insert(data.end(), raw.begin(), raw.end());
  }
  const auto path = mdt_test::temp_dir() + "/t.nii.gz";
  write_bytes(path, gzip(h.with(data)));
  auto r = mdt::read_nifti(path);
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  EXPECT_EQ(r->dims(), (std::vector<uint64_t>{2, 1, 1, 3}));
  EXPECT_FALSE(r->frame().has_value());
  EXPECT_EQ(r->spacing(), (std::vector<double>{0.5, 1, 2, 1.5}));
  ASSERT_EQ(r->axes().size(), 4u);
  EXPECT_EQ(r->axes()[0].unit, "um");
  EXPECT_EQ(r->axes()[3].kind, "time");
  EXPECT_EQ(r->axes()[3].unit, "ms");
  for (int i = 0; i < 6; ++i) EXPECT_EQ(r->as<float>()[i], static_cast<float>(i + 1));
}

TEST(Nifti, HeaderAndImagePair) {
  const auto dir = mdt_test::temp_dir();
  Nifti h({2, 2}, 512, 16);
  std::memcpy(h.b.data() + 344, "ni1\0", 4);
  h.put<float>(108, 0.0f);
  auto hdr = h.b;
  hdr.resize(348);
  write_bytes(dir + "/p.hdr", hdr);
  write_bytes(dir + "/p.img", le_i16({1, 2, 3, -1}));  // u16: 65535 last
  auto r = mdt::read_volume(dir + "/p.hdr");
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  ASSERT_EQ(r->type(), SampleType::u16);
  EXPECT_EQ(r->as<uint16_t>()[3], 65535);
  // The same header as a single file is refused: its magic says the data are elsewhere.
  write_bytes(dir + "/p.nii", h.with({}));
  EXPECT_EQ(mdt::read_nifti(dir + "/p.nii").code(), Error::parse_error);
}

TEST(Nifti, EveryTypeRoundTripsWithItsFrame) {
  const auto dir = mdt_test::temp_dir();
  for (SampleType t : kAllTypes) {
    for (const char* ext : {".nii", ".nii.gz"}) {
      Volume v = noise(t, {5, 4, 3, 2});
      mdt::SpaceFrame f;
      f.space = "left-posterior-superior";
      f.dimension = 3;
      f.origin = {-1.5, 2.25, 8};
      f.directions = {{0.5, 0, 0}, {0, 0.75, 0}, {0, 0, 2}, {}};
      f.units = {"mm", "mm", "mm"};
      v.set_frame(f);
      ASSERT_TRUE(v.set_spacing({0.5, 0.75, 2, 3}).is_ok());
      std::vector<mdt::AxisInfo> axes(4);
      axes[3].unit = "s";
      v.set_axes(axes);
      mdt::SampleInfo si;
      si.content = "round trip";
      v.set_sample_info(si);
      const std::string path = dir + "/rt" + ext;
      ASSERT_TRUE(mdt::write_nifti(v, path).is_ok());
      if (std::string(ext) == ".nii") {
        // The header fields at their offsets, little-endian.
        const auto b = slurp(path);
        ASSERT_EQ(b.size(), 352 + v.byte_size());
        EXPECT_EQ(b[0] | b[1] << 8, 348);
        EXPECT_EQ(std::memcmp(b.data() + 344, "n+1\0", 4), 0);
        EXPECT_EQ(b[40], 4);
      }
      auto r = mdt::read_nifti(path);
      ASSERT_TRUE(r.is_ok()) << r.status().to_string();
      EXPECT_EQ(r->type(), t);
      EXPECT_EQ(r->dims(), v.dims());
      EXPECT_EQ(bytes_of(*r), bytes_of(v)) << mdt::sample_type_name(t) << ext;
      EXPECT_EQ(r->spacing(), v.spacing());
      // Read back in RAS: x and y negated.
      ASSERT_TRUE(r->frame().has_value());
      EXPECT_EQ(r->frame()->space, "right-anterior-superior");
      EXPECT_EQ(r->frame()->origin, (std::vector<double>{1.5, -2.25, 8}));
      EXPECT_EQ(r->frame()->directions[0], (std::vector<double>{-0.5, 0, 0}));
      EXPECT_EQ(r->frame()->directions[1], (std::vector<double>{0, -0.75, 0}));
      EXPECT_TRUE(r->frame()->directions[3].empty());
      EXPECT_EQ(r->axes()[3].unit, "s");
      EXPECT_EQ(r->sample_info().content, "round trip");
    }
  }
}

// The qform the writer adds beside the sform: with the sform switched off (sform_code 0),
// the reader's quaternion path gives back the same frame, for rotations with and without a
// reflection (qfac -1) and for each branch of the matrix-to-quaternion conversion.
TEST(Nifti, WrittenQformMatchesTheSform) {
  const auto dir = mdt_test::temp_dir();
  const double c30 = std::sqrt(3.0) / 2, s30 = 0.5;
  const std::vector<std::vector<std::vector<double>>> frames{
      {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}},              // identity (trace branch)
      {{c30, s30, 0}, {-s30, c30, 0}, {0, 0, 1}},     // 30 degrees about z
      {{1, 0, 0}, {0, -1, 0}, {0, 0, -1}},            // 180 degrees about x (b branch)
      {{-1, 0, 0}, {0, 1, 0}, {0, 0, -1}},            // 180 degrees about y (c branch)
      {{-1, 0, 0}, {0, -1, 0}, {0, 0, 1}},            // 180 degrees about z (d branch)
      {{0, 1, 0}, {1, 0, 0}, {0, 0, 1}},              // axes swapped: a reflection, qfac -1
      {{0, 0, 1}, {c30, s30, 0}, {s30, -c30, 0}},     // oblique, left-handed
  };
  const std::vector<double> scale{0.7, 1.3, 2.5};
  for (std::size_t n = 0; n < frames.size(); ++n) {
    Volume v = noise(SampleType::u8, {3, 4, 5});
    mdt::SpaceFrame f;
    f.space = "right-anterior-superior";
    f.dimension = 3;
    f.origin = {4, -5, 6};
    for (std::size_t j = 0; j < 3; ++j) {
      std::vector<double> d = frames[n][j];
      for (auto& x : d) x *= scale[j];
      f.directions.push_back(d);
    }
    v.set_frame(f);
    ASSERT_TRUE(v.set_spacing(scale).is_ok());
    const std::string path = dir + "/q" + std::to_string(n) + ".nii";
    ASSERT_TRUE(mdt::write_nifti(v, path).is_ok());
    auto bytes = slurp(path);
    EXPECT_EQ(bytes[252] | bytes[253] << 8, 1) << n;  // qform_code written
    bytes[254] = bytes[255] = 0;                        // sform_code 0: the qform is used
    write_bytes(path, bytes);
    auto r = mdt::read_nifti(path);
    ASSERT_TRUE(r.is_ok()) << r.status().to_string();
    ASSERT_TRUE(r->frame().has_value());
    for (std::size_t j = 0; j < 3; ++j)
      for (std::size_t c = 0; c < 3; ++c)
        EXPECT_NEAR(r->frame()->directions[j][c], f.directions[j][c], 2e-6) << "frame " << n << " axis " << j;
    EXPECT_EQ(r->frame()->origin, f.origin);
  }
  // Directions that are not orthogonal (a sheared sform): the qform is their nearest rotation
  // (the polar factor, as nifti1_io writes it), with the axes' lengths in pixdim, so that a
  // reader of the qform alone (ITK) keeps an orientation. For a shear in the x-y plane the
  // polar factor is the rotation about z by atan2(m10 - m01, m00 + m11) of the unit columns.
  Volume v = noise(SampleType::u8, {2, 2, 2});
  mdt::SpaceFrame f;
  f.space = "right-anterior-superior";
  f.dimension = 3;
  f.origin = {0, 0, 0};
  f.directions = {{1, 0, 0}, {0.5, 1, 0}, {0, 0, 1}};
  v.set_frame(f);
  ASSERT_TRUE(v.set_spacing({1, std::sqrt(1.25), 1}).is_ok());
  ASSERT_TRUE(mdt::write_nifti(v, dir + "/shear.nii").is_ok());
  auto b = slurp(dir + "/shear.nii");
  EXPECT_EQ(b[252] | b[253] << 8, 1);
  EXPECT_EQ(b[254] | b[255] << 8, 1);
  auto r = mdt::read_nifti(dir + "/shear.nii");
  ASSERT_TRUE(r.is_ok());
  EXPECT_EQ(r->frame()->directions[1], (std::vector<double>{0.5, 1, 0}));  // the sform, exactly
  b[254] = b[255] = 0;  // the qform alone
  write_bytes(dir + "/shear.nii", b);
  auto q = mdt::read_nifti(dir + "/shear.nii");
  ASSERT_TRUE(q.is_ok() && q->frame().has_value());
  const double len1 = std::sqrt(1.25), phi = std::atan2(0.0 - 0.5 / len1, 1.0 + 1.0 / len1);
  const std::vector<std::vector<double>> want{
      {std::cos(phi), std::sin(phi), 0}, {-std::sin(phi) * len1, std::cos(phi) * len1, 0}, {0, 0, 1}};
  for (std::size_t j = 0; j < 3; ++j)
    for (std::size_t c = 0; c < 3; ++c)
      EXPECT_NEAR(q->frame()->directions[j][c], want[j][c], 2e-6) << "axis " << j << " component " << c;
}

// NIfTI-2: a header built by hand from nifti2.h's offsets (540 bytes, 64-bit dims, double
// fields), big-endian; and the writer's choice of NIfTI-2 for an extent over 32767.
TEST(Nifti, Version2ReadByHandAndWrittenForLongAxes) {
  const auto dir = mdt_test::temp_dir();
  std::vector<uint8_t> h(544, 0);
  auto put = [&](std::size_t off, auto x) {
    auto raw = std::bit_cast<std::array<uint8_t, sizeof(x)>>(x);
    if (std::endian::native == std::endian::little) std::reverse(raw.begin(), raw.end());  // big-endian file
    std::memcpy(h.data() + off, raw.data(), sizeof(x));
  };
  put(0, int32_t{540});
  std::memcpy(h.data() + 4, "n+2\0\r\n\032\n", 8);
  put(12, int16_t{512});  // u16
  put(14, int16_t{16});
  put(16, int64_t{2});
  put(24, int64_t{3}), put(32, int64_t{2});
  for (std::size_t j = 0; j < 8; ++j) put(104 + 8 * j, 1.0);
  put(112, 0.25);  // pixdim[1]
  put(168, int64_t{544});
  put(176, 2.0), put(184, 100.0);  // scl_slope, scl_inter
  put(348, int32_t{2});            // sform_code
  put(400, 0.0), put(408, 0.5), put(424, 7.0);   // srow_x: x = 0.5 j + 7
  put(432, 0.25), put(440, 0.0), put(456, 8.0);  // srow_y: y = 0.25 i + 8
  put(488, 9.0);                                 // srow_z: z = 9
  put(500, int32_t{2});                          // mm
  std::memcpy(h.data() + 240, "version two", 11);
  for (uint16_t x : {1, 2, 3, 400, 500, 65535}) h.push_back(static_cast<uint8_t>(x >> 8)), h.push_back(static_cast<uint8_t>(x & 0xff));
  write_bytes(dir + "/v2.nii", h);
  auto r = mdt::read_volume(dir + "/v2.nii");
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  EXPECT_EQ(r->dims(), (std::vector<uint64_t>{3, 2}));
  ASSERT_EQ(r->type(), SampleType::u16);
  EXPECT_EQ(r->as<uint16_t>()[3], 400);
  EXPECT_EQ(r->as<uint16_t>()[5], 65535);
  EXPECT_EQ(r->frame()->directions[0], (std::vector<double>{0, 0.25, 0}));
  EXPECT_EQ(r->frame()->directions[1], (std::vector<double>{0.5, 0, 0}));
  EXPECT_EQ(r->frame()->origin, (std::vector<double>{7, 8, 9}));
  EXPECT_EQ(r->sample_info().content, "version two");
  ASSERT_GE(r->metadata().size(), 2u);
  EXPECT_EQ(r->metadata()[0].second, "2");
  EXPECT_EQ(r->metadata()[1].second, "100");
  // An extent over 32767: NIfTI-2, read back the same.
  Volume big = noise(SampleType::i16, {40000, 2});
  ASSERT_TRUE(big.set_spacing({0.125, 3}).is_ok());
  ASSERT_TRUE(mdt::write_nifti(big, dir + "/long.nii.gz").is_ok());
  auto back = mdt::read_nifti(dir + "/long.nii.gz");
  ASSERT_TRUE(back.is_ok()) << back.status().to_string();
  EXPECT_EQ(back->dims(), big.dims());
  EXPECT_EQ(bytes_of(*back), bytes_of(big));
  EXPECT_EQ(back->spacing(), big.spacing());
}

TEST(Nifti, HostileHeadersFailWithNamedErrors) {
  const auto dir = mdt_test::temp_dir();
  struct Case {
    const char* name;
    std::function<void(Nifti&)> edit;
    std::size_t data_bytes;
    Error code;
    const char* text;
  };
  const std::vector<Case> cases{
      {"rank0", [](Nifti& h) { h.put<int16_t>(40, 0); }, 8, Error::corrupt_data, "dim[0] = 0"},
      {"rank8", [](Nifti& h) { h.put<int16_t>(40, 8); }, 8, Error::corrupt_data, "not 1..7"},
      {"negdim", [](Nifti& h) { h.put<int16_t>(44, -2); }, 8, Error::corrupt_data, "dim[2] = -2"},
      {"complex", [](Nifti& h) { h.put<int16_t>(70, 32); }, 8, Error::unsupported, "complex64"},
      {"bitpix", [](Nifti& h) { h.put<int16_t>(72, 16); }, 8, Error::corrupt_data, "bitpix 16"},
      {"voxoff", [](Nifti& h) { h.put<float>(108, 100.0f); }, 8, Error::corrupt_data, "inside the 348-byte header"},
      {"voxnan", [](Nifti& h) { h.put<float>(108, std::nanf("")); }, 8, Error::corrupt_data, "vox_offset"},
      {"short", [](Nifti&) {}, 5, Error::short_data, "samples"},
      // Data far short of vox_offset: the count is of the whole gap (it named a 16 KiB chunk).
      {"voxfar", [](Nifti& h) { h.put<float>(108, 20000.0f); }, 1000, Error::short_data, "need 8 bytes after vox_offset but the file holds 0"},
      {"magic", [](Nifti& h) { std::memcpy(h.b.data() + 344, "abc\0", 4); }, 8, Error::parse_error, "magic"},
      {"size", [](Nifti& h) { h.put<int32_t>(0, 1234); }, 8, Error::parse_error, "sizeof_hdr"},
      {"nifti2", [](Nifti& h) { h.put<int32_t>(0, 540); }, 300, Error::parse_error, "no NIfTI-2 magic"},
      {"srownan", [](Nifti& h) { h.put<int16_t>(254, 1); h.put<float>(280, std::nanf("")); }, 8, Error::corrupt_data, "srow"},
      {"srowzero", [](Nifti& h) { h.put<int16_t>(254, 1); }, 8, Error::corrupt_data, "zero vector"},
      {"huge", [](Nifti& h) { h.put<int16_t>(40, 4); for (std::size_t j = 0; j < 4; ++j) h.put<int16_t>(42 + 2 * j, 32767); },
       8, Error::limit_exceeded, ""},
      {"overflow", [](Nifti& h) { h.put<int16_t>(40, 7); for (std::size_t j = 0; j < 7; ++j) h.put<int16_t>(42 + 2 * j, 32767); },
       8, Error::size_overflow, "overflows"},
  };
  for (const auto& c : cases) {
    Nifti h({2, 2, 2}, 2, 8);
    c.edit(h);
    const std::string path = dir + "/" + c.name + ".nii";
    write_bytes(path, h.with(std::vector<uint8_t>(c.data_bytes, 7)));
    const auto before = slurp(path);
    auto r = mdt::read_nifti(path);
    ASSERT_FALSE(r.is_ok()) << c.name;
    EXPECT_EQ(r.code(), c.code) << c.name << ": " << r.status().to_string();
    EXPECT_NE(r.status().message().find(c.text), std::string::npos) << c.name << ": " << r.status().to_string();
    EXPECT_EQ(r.status().message().find('\n'), std::string::npos);
    EXPECT_EQ(slurp(path), before) << c.name;  // the input is never modified
  }
  // A truncated header, and a truncated or damaged gzip stream.
  Nifti h({2, 2, 2}, 2, 8);
  auto whole = h.with(std::vector<uint8_t>(8, 1));
  write_bytes(dir + "/cut.nii", std::vector<uint8_t>(whole.begin(), whole.begin() + 200));
  EXPECT_EQ(mdt::read_nifti(dir + "/cut.nii").code(), Error::short_data);
  auto z = gzip(whole);
  write_bytes(dir + "/cut.nii.gz", std::vector<uint8_t>(z.begin(), z.begin() + static_cast<long>(z.size() / 2)));
  EXPECT_EQ(mdt::read_nifti(dir + "/cut.nii.gz").code(), Error::short_data);
  z[z.size() / 2] ^= 0xff;
  z[z.size() / 2 + 1] ^= 0xff;
  write_bytes(dir + "/bad.nii.gz", z);
  const auto bad = mdt::read_nifti(dir + "/bad.nii.gz");
  EXPECT_TRUE(bad.code() == Error::corrupt_data || bad.code() == Error::short_data) << bad.status().to_string();
  EXPECT_EQ(mdt::read_nifti(dir + "/missing.nii").code(), Error::io_open);
  // Not expressible in NIfTI.
  EXPECT_EQ(mdt::write_nifti(noise(SampleType::u8, {1, 1, 1, 1, 1, 1, 1, 2}), dir + "/w.nii").code(), Error::unsupported);
  EXPECT_EQ(mdt::write_nifti(noise(SampleType::u8, {2, 2}), dir + "/w.hdr").code(), Error::invalid_argument);
  EXPECT_FALSE(fs::exists(dir + "/w.nii"));
}

// NIfTI keeps x, y, z in dim[1..3] and time in dim[4]. A 4-D series sliced at one z (x, y, t:
// two directions of a 3-D frame, then a time axis) is written as x, y, 1, t with its sform and
// the time step in pixdim[4] (it was written as a 3-D file whose z was the time axis in mm,
// without the frame). A spatial axis after a non-spatial one (a DWI NRRD with its gradient axis
// first) cannot be written without moving samples: refused, naming the axis. NRRD keeps both.
TEST(Nifti, OtherAxesGoAfterXyzPaddedWithExtentsOfOne) {
  const auto dir = mdt_test::temp_dir();
  Volume v = noise(SampleType::i16, {6, 5, 3});
  mdt::SpaceFrame f;
  f.space = "left-posterior-superior";
  f.dimension = 3;
  f.origin = {10, 20, 30};
  f.directions = {{-2, 0, 0}, {0, 0, 3}, {}};  // an oblique-free coronal slice: x and z
  ASSERT_TRUE(v.set_spacing({2, 3, 1.5}).is_ok());
  v.set_frame(f);
  std::vector<mdt::AxisInfo> axes(3);
  axes[0].kind = axes[1].kind = "space";
  axes[2].kind = "time";
  axes[2].unit = "s";
  v.set_axes(axes);
  EXPECT_TRUE(mdt::format_keeps_frame(v, mdt::VolumeFormat::nifti));
  ASSERT_TRUE(mdt::write_nifti(v, dir + "/xyt.nii").is_ok());
  const auto bytes = slurp(dir + "/xyt.nii");
  auto i16 = [&](std::size_t off) { int16_t x; std::memcpy(&x, bytes.data() + off, 2); return x; };
  auto f32 = [&](std::size_t off) { float x; std::memcpy(&x, bytes.data() + off, 4); return x; };
  EXPECT_EQ(i16(40), 4);  // dim[0]
  EXPECT_EQ((std::array<int16_t, 4>{i16(42), i16(44), i16(46), i16(48)}), (std::array<int16_t, 4>{6, 5, 1, 3}));
  EXPECT_EQ(f32(76 + 16), 1.5f);           // pixdim[4]: the time step
  EXPECT_EQ(bytes[123] & 0x38, 8);         // xyzt_units: seconds
  EXPECT_EQ(i16(254), 1);                  // sform_code
  // The missing third direction: the unit normal of the two given (x and z): y, in RAS.
  EXPECT_EQ((std::array<float, 4>{f32(280), f32(284), f32(288), f32(292)}), (std::array<float, 4>{2, 0, 0, -10}));
  EXPECT_EQ((std::array<float, 4>{f32(296), f32(300), f32(304), f32(308)}), (std::array<float, 4>{0, 0, 1, -20}));
  EXPECT_EQ((std::array<float, 4>{f32(312), f32(316), f32(320), f32(324)}), (std::array<float, 4>{0, 3, 0, 30}));
  EXPECT_EQ(i16(252), 1);  // orthogonal: a qform too
  auto back = mdt::read_nifti(dir + "/xyt.nii");
  ASSERT_TRUE(back.is_ok()) << back.status().to_string();
  EXPECT_EQ(back->dims(), (std::vector<uint64_t>{6, 5, 1, 3}));
  EXPECT_EQ(std::memcmp(back->data(), v.data(), v.byte_size()), 0);
  EXPECT_EQ(back->spacing()[3], 1.5);
  EXPECT_EQ(back->axes()[3].kind, "time");
  EXPECT_EQ(back->axes()[3].unit, "s");
  ASSERT_TRUE(back->frame().has_value());
  EXPECT_EQ(back->frame()->directions[0], (std::vector<double>{2, 0, 0}));   // LPS -> RAS
  EXPECT_EQ(back->frame()->directions[1], (std::vector<double>{0, 0, 3}));
  EXPECT_EQ(back->frame()->directions[2], (std::vector<double>{0, 1, 0}));
  EXPECT_EQ(back->frame()->origin, (std::vector<double>{-10, -20, 30}));

  // Gradient axis first (Slicer's DWI layout): refused, nothing written.
  Volume dwi = noise(SampleType::i16, {4, 6, 5, 3});
  mdt::SpaceFrame g = f;
  g.directions = {{}, {-1.5, 0, 0}, {0, -1.5, 0}, {0, 0, 2.5}};
  dwi.set_frame(g);
  std::vector<mdt::AxisInfo> dwi_axes(4);
  dwi_axes[0].kind = "list";
  dwi.set_axes(dwi_axes);
  EXPECT_FALSE(mdt::format_keeps_frame(dwi, mdt::VolumeFormat::nifti));
  EXPECT_TRUE(mdt::format_keeps_frame(dwi, mdt::VolumeFormat::nrrd));
  EXPECT_FALSE(mdt::format_keeps_frame(dwi, mdt::VolumeFormat::metaimage));
  const auto st = mdt::write_nifti(dwi, dir + "/dwi.nii");
  EXPECT_EQ(st.code(), Error::unsupported);
  EXPECT_NE(st.message().find("axis 0 (kind list) comes before spatial axis 1"), std::string::npos) << st.to_string();
  EXPECT_FALSE(fs::exists(dir + "/dwi.nii"));
  // Without a frame the kinds decide; a raw volume (no axis information) is all space as before.
  dwi.set_frame(std::nullopt);
  EXPECT_EQ(mdt::write_nifti(dwi, dir + "/dwi.nii").code(), Error::unsupported);
  dwi.set_axes({});
  EXPECT_TRUE(mdt::write_nifti(dwi, dir + "/dwi.nii").is_ok());
  // A malformed frame set through the API (fewer directions than axes, a short direction) is
  // not written, rather than read past its end: spacings only (ASan would catch the read).
  Volume odd = noise(SampleType::u8, {3, 3, 3});
  mdt::SpaceFrame few = f;
  few.directions = {{1, 0, 0}, {0, 1, 0}};
  odd.set_frame(few);
  EXPECT_FALSE(mdt::format_keeps_frame(odd, mdt::VolumeFormat::nifti));
  EXPECT_FALSE(mdt::format_keeps_frame(odd, mdt::VolumeFormat::metaimage));
  EXPECT_TRUE(mdt::write_nifti(odd, dir + "/odd.nii").is_ok());
  EXPECT_TRUE(mdt::write_metaimage(odd, dir + "/odd.mha").is_ok());
  few.directions = {{1, 0}, {0, 1, 0}, {0, 0, 1}};
  odd.set_frame(few);
  EXPECT_FALSE(mdt::format_keeps_frame(odd, mdt::VolumeFormat::nifti));
  EXPECT_FALSE(mdt::format_keeps_frame(odd, mdt::VolumeFormat::metaimage));
  EXPECT_TRUE(mdt::write_nifti(odd, dir + "/odd.nii").is_ok());
  EXPECT_TRUE(mdt::write_metaimage(odd, dir + "/odd.mha").is_ok());
  EXPECT_FALSE(mdt::read_nifti(dir + "/odd.nii")->frame().has_value());
  EXPECT_FALSE(mdt::read_metaimage(dir + "/odd.mha")->frame().has_value());
}

// The header fields that say what the samples mean survive NIfTI -> volume -> NIfTI: the
// intent's parameters (a t map's degrees of freedom were dropped beside its kept intent code),
// the space code of the transform (an MNI-152 file came back as scanner coordinates), cal_min
// / cal_max, toffset and aux_file; codes 5 (a template space, nifti1.h 2019) and above are
// read, not refused as corrupt; a valid slope beside a NaN intercept scales with intercept 0
// (it was dropped); NIfTI-2's double reals keep every digit in the metadata.
// A series' toffset is its time axis' first position (AxisInfo::min), so a decode of a time
// range moves it as it moves a NRRD axis min: t 2:6 of a series starting at 3 s, 0.75 s apart,
// starts at 4.5 s (it stayed 3, metadata no decode touched).
TEST(Nifti, TimeOffsetIsTheTimeAxisStartAndMovesWithARegion) {
  const auto dir = mdt_test::temp_dir();
  Nifti h({4, 4, 3, 6}, 2, 8);  // u8
  h.pixdim(4, 0.75f);
  h.put<float>(136, 3.0f);  // toffset
  h.b[123] = 2 | 8;         // mm, s
  std::vector<uint8_t> data(4 * 4 * 3 * 6);
  for (std::size_t i = 0; i < data.size(); ++i) data[i] = static_cast<uint8_t>(i * 5);
  write_bytes(dir + "/s.nii", h.with(data));
  auto r = mdt::read_nifti(dir + "/s.nii");
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  ASSERT_EQ(r->axes().size(), 4u);
  ASSERT_TRUE(r->axes()[3].min.has_value());
  EXPECT_EQ(*r->axes()[3].min, 3.0);
  for (const auto& kv : r->metadata()) EXPECT_NE(kv.first, "nifti.toffset");
  auto f32 = [](const std::vector<uint8_t>& b, std::size_t off) { float x; std::memcpy(&x, b.data() + off, 4); return x; };
  ASSERT_TRUE(mdt::write_nifti(*r, dir + "/back.nii").is_ok());
  EXPECT_EQ(f32(slurp(dir + "/back.nii"), 136), 3.0f);
  auto e = mdt::encode(*r, mdt::EncodeOptions::lossless());
  ASSERT_TRUE(e.is_ok()) << e.status().to_string();
  auto rd = mdt::Reader::open_memory(e->bytes);
  ASSERT_TRUE(rd.is_ok()) << rd.status().to_string();
  mdt::DecodeOptions d;
  d.region = mdt::Region::parse("0:4,0:4,0:3,2:6", r->dims()).value();
  auto part = rd->decode(d);
  ASSERT_TRUE(part.is_ok()) << part.status().to_string();
  ASSERT_TRUE(mdt::write_nifti(*part, dir + "/part.nii").is_ok());
  const auto out = slurp(dir + "/part.nii");
  EXPECT_EQ(f32(out, 136), 4.5f);
  EXPECT_EQ(std::memcmp(out.data() + 352, data.data() + 2 * 48, 4 * 48), 0);
  // Minutes, which NIfTI has no code for, are written in seconds: 1.5 min from 2 min is
  // pixdim[4] 90 s, toffset 120 s (the unit was dropped, the numbers kept).
  Volume m = std::move(r.value());
  auto axes = m.axes();
  axes[3].unit = "min";
  axes[3].min = 2.0;
  m.set_axes(axes);
  ASSERT_TRUE(m.set_spacing({1, 1, 1, 1.5}).is_ok());
  ASSERT_TRUE(mdt::write_nifti(m, dir + "/min.nii").is_ok());
  const auto mo = slurp(dir + "/min.nii");
  EXPECT_EQ(f32(mo, 76 + 4 * 4), 90.0f);  // pixdim[4]
  EXPECT_EQ(f32(mo, 136), 120.0f);
  EXPECT_EQ(mo[123] & 0x38, 8);  // seconds
  auto back = mdt::read_nifti(dir + "/min.nii");
  ASSERT_TRUE(back.is_ok());
  EXPECT_EQ(back->axes()[3].unit, "s");
}

TEST(Nifti, MeaningfulHeaderFieldsSurviveARoundTrip) {
  const auto dir = mdt_test::temp_dir();
  Nifti h({2, 2, 2}, 16, 32);
  h.srow(0, 2, 0, 0, -90);
  h.srow(1, 0, 2, 0, -126);
  h.srow(2, 0, 0, 2, -72);
  h.put<int16_t>(254, 4);  // sform_code: MNI-152
  h.put<int16_t>(68, 3);   // intent_code: t statistic
  h.put<float>(56, 12.0f); // intent_p1: degrees of freedom
  std::memcpy(h.b.data() + 328, "tstat", 5);
  h.put<float>(124, 5.0f);   // cal_max
  h.put<float>(128, -5.0f);  // cal_min
  h.put<float>(136, 0.5f);   // toffset
  std::memcpy(h.b.data() + 228, "lut.txt", 7);
  std::vector<uint8_t> data(32);
  for (std::size_t i = 0; i < 8; ++i) {
    const float x = static_cast<float>(i) - 3.5f;
    std::memcpy(data.data() + 4 * i, &x, 4);
  }
  write_bytes(dir + "/t.nii", h.with(data));
  auto r = mdt::read_nifti(dir + "/t.nii");
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  auto meta = [](const Volume& v, const std::string& key) {
    for (const auto& [k, value] : v.metadata())
      if (k == key) return value;
    return std::string("(absent)");
  };
  EXPECT_EQ(meta(*r, "nifti.intent_code"), "3");
  EXPECT_EQ(meta(*r, "nifti.intent_p1"), "12");
  EXPECT_EQ(meta(*r, "nifti.intent_p2"), "(absent)");
  EXPECT_EQ(meta(*r, "nifti.xform_code"), "4");
  EXPECT_EQ(meta(*r, "nifti.cal_min"), "-5");
  EXPECT_EQ(meta(*r, "nifti.cal_max"), "5");
  EXPECT_EQ(meta(*r, "nifti.toffset"), "0.5");
  EXPECT_EQ(meta(*r, "nifti.aux_file"), "lut.txt");
  ASSERT_TRUE(mdt::write_nifti(*r, dir + "/back.nii").is_ok());
  const auto out = slurp(dir + "/back.nii");
  auto i16 = [&](std::size_t off) { int16_t x; std::memcpy(&x, out.data() + off, 2); return x; };
  auto f32 = [&](std::size_t off) { float x; std::memcpy(&x, out.data() + off, 4); return x; };
  EXPECT_EQ(i16(68), 3);
  EXPECT_EQ(f32(56), 12.0f);
  EXPECT_EQ(i16(254), 4);  // sform_code
  EXPECT_EQ(i16(252), 4);  // qform_code: the same transform
  EXPECT_EQ(f32(124), 5.0f);
  EXPECT_EQ(f32(128), -5.0f);
  EXPECT_EQ(f32(136), 0.5f);
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(out.data() + 228)), "lut.txt");
  EXPECT_EQ(std::memcmp(out.data() + 352, data.data(), data.size()), 0);

  // A scanner-space file has no xform key: its sform is written with code 1, as before.
  h.put<int16_t>(254, 1);
  write_bytes(dir + "/s.nii", h.with(data));
  EXPECT_EQ(meta(mdt::read_nifti(dir + "/s.nii").value(), "nifti.xform_code"), "(absent)");
  // Code 5 (template) and a later code: read with their transform.
  for (int16_t code : {5, 9}) {
    h.put<int16_t>(254, code);
    write_bytes(dir + "/c.nii", h.with(data));
    auto c = mdt::read_nifti(dir + "/c.nii");
    ASSERT_TRUE(c.is_ok()) << code << ": " << c.status().to_string();
    EXPECT_TRUE(c->frame().has_value());
    EXPECT_EQ(meta(*c, "nifti.xform_code"), std::to_string(code));
  }
  h.put<int16_t>(254, -1);
  write_bytes(dir + "/c.nii", h.with(data));
  EXPECT_EQ(mdt::read_nifti(dir + "/c.nii").code(), Error::corrupt_data);
  // Slope 2, intercept NaN: slope 2, intercept 0 (nifti1_io's reading).
  h.put<int16_t>(254, 1);
  h.put<float>(112, 2.0f);
  h.put<float>(116, std::nanf(""));
  write_bytes(dir + "/nan.nii", h.with(data));
  auto n = mdt::read_nifti(dir + "/nan.nii");
  ASSERT_TRUE(n.is_ok());
  EXPECT_EQ(meta(*n, "nifti.scl_slope"), "2");
  EXPECT_EQ(meta(*n, "nifti.scl_inter"), "0");
}

// ---- MetaImage ----------------------------------------------------------------------------

std::vector<uint8_t> text_then(const std::string& header, const std::vector<uint8_t>& data) {
  std::vector<uint8_t> out(header.begin(), header.end());
  out.insert(out.end(), data.begin(), data.end());
  return out;
}

// A gzipped file declaring a huge volume (8 GiB of int16) with a few bytes of data: its size is
// unknown until inflated, so the volume is allocated first, but from untouched zeroed pages
// (Volume's calloc storage): the read fails with short_data and the process's peak memory
// grows by far less than the declaration (it zero-filled all 8 GiB first). Not under ASan,
// whose allocator and shadow memory count differently.
TEST(Nifti, GzipDeclaringAHugeVolumeCostsNoMemoryBeforeItsDataEnd) {
  if (MDT_TEST_UNDER_ASAN) GTEST_SKIP() << "ASan's allocator and shadow memory distort the peak";
  const auto dir = mdt_test::temp_dir();
  Nifti h({2048, 2048, 1024}, 4, 16);
  write_bytes(dir + "/huge.nii.gz", gzip(h.with(std::vector<uint8_t>(120, 7))));
  rusage before{};
  getrusage(RUSAGE_SELF, &before);
  auto r = mdt::read_volume(dir + "/huge.nii.gz");
  rusage after{};
  getrusage(RUSAGE_SELF, &after);
  EXPECT_EQ(r.code(), Error::short_data) << r.status().to_string();
  EXPECT_LT(after.ru_maxrss - before.ru_maxrss, 256 * 1024) << "peak grew by " << (after.ru_maxrss - before.ru_maxrss) << " kB";
}

TEST(MetaImage, HandWrittenMhaWithTransformAndByteOrder) {
  const auto dir = mdt_test::temp_dir();
  for (bool msb : {false, true}) {
    // Axis 0 along world y, axis 1 along world -x (rows of TransformMatrix), spacing 2 and 3.
    const std::string head = std::string("ObjectType = Image\r\nNDims = 2\nBinaryData = True\n") +
                             "BinaryDataByteOrderMSB = " + (msb ? "True" : "False") + "\n" +
                             "TransformMatrix = 0 1 -1 0\nOffset = 5 -7\nElementSpacing = 2 3\n" +
                             "Modality = MET_MOD_CT\nDimSize = 3 1\nElementType = MET_SHORT\nElementDataFile = LOCAL\n";
    const std::string path = dir + (msb ? "/b.mha" : "/l.mha");
    write_bytes(path, text_then(head, le_i16({-300, 0, 300}, msb)));
    auto r = mdt::read_volume(path);
    ASSERT_TRUE(r.is_ok()) << r.status().to_string();
    EXPECT_EQ(r->dims(), (std::vector<uint64_t>{3, 1}));
    EXPECT_EQ(r->as<int16_t>()[0], -300);
    EXPECT_EQ(r->as<int16_t>()[2], 300);
    ASSERT_TRUE(r->frame().has_value());
    EXPECT_EQ(r->frame()->space, "");
    EXPECT_EQ(r->frame()->dimension, 2);
    EXPECT_EQ(r->frame()->origin, (std::vector<double>{5, -7}));
    EXPECT_EQ(r->frame()->directions[0], (std::vector<double>{0, 2}));
    EXPECT_EQ(r->frame()->directions[1], (std::vector<double>{-3, 0}));
    EXPECT_EQ(r->spacing(), (std::vector<double>{2, 3}));
    ASSERT_EQ(r->metadata().size(), 1u);
    EXPECT_EQ(r->metadata()[0], (std::pair<std::string, std::string>{"Modality", "MET_MOD_CT"}));
  }
}

// A damaged header's bytes quoted in a message stay one printable line: line breaks and tabs
// become spaces, other control characters \xNN escapes (a terminal escape sequence is not
// passed through), for every Status the library makes.
TEST(MetaImage, BinaryHeaderLinesGiveOnePrintablePrintedLine) {
  const auto dir = mdt_test::temp_dir();
  const std::string head = std::string("ObjectType = Image\nab\rcd\x1b[31mef\x07\tgh\n") + "NDims = 1\n";
  write_bytes(dir + "/bin.mha", text_then(head, {}));
  auto r = mdt::read_volume(dir + "/bin.mha");
  ASSERT_FALSE(r.is_ok());
  EXPECT_EQ(r.code(), Error::parse_error);
  const std::string m = r.status().message();
  for (char c : m) EXPECT_FALSE(static_cast<unsigned char>(c) < 0x20 || c == 0x7f) << static_cast<int>(c) << " in " << m;
  EXPECT_NE(m.find("ab cd\\x1b[31mef\\x07 gh"), std::string::npos) << m;
  const mdt::Status s(Error::corrupt_data, "one\ntwo\x7f");
  EXPECT_EQ(s.message(), "one two\\x7f");
  EXPECT_EQ(s.to_string(), "corrupt_data: one two\\x7f");
}

TEST(MetaImage, MhdWithDataFileHeaderSizeAndZlib) {
  const auto dir = mdt_test::temp_dir();
  const std::vector<uint8_t> data{10, 20, 30, 40, 50, 60};
  // HeaderSize: bytes to skip in the data file; -1: the data end it.
  write_bytes(dir + "/d.raw", text_then("JUNK", data));
  write_bytes(dir + "/a.mhd", text_then("NDims = 3\nDimSize = 1 2 3\nElementType = MET_UCHAR\nHeaderSize = 4\n"
                                        "ElementDataFile = d.raw\n", {}));
  auto a = mdt::read_volume(dir + "/a.mhd");
  ASSERT_TRUE(a.is_ok()) << a.status().to_string();
  EXPECT_EQ(bytes_of(*a), data);
  EXPECT_FALSE(a->frame().has_value());
  write_bytes(dir + "/b.mhd", text_then("NDims = 3\nDimSize = 1 2 3\nElementType = MET_UCHAR\nHeaderSize = -1\n"
                                        "ElementDataFile = d.raw\n", {}));
  auto b = mdt::read_volume(dir + "/b.mhd");
  ASSERT_TRUE(b.is_ok()) << b.status().to_string();
  EXPECT_EQ(bytes_of(*b), data);
  auto named = mdt::metaimage_data_file(dir + "/b.mhd");
  ASSERT_TRUE(named.is_ok());
  EXPECT_EQ(fs::path(*named).filename(), "d.raw");
  // zlib CompressedData inside an .mha (compress2: the zlib wrapper, as ITK writes).
  uLongf n = compressBound(6);
  std::vector<uint8_t> z(n);
  ASSERT_EQ(compress2(z.data(), &n, data.data(), 6, 9), Z_OK);
  z.resize(n);
  write_bytes(dir + "/c.mha", text_then("NDims = 2\nDimSize = 3 2\nElementType = MET_UCHAR\nCompressedData = True\n"
                                        "CompressedDataSize = " + std::to_string(n) + "\nElementDataFile = LOCAL\n", z));
  auto c = mdt::read_volume(dir + "/c.mha");
  ASSERT_TRUE(c.is_ok()) << c.status().to_string();
  EXPECT_EQ(bytes_of(*c), data);
}

// HeaderSize in an .mha (LOCAL data) is read as MetaIO reads it: the byte of the file where
// the data start, or -1 for data that end the file. The reader ignored it there and took the
// bytes right after the header (7 bytes of junk read as samples, exit 0).
TEST(MetaImage, MhaHonoursHeaderSizeLikeMetaIO) {
  const auto dir = mdt_test::temp_dir();
  const std::vector<uint8_t> data{10, 20, 30, 40, 50, 60};
  const std::string fields = "NDims = 3\nDimSize = 1 2 3\nElementType = MET_UCHAR\n";
  // -1: junk after the header, the samples last.
  std::vector<uint8_t> junk{'g', 'a', 'r', 'b', 'a', 'g', 'e'};
  junk.insert(junk.end(), data.begin(), data.end());
  write_bytes(dir + "/m1.mha", text_then(fields + "HeaderSize = -1\nElementDataFile = LOCAL\n", junk));
  auto a = mdt::read_volume(dir + "/m1.mha");
  ASSERT_TRUE(a.is_ok()) << a.status().to_string();
  EXPECT_EQ(bytes_of(*a), data);
  // A byte offset from the start of the file, past the header.
  const std::string head = "ObjectType = Image\n" + fields + "HeaderSize = 200\nElementDataFile = LOCAL\n";
  std::vector<uint8_t> padded(200 - head.size(), 0);
  padded.insert(padded.end(), data.begin(), data.end());
  write_bytes(dir + "/m2.mha", text_then(head, padded));
  auto b = mdt::read_volume(dir + "/m2.mha");
  ASSERT_TRUE(b.is_ok()) << b.status().to_string();
  EXPECT_EQ(bytes_of(*b), data);
  // An offset inside the header, or -1 with fewer bytes after the header than the samples.
  write_bytes(dir + "/m3.mha", text_then(fields + "HeaderSize = 10\nElementDataFile = LOCAL\n", data));
  auto c = mdt::read_volume(dir + "/m3.mha");
  EXPECT_EQ(c.code(), Error::corrupt_data);
  EXPECT_NE(c.status().message().find("inside the header"), std::string::npos) << c.status().message();
  write_bytes(dir + "/m4.mha", text_then(fields + "HeaderSize = -1\nElementDataFile = LOCAL\n", {1, 2, 3}));
  auto d = mdt::read_volume(dir + "/m4.mha");
  EXPECT_EQ(d.code(), Error::short_data) << d.status().to_string();
}

// ElementSize is the spacing where ElementSpacing is absent (MetaIO); ElementSpacing wins.
// A header whose ElementDataFile line is missing says so, not "no '=' in <sample bytes>".
TEST(MetaImage, ElementSizeIsTheSpacingWithoutElementSpacing) {
  const auto dir = mdt_test::temp_dir();
  const std::vector<uint8_t> data{10, 20, 30, 40, 50, 60};
  const std::string fields = "NDims = 3\nDimSize = 1 2 3\nElementType = MET_UCHAR\n";
  write_bytes(dir + "/s.mha", text_then(fields + "ElementSize = 0.5 0.75 2\nElementDataFile = LOCAL\n", data));
  auto a = mdt::read_volume(dir + "/s.mha");
  ASSERT_TRUE(a.is_ok()) << a.status().to_string();
  EXPECT_EQ(a->spacing(), (std::vector<double>{0.5, 0.75, 2}));
  write_bytes(dir + "/t.mha",
              text_then(fields + "ElementSpacing = 1 1.5 3\nElementSize = 0.5 0.75 2\nElementDataFile = LOCAL\n", data));
  auto b = mdt::read_volume(dir + "/t.mha");
  ASSERT_TRUE(b.is_ok()) << b.status().to_string();
  EXPECT_EQ(b->spacing(), (std::vector<double>{1, 1.5, 3}));
  write_bytes(dir + "/u.mha", text_then(fields + "ElementSize = 0 1 1\nElementDataFile = LOCAL\n", data));
  EXPECT_EQ(mdt::read_volume(dir + "/u.mha").code(), Error::parse_error);
  write_bytes(dir + "/v.mha", text_then(fields, {0x00, 0x80, 0xb1, 0x0a, 0x01}));
  auto c = mdt::read_volume(dir + "/v.mha");
  EXPECT_EQ(c.code(), Error::parse_error);
  EXPECT_NE(c.status().message().find("binary data before any ElementDataFile line"), std::string::npos)
      << c.status().message();
}

TEST(MetaImage, EveryTypeRoundTripsWithItsFrame) {
  const auto dir = mdt_test::temp_dir();
  for (SampleType t : kAllTypes) {
    for (const char* ext : {".mha", ".mhd"}) {
      for (bool compress : {false, true}) {
        Volume v = noise(t, {4, 3, 5});
        mdt::SpaceFrame f;
        f.space = "right-anterior-superior";
        f.dimension = 3;
        f.origin = {1, 2, 3};
        f.directions = {{0.5, 0, 0}, {0, 0, 1.25}, {0, -2, 0}};
        v.set_frame(f);
        ASSERT_TRUE(v.set_spacing({0.5, 1.25, 2}).is_ok());
        v.set_metadata({{"Modality", "MET_MOD_MR"}, {"key with spaces", "dropped"}});
        const std::string path = dir + "/rt" + ext;
        mdt::MetaImageWriteOptions o;
        o.compress = compress;
        ASSERT_TRUE(mdt::write_metaimage(v, path, o).is_ok());
        auto r = mdt::read_metaimage(path);
        ASSERT_TRUE(r.is_ok()) << r.status().to_string();
        EXPECT_EQ(r->type(), t);
        EXPECT_EQ(bytes_of(*r), bytes_of(v)) << mdt::sample_type_name(t) << ext << compress;
        EXPECT_EQ(r->spacing(), v.spacing());
        // Read back in LPS: x and y negated.
        EXPECT_EQ(r->frame()->space, "left-posterior-superior");
        EXPECT_EQ(r->frame()->origin, (std::vector<double>{-1, -2, 3}));
        EXPECT_EQ(r->frame()->directions[1], (std::vector<double>{-0, -0, 1.25}));
        EXPECT_EQ(r->frame()->directions[2], (std::vector<double>{-0, 2, 0}));
        ASSERT_EQ(r->metadata().size(), 1u);
        EXPECT_EQ(r->metadata()[0].first, "Modality");
        if (std::string(ext) == ".mhd") EXPECT_TRUE(fs::exists(dir + (compress ? "/rt.zraw" : "/rt.raw")));
      }
    }
  }
}

TEST(MetaImage, HostileHeadersFailWithNamedErrors) {
  const auto dir = mdt_test::temp_dir();
  const std::string ok = "NDims = 2\nDimSize = 2 2\nElementType = MET_UCHAR\n";
  struct Case {
    const char* name;
    std::string header;
    std::size_t data_bytes;
    Error code;
    const char* text;
  };
  const std::vector<Case> cases{
      {"nokey", "hello world\n", 4, Error::parse_error, "not a MetaImage header"},
      {"first", "DimSize = 2 2\n", 4, Error::parse_error, "DimSize before NDims"},
      {"ndims", "NDims = 9\n", 4, Error::parse_error, "not 1..8"},
      // Found by the volfmt fuzzer: a matrix sized by a first NDims, read past by a second one.
      {"ndims2", "NDims = 1\nOrientation = 1\nNDims = 3\nDimSize = 1 1 1\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n",
       4, Error::parse_error, "NDims is given twice"},
      {"dimcount", "NDims = 2\nDimSize = 2\n", 4, Error::parse_error, "DimSize has 1 values"},
      {"dimzero", "NDims = 2\nDimSize = 2 0\n", 4, Error::parse_error, "not a positive integer"},
      {"type", "NDims = 2\nDimSize = 2 2\nElementType = MET_LONG_LONG\nElementDataFile = LOCAL\n", 4, Error::unsupported,
       "MET_LONG_LONG"},
      {"notype", "NDims = 2\nDimSize = 2 2\nElementDataFile = LOCAL\n", 4, Error::parse_error, "ElementType is required"},
      {"channels", ok + "ElementNumberOfChannels = 3\nElementDataFile = LOCAL\n", 4, Error::unsupported, "scalar"},
      {"ascii", ok + "BinaryData = False\nElementDataFile = LOCAL\n", 4, Error::unsupported, "ASCII"},
      {"spacing", ok + "ElementSpacing = 1 nan\nElementDataFile = LOCAL\n", 4, Error::parse_error, "finite"},
      {"list", ok + "ElementDataFile = LIST\n", 4, Error::unsupported, "LIST"},
      {"noend", ok, 0, Error::parse_error, "without ElementDataFile"},
      {"short", ok + "ElementDataFile = LOCAL\n", 3, Error::short_data, "expected"},
      {"zlib", ok + "CompressedData = True\nElementDataFile = LOCAL\n", 4, Error::corrupt_data, "corrupt"},
      {"zeromatrix", ok + "TransformMatrix = 1 0 0 0\nElementDataFile = LOCAL\n", 4, Error::corrupt_data, "row 1"},
      {"missing", ok + "ElementDataFile = nothere.raw\n", 0, Error::io_open, "nothere.raw"},
      {"huge", "NDims = 3\nDimSize = 100000 100000 100000\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n", 4,
       Error::limit_exceeded, ""},
      // Within the limits but far past the file: the short file is named before any allocation
      // (it reported a failed 32 GB allocation, or on a larger machine allocated it first).
      {"bigshort", "NDims = 3\nDimSize = 2000 2000 2000\nElementType = MET_FLOAT\nElementDataFile = LOCAL\n", 16,
       Error::short_data, "holds 16 data bytes after its header but 32000000000 are expected"},
      {"bigshortskip", "NDims = 3\nDimSize = 2000 2000 2000\nElementType = MET_FLOAT\nHeaderSize = 110\nElementDataFile = LOCAL\n",
       16, Error::short_data, "holds 6 data bytes after its header but 32000000000"},
  };
  for (const auto& c : cases) {
    const std::string path = dir + "/" + c.name + ".mha";
    write_bytes(path, text_then(c.header, std::vector<uint8_t>(c.data_bytes, 9)));
    const auto before = slurp(path);
    auto r = mdt::read_metaimage(path);
    ASSERT_FALSE(r.is_ok()) << c.name;
    EXPECT_EQ(r.code(), c.code) << c.name << ": " << r.status().to_string();
    EXPECT_NE(r.status().message().find(c.text), std::string::npos) << c.name << ": " << r.status().to_string();
    EXPECT_EQ(r.status().message().find('\n'), std::string::npos) << c.name;
    EXPECT_EQ(slurp(path), before) << c.name;
  }
  // A header line without end (no newline at all, over 64 KiB) is refused, not read forever.
  write_bytes(dir + "/long.mha", std::vector<uint8_t>(100000, 'N'));
  EXPECT_EQ(mdt::read_metaimage(dir + "/long.mha").code(), Error::parse_error);
}

// Nothing is lost on a failed write: a header that cannot be replaced leaves no new data file
// and keeps an old one; a full disk leaves nothing; no temporary is left behind.
TEST(MetaImage, FailedWritesLeaveNothingBehind) {
  const std::string dir = mdt_test::temp_dir();
  const Volume v = noise(SampleType::u8, {4, 4}, 1);
  fs::create_directory(dir + "/x.mhd");  // the header's name is taken by a directory
  EXPECT_EQ(mdt::write_metaimage(v, dir + "/x.mhd").code(), Error::io_write);
  EXPECT_FALSE(fs::exists(dir + "/x.raw"));
  EXPECT_EQ(mdt::write_metaimage(v, dir + "/x.mhd", {.compress = true}).code(), Error::io_write);
  EXPECT_FALSE(fs::exists(dir + "/x.zraw"));
  fs::remove(dir + "/x.mhd");
  ASSERT_TRUE(mdt::write_metaimage(v, dir + "/x.mhd").is_ok());
  const auto old_raw = slurp(dir + "/x.raw");
  fs::remove(dir + "/x.mhd");
  fs::create_directory(dir + "/x.mhd");
  EXPECT_EQ(mdt::write_metaimage(noise(SampleType::u8, {4, 4}, 2), dir + "/x.mhd").code(), Error::io_write);
  EXPECT_EQ(slurp(dir + "/x.raw"), old_raw);
  fs::create_directory(dir + "/y.nii");
  EXPECT_EQ(mdt::write_nifti(v, dir + "/y.nii").code(), Error::io_write);
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"x.mhd", "x.raw", "y.nii"}));
}

TEST(VolumeFormat, ToldByTheName) {
  using mdt::VolumeFormat;
  EXPECT_EQ(mdt::volume_format_of("a/b.NHDR"), VolumeFormat::nrrd);
  EXPECT_EQ(mdt::volume_format_of("b.nrrd"), VolumeFormat::nrrd);
  EXPECT_EQ(mdt::volume_format_of("b.nii"), VolumeFormat::nifti);
  EXPECT_EQ(mdt::volume_format_of("b.Nii.Gz"), VolumeFormat::nifti);
  EXPECT_EQ(mdt::volume_format_of("b.hdr"), VolumeFormat::nifti);
  EXPECT_EQ(mdt::volume_format_of("b.mha"), VolumeFormat::metaimage);
  EXPECT_EQ(mdt::volume_format_of("b.mhd"), VolumeFormat::metaimage);
  EXPECT_EQ(mdt::volume_format_of("b.raw"), VolumeFormat::raw);
  EXPECT_EQ(mdt::volume_format_of("b.gz"), VolumeFormat::unknown);
  EXPECT_EQ(mdt::volume_format_of(".nii"), VolumeFormat::unknown);  // a name that is all extension
  EXPECT_EQ(mdt::volume_format_of("b.TIF"), VolumeFormat::tiff);
  EXPECT_EQ(mdt::volume_format_of("b.tiff"), VolumeFormat::tiff);
  EXPECT_EQ(mdt::read_volume("x.png").code(), Error::unsupported);
}

}  // namespace
