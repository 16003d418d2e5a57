// NRRD and raw I/O: round trips for every type and layout, hand-written headers in teem's
// spellings, hostile headers with exact error codes, and the atomic writer's guarantees.
#include <gtest/gtest.h>
#include <zlib.h>

#include <fcntl.h>
#include <sched.h>
#include <sys/mount.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <csignal>
#include <cerrno>
#include <future>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "internal/volume_io.hpp"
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

std::vector<uint8_t> swapped(const Volume& v) {
  auto b = bytes_of(v);
  const std::size_t w = mdt::sample_size(v.type());
  for (std::size_t i = 0; i + w <= b.size(); i += w) std::reverse(b.begin() + static_cast<long>(i), b.begin() + static_cast<long>(i + w));
  return b;
}

std::string header(const std::string& type, const std::string& sizes, int dim, const std::string& extra) {
  return "NRRD0004\ntype: " + type + "\ndimension: " + std::to_string(dim) + "\nsizes: " + sizes + "\n" + extra;
}

// Each (extra header lines, message part): a 4x3x2 uchar header with those lines (and a.raw as
// its data file) is a parse_error whose message holds the part.
void expect_parse_errors(const std::string& dir, const std::vector<std::pair<std::string, std::string>>& cases) {
  for (const auto& [extra, part] : cases) {
    write_text(dir + "/c.nhdr", header("uchar", "4 3 2", 3, extra + "encoding: raw\ndata file: a.raw\n"));
    auto c = mdt::read_nrrd(dir + "/c.nhdr");
    ASSERT_FALSE(c.is_ok()) << extra;
    EXPECT_EQ(c.code(), Error::parse_error);
    EXPECT_NE(c.status().message().find(part), std::string::npos) << c.status().message();
  }
}

bool no_temp_files(const std::string& dir) {
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().filename().string().find(".tmp-") != std::string::npos) return false;
  return true;
}

TEST(NrrdRoundTrip, EveryTypeRawGzipDetachedAttached) {
  const std::string dir = mdt_test::temp_dir();
  for (auto t : kAllTypes) {
    for (bool gz : {false, true}) {
      for (bool detached : {true, false}) {
        SCOPED_TRACE(std::string(mdt::sample_type_name(t)) + (gz ? " gzip" : " raw") + (detached ? " detached" : " attached"));
        Volume v = noise(t, {7, 5, 3});
        ASSERT_TRUE(v.set_spacing({0.5, 1.25, 3.0}).is_ok());
        const std::string path = dir + "/v_" + mdt::sample_type_name(t) + (gz ? "_gz" : "") + (detached ? ".nhdr" : ".nrrd");
        mdt::NrrdWriteOptions opt;
        opt.gzip = gz;
        opt.detached = detached;
        ASSERT_TRUE(mdt::write_nrrd(v, path, opt).is_ok());
        if (detached) {
          const std::string data = (fs::path(path).replace_extension(gz ? ".raw.gz" : ".raw")).string();
          EXPECT_TRUE(fs::exists(data)) << data;
          if (!gz) {
            EXPECT_EQ(fs::file_size(data), v.byte_size());
          }
        }
        auto r = mdt::read_volume(path);
        ASSERT_TRUE(r.is_ok()) << r.status().to_string();
        EXPECT_EQ(r->type(), t);
        EXPECT_EQ(r->dims(), v.dims());
        EXPECT_EQ(r->spacing(), v.spacing());
        EXPECT_EQ(bytes_of(*r), bytes_of(v));
      }
    }
  }
  EXPECT_TRUE(no_temp_files(dir));
}

TEST(NrrdRoundTrip, RanksOneToEight) {
  const std::string dir = mdt_test::temp_dir();
  for (int k = 1; k <= 8; ++k) {
    std::vector<uint64_t> dims(static_cast<std::size_t>(k), 2);
    dims[0] = 3;
    Volume v = noise(SampleType::i16, dims);
    const std::string path = dir + "/r" + std::to_string(k) + ".nrrd";
    ASSERT_TRUE(mdt::write_nrrd(v, path, {.gzip = true, .detached = false}).is_ok());
    auto r = mdt::read_nrrd(path);
    ASSERT_TRUE(r.is_ok()) << r.status().to_string();
    EXPECT_EQ(r->dims(), dims);
    EXPECT_EQ(bytes_of(*r), bytes_of(v));
  }
}

TEST(NrrdRoundTrip, WrittenHeaderIsPlainNrrd0004) {
  const std::string dir = mdt_test::temp_dir();
  Volume v = noise(SampleType::u16, {4, 3});
  ASSERT_TRUE(v.set_spacing({3.2, 1.5}).is_ok());
  ASSERT_TRUE(mdt::write_nrrd(v, dir + "/h.nhdr").is_ok());
  const auto b = slurp(dir + "/h.nhdr");
  const std::string text(b.begin(), b.end());
  EXPECT_EQ(text.rfind("NRRD0004\n", 0), 0u);
  EXPECT_NE(text.find("type: unsigned short\n"), std::string::npos);
  EXPECT_NE(text.find("dimension: 2\n"), std::string::npos);
  EXPECT_NE(text.find("sizes: 4 3\n"), std::string::npos);
  EXPECT_NE(text.find("spacings: 3.2 1.5\n"), std::string::npos);
  EXPECT_NE(text.find("endian: little\n"), std::string::npos);
  EXPECT_NE(text.find("encoding: raw\n"), std::string::npos);
  EXPECT_NE(text.find("data file: h.raw\n"), std::string::npos);
  // Detached .raw is exactly the little-endian samples: read_raw agrees.
  std::vector<uint64_t> dims = {4, 3};
  auto r = mdt::read_raw(dir + "/h.raw", SampleType::u16, dims);
  ASSERT_TRUE(r.is_ok());
  EXPECT_EQ(bytes_of(*r), bytes_of(v));
}

// write_nrrd refuses what its reader could not give back: a metadata key starting with '#'
// (written as a comment line, dropped on reading) and a header line past the reader's 64 KiB
// line limit (a 70 KB value was written, then refused by read_nrrd). Just under it round-trips.
TEST(NrrdRoundTrip, WriterRefusesWhatItsReaderCannotGiveBack) {
  const std::string dir = mdt_test::temp_dir();
  const std::vector<uint64_t> dims{3, 2};
  auto v = Volume::create(SampleType::u8, dims).value();
  v.set_metadata({{"#note", "x"}});
  auto st = mdt::write_nrrd(v, dir + "/hash.nrrd");
  EXPECT_EQ(st.code(), Error::invalid_argument);
  EXPECT_NE(st.message().find("starts with '#'"), std::string::npos) << st.to_string();
  EXPECT_FALSE(std::filesystem::exists(dir + "/hash.nrrd"));
  v.set_metadata({{"long", std::string(70000, 'a')}});
  st = mdt::write_nrrd(v, dir + "/long.nrrd");
  EXPECT_EQ(st.code(), Error::invalid_argument);
  EXPECT_NE(st.message().find("readers take lines of at most"), std::string::npos) << st.to_string();
  v.set_metadata({{"long", std::string(65000, 'a')}});
  ASSERT_TRUE(mdt::write_nrrd(v, dir + "/ok.nrrd").is_ok());
  auto back = mdt::read_nrrd(dir + "/ok.nrrd");
  ASSERT_TRUE(back.is_ok()) << back.status().to_string();
  EXPECT_EQ(back->metadata(), v.metadata());
}

TEST(NrrdRead, BigEndianEveryType) {
  const std::string dir = mdt_test::temp_dir();
  const char* names[] = {"uchar", "signed char", "ushort", "short", "uint", "int", "float", "double"};
  int n = 0;
  for (auto t : kAllTypes) {
    Volume v = noise(t, {6, 4, 2}, 11);
    const std::string base = dir + "/be" + std::to_string(n);
    write_bytes(base + ".raw", swapped(v));
    write_text(base + ".nhdr", header(names[n], "6 4 2", 3, "endian: big\nencoding: raw\ndata file: be" + std::to_string(n) + ".raw\n"));
    auto r = mdt::read_nrrd(base + ".nhdr");
    ASSERT_TRUE(r.is_ok()) << r.status().to_string();
    EXPECT_EQ(r->type(), t);
    EXPECT_EQ(bytes_of(*r), bytes_of(v)) << names[n];
    // Same through gzip, attached.
    auto gz = gzip(swapped(v));
    std::string h = header(names[n], "6 4 2", 3, "endian: big\nencoding: gzip\n\n");
    std::vector<uint8_t> file(h.begin(), h.end());
    file.insert(file.end(), gz.begin(), gz.end());
    write_bytes(base + ".nrrd", file);
    auto g = mdt::read_nrrd(base + ".nrrd");
    ASSERT_TRUE(g.is_ok()) << g.status().to_string();
    EXPECT_EQ(bytes_of(*g), bytes_of(v)) << names[n];
    ++n;
  }
}

TEST(NrrdRead, EveryTeemTypeSpelling) {
  struct Case { const char* name; SampleType type; };
  const Case cases[] = {
      {"signed char", SampleType::i8}, {"int8", SampleType::i8}, {"int8_t", SampleType::i8},
      {"uchar", SampleType::u8}, {"unsigned char", SampleType::u8}, {"uint8", SampleType::u8},
      {"uint8_t", SampleType::u8}, {"short", SampleType::i16}, {"short int", SampleType::i16},
      {"signed short", SampleType::i16}, {"signed short int", SampleType::i16}, {"int16", SampleType::i16},
      {"int16_t", SampleType::i16}, {"ushort", SampleType::u16}, {"unsigned short", SampleType::u16},
      {"unsigned short int", SampleType::u16}, {"uint16", SampleType::u16}, {"uint16_t", SampleType::u16},
      {"int", SampleType::i32}, {"signed int", SampleType::i32}, {"int32", SampleType::i32},
      {"int32_t", SampleType::i32}, {"uint", SampleType::u32}, {"unsigned int", SampleType::u32},
      {"uint32", SampleType::u32}, {"uint32_t", SampleType::u32}, {"float", SampleType::f32},
      {"double", SampleType::f64}};
  const std::string dir = mdt_test::temp_dir();
  int n = 0;
  for (const auto& c : cases) {
    Volume v = noise(c.type, {3, 2}, static_cast<uint64_t>(n));
    const std::string base = dir + "/t" + std::to_string(n++);
    write_bytes(base + ".raw", bytes_of(v));
    write_text(base + ".nhdr", header(c.name, "3 2", 2, "endian: little\nencoding: raw\ndata file: " +
                                                          fs::path(base).filename().string() + ".raw\n"));
    auto r = mdt::read_nrrd(base + ".nhdr");
    ASSERT_TRUE(r.is_ok()) << c.name << ": " << r.status().to_string();
    EXPECT_EQ(r->type(), c.type) << c.name;
    EXPECT_EQ(bytes_of(*r), bytes_of(v)) << c.name;
  }
}

TEST(NrrdRead, SixtyFourBitIntegersAreUnsupported) {
  const std::string dir = mdt_test::temp_dir();
  for (const char* t : {"long long", "int64", "int64_t", "unsigned long long int", "uint64", "ulonglong"}) {
    write_text(dir + "/x.nrrd", header(t, "2", 1, "endian: little\nencoding: raw\n\n") + std::string(16, '\0'));
    auto r = mdt::read_nrrd(dir + "/x.nrrd");
    EXPECT_EQ(r.code(), Error::unsupported) << t;
    EXPECT_NE(r.status().message().find("64-bit"), std::string::npos) << r.status().message();
  }
}

// A multi-byte type without 'endian' is refused in the header's own words ("float", not our
// internal "f32").
TEST(NrrdRead, MissingEndianNamesTheHeadersType) {
  const std::string dir = mdt_test::temp_dir();
  for (const char* t : {"float", "unsigned short", "int"}) {
    write_text(dir + "/x.nrrd", header(t, "2", 1, "encoding: raw\n\n") + std::string(8, '\0'));
    auto r = mdt::read_nrrd(dir + "/x.nrrd");
    EXPECT_EQ(r.code(), Error::parse_error) << t;
    EXPECT_NE(r.status().message().find(std::string("type '") + t + "' has more than one byte"), std::string::npos)
        << r.status().message();
  }
}

TEST(NrrdRead, HeaderFeatures) {
  const std::string dir = mdt_test::temp_dir();
  Volume v = noise(SampleType::i16, {5, 4, 3}, 5);
  const auto data = bytes_of(v);

  // Comments, key/value pairs, ignored teem fields, "datafile" spelling, CRLF, NRRD0001,
  // a data file in a subdirectory relative to the header, line skip and byte skip.
  fs::create_directories(dir + "/sub");
  std::vector<uint8_t> padded;
  const std::string junk = "first junk line\nsecond\n";
  padded.insert(padded.end(), junk.begin(), junk.end());
  padded.insert(padded.end(), 7, 0xAB);
  padded.insert(padded.end(), data.begin(), data.end());
  padded.insert(padded.end(), 9, 0xCD);  // trailing bytes are ignored
  write_bytes(dir + "/sub/data.bin", padded);
  write_text(dir + "/a.nhdr",
             "NRRD0001\r\n# a comment\r\ncontent: test volume\r\ntype: signed short int\r\n"
             "dimension: 3\r\nsizes: 5  4\t3\r\nspacings: 2 nan 0.5\r\nkinds: domain domain domain\r\n"
             "space units: \"mm\" \"mm\" \"mm\"\r\nmodality:=CT\r\nendian: little\r\n"
             "encoding: raw\r\nline skip: 2\r\nbyte skip: 7\r\ndatafile: sub/data.bin\r\n");
  auto r = mdt::read_nrrd(dir + "/a.nhdr");
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  EXPECT_EQ(bytes_of(*r), data);
  EXPECT_EQ(r->spacing(), (std::vector<double>{2, 1, 0.5}));  // nan: unknown -> 1

  // byte skip -1: the data are the last bytes of the file.
  std::vector<uint8_t> tail(100 + data.size(), 0x11);
  std::copy(data.begin(), data.end(), tail.begin() + 100);
  write_bytes(dir + "/tail.raw", tail);
  write_text(dir + "/b.nhdr", header("short", "5 4 3", 3, "endian: little\nencoding: raw\nbyte skip: -1\ndata file: tail.raw\n"));
  auto b = mdt::read_nrrd(dir + "/b.nhdr");
  ASSERT_TRUE(b.is_ok()) << b.status().to_string();
  EXPECT_EQ(bytes_of(*b), data);

  // Absolute data file path; "gz" spelling; byte skip applied to the decompressed stream.
  std::vector<uint8_t> pre(13 + data.size(), 0x77);
  std::copy(data.begin(), data.end(), pre.begin() + 13);
  write_bytes(dir + "/c.raw.gz", gzip(pre));
  write_text(dir + "/c.nhdr", header("int16", "5 4 3", 3, "endian: little\nencoding: gz\nbyte skip: 13\ndata file: " + dir + "/c.raw.gz\n"));
  auto c = mdt::read_nrrd(dir + "/c.nhdr");
  ASSERT_TRUE(c.is_ok()) << c.status().to_string();
  EXPECT_EQ(bytes_of(*c), data);

  // Concatenated gzip members (as `cat a.gz b.gz` makes).
  std::vector<uint8_t> half1(data.begin(), data.begin() + 50), half2(data.begin() + 50, data.end());
  auto m = gzip(half1);
  auto m2 = gzip(half2);
  m.insert(m.end(), m2.begin(), m2.end());
  write_bytes(dir + "/d.raw.gz", m);
  write_text(dir + "/d.nhdr", header("short", "5 4 3", 3, "endian: little\nencoding: gzip\ndata file: d.raw.gz\n"));
  auto d = mdt::read_nrrd(dir + "/d.nhdr");
  ASSERT_TRUE(d.is_ok()) << d.status().to_string();
  EXPECT_EQ(bytes_of(*d), data);

  // Attached with line skip after the blank line; 1-byte type needs no endian.
  std::string h = header("uchar", "4", 1, "encoding: raw\nline skip: 1\n\nskip me\n");
  std::vector<uint8_t> att(h.begin(), h.end());
  for (uint8_t i = 1; i <= 4; ++i) att.push_back(i);
  write_bytes(dir + "/e.nrrd", att);
  auto e = mdt::read_nrrd(dir + "/e.nrrd");
  ASSERT_TRUE(e.is_ok()) << e.status().to_string();
  EXPECT_EQ(bytes_of(*e), (std::vector<uint8_t>{1, 2, 3, 4}));
}

// NRRD space fields (3D Slicer and ITK write these rather than spacings): the frame is kept,
// each spatial axis' spacing is its direction's length, and a non-spatial axis keeps its spacing.
TEST(NrrdRead, SpaceFieldsGiveTheFrameAndTheSpacing) {
  const std::string dir = mdt_test::temp_dir();
  Volume v = noise(SampleType::i16, {5, 4, 3, 2}, 6);
  write_bytes(dir + "/s.raw", bytes_of(v));
  write_text(dir + "/s.nhdr",
             header("short", "5 4 3 2", 4,
                    "space: LPS\nspace directions: (0.6, 0.8, 0) (0,-2,0)   (0,0,2.5) none\n"
                    "space origin: (-18.25,20.5,33)\nspacings: nan nan nan 1.5\n"
                    "measurement frame: (1,0,0) (0,0,-1) (0,1,0)\n"
                    "endian: little\nencoding: raw\ndata file: s.raw\n"));
  auto r = mdt::read_nrrd(dir + "/s.nhdr");
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  EXPECT_EQ(bytes_of(*r), bytes_of(v));
  EXPECT_EQ(r->spacing(), (std::vector<double>{1, 2, 2.5, 1.5}));
  ASSERT_TRUE(r->frame().has_value());
  const mdt::SpaceFrame& f = *r->frame();
  EXPECT_EQ(f.space, "left-posterior-superior");
  EXPECT_EQ(f.dimension, 3);
  EXPECT_EQ(f.origin, (std::vector<double>{-18.25, 20.5, 33}));
  ASSERT_EQ(f.directions.size(), 4u);
  EXPECT_EQ(f.directions[0], (std::vector<double>{0.6, 0.8, 0}));
  EXPECT_EQ(f.directions[1], (std::vector<double>{0, -2, 0}));
  EXPECT_TRUE(f.directions[3].empty());
  EXPECT_EQ(f.measurement_frame, (std::vector<std::vector<double>>{{1, 0, 0}, {0, 0, -1}, {0, 1, 0}}));

  // Written back: the same frame and spacings, NRRD's rules kept (nan spacing on spatial axes).
  ASSERT_TRUE(mdt::write_nrrd(*r, dir + "/w.nhdr").is_ok());
  const std::vector<uint8_t> wb = slurp(dir + "/w.nhdr");
  const std::string text(wb.begin(), wb.end());
  EXPECT_NE(text.find("space: left-posterior-superior\n"), std::string::npos) << text;
  EXPECT_NE(text.find("space directions: (0.6,0.8,0) (0,-2,0) (0,0,2.5) none\n"), std::string::npos) << text;
  EXPECT_NE(text.find("space origin: (-18.25,20.5,33)\n"), std::string::npos) << text;
  EXPECT_NE(text.find("spacings: nan nan nan 1.5\n"), std::string::npos) << text;
  EXPECT_NE(text.find("measurement frame: (1,0,0) (0,0,-1) (0,1,0)\n"), std::string::npos) << text;
  auto back = mdt::read_nrrd(dir + "/w.nhdr");
  ASSERT_TRUE(back.is_ok()) << back.status().to_string();
  EXPECT_EQ(back->frame(), r->frame());
  EXPECT_EQ(back->spacing(), r->spacing());

  // 'space dimension' instead of a name, and no 'space' at all (the vectors' length).
  for (const char* first : {"space dimension: 2\n", ""}) {
    write_text(dir + "/d.nhdr", header("short", "5 4 3 2", 4,
                                       std::string(first) + "space directions: (3,0) (0,4) none none\n"
                                       "endian: little\nencoding: raw\ndata file: s.raw\n"));
    auto d = mdt::read_nrrd(dir + "/d.nhdr");
    ASSERT_TRUE(d.is_ok()) << d.status().to_string();
    EXPECT_EQ(d->spacing(), (std::vector<double>{3, 4, 1, 1}));
    ASSERT_TRUE(d->frame().has_value());
    EXPECT_EQ(d->frame()->space, "");
    EXPECT_EQ(d->frame()->dimension, 2);
    EXPECT_TRUE(d->frame()->origin.empty());
  }

  // A volume without space fields has no frame.
  write_text(dir + "/n.nhdr", header("short", "5 4 3 2", 4, "endian: little\nencoding: raw\ndata file: s.raw\n"));
  EXPECT_FALSE(mdt::read_nrrd(dir + "/n.nhdr")->frame().has_value());

  // Directions whose squares overflow (or underflow) still have their length: 1e160 was inf,
  // and compress wrote a file its own reader refused. A length past the double range would be
  // an infinite spacing, which no Volume holds: the header is refused.
  write_text(dir + "/h.nhdr", header("short", "5 4 3 2", 4,
                                     "space directions: (1e160,0) (0,1e-170) none none\n"
                                     "endian: little\nencoding: raw\ndata file: s.raw\n"));
  auto huge = mdt::read_nrrd(dir + "/h.nhdr");
  ASSERT_TRUE(huge.is_ok()) << huge.status().to_string();
  EXPECT_EQ(huge->spacing(), (std::vector<double>{1e160, 1e-170, 1, 1}));
  auto enc = mdt::encode(*huge, mdt::EncodeOptions::lossless());
  ASSERT_TRUE(enc.is_ok()) << enc.status().to_string();
  EXPECT_TRUE(mdt::check_memory(enc->bytes).is_ok()) << mdt::check_memory(enc->bytes).to_string();
  EXPECT_EQ(mdt::Reader::open_memory(enc->bytes)->info().spacing, huge->spacing());
  write_text(dir + "/o.nhdr", header("short", "5 4 3 2", 4,
                                     "space directions: (1.5e308,1.5e308) (0,1) none none\n"
                                     "endian: little\nencoding: raw\ndata file: s.raw\n"));
  auto over = mdt::read_nrrd(dir + "/o.nhdr");
  EXPECT_EQ(over.code(), Error::parse_error);
  EXPECT_NE(over.status().message().find("line 5: direction of axis 0 is longer than the largest double"), std::string::npos)
      << over.status().message();

  // Spacings: "nan" (unknown) reads as 1, a negative one (the axis runs backwards) as its size.
  write_text(dir + "/n.nhdr", header("short", "5 4 3 2", 4, "spacings: -0.5 nan 2 -3\nendian: little\nencoding: raw\ndata file: s.raw\n"));
  auto neg = mdt::read_nrrd(dir + "/n.nhdr");
  ASSERT_TRUE(neg.is_ok()) << neg.status().to_string();
  EXPECT_EQ(neg->spacing(), (std::vector<double>{0.5, 1, 2, 3}));
}

// NRRD "key:=value" lines are kept in order (a key may hold ':'; a "field: " before ":=" makes
// the line a field) and written back as they were read.
TEST(NrrdRead, KeyValuePairsAreKeptInOrder) {
  const std::string dir = mdt_test::temp_dir();
  Volume v = noise(SampleType::u8, {4, 3}, 2);
  write_bytes(dir + "/k.raw", bytes_of(v));
  write_text(dir + "/k.nhdr", header("uchar", "4 3", 2,
                                     "modality:=DWMRI\nDWMRI_gradient_0001:= 0.707 0.707 0\nitk:Origin:=a:=b\n"
                                     "content: x:=y\nempty:=\nencoding: raw\ndata file: k.raw\n"));
  auto r = mdt::read_nrrd(dir + "/k.nhdr");
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  const std::vector<std::pair<std::string, std::string>> want = {
      {"modality", "DWMRI"}, {"DWMRI_gradient_0001", " 0.707 0.707 0"}, {"itk:Origin", "a:=b"}, {"empty", ""}};
  EXPECT_EQ(r->metadata(), want);
  ASSERT_TRUE(mdt::write_nrrd(*r, dir + "/w.nhdr").is_ok());
  const std::vector<uint8_t> wb = slurp(dir + "/w.nhdr");
  const std::string text(wb.begin(), wb.end());
  EXPECT_NE(text.find("modality:=DWMRI\nDWMRI_gradient_0001:= 0.707 0.707 0\nitk:Origin:=a:=b\nempty:=\n"), std::string::npos) << text;
  EXPECT_EQ(mdt::read_nrrd(dir + "/w.nhdr")->metadata(), want);

  // An entry the format cannot hold is refused, and nothing is written.
  Volume bad = *r;
  bad.set_metadata({{"a:=b", "c"}});
  EXPECT_EQ(mdt::write_nrrd(bad, dir + "/x.nhdr").code(), Error::invalid_argument);
  bad.set_metadata({{"note", "two\nlines"}});
  const mdt::Status in_value = mdt::write_nrrd(bad, dir + "/x.nhdr");
  EXPECT_EQ(in_value.code(), Error::invalid_argument);
  // The message says where: the value (it used to say the key).
  EXPECT_NE(in_value.message().find("('note') holds a line break or NUL in its value"), std::string::npos) << in_value.message();
  bad.set_metadata({{"two\rlines", "x"}});
  EXPECT_NE(mdt::write_nrrd(bad, dir + "/x.nhdr").message().find("in its key"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir + "/x.nhdr"));
}

// Per-axis kinds, labels, units and centerings are kept ("???" and "none": not given) and
// written back; labels and units are quoted strings with \" and \\ escapes.
TEST(NrrdRead, PerAxisFieldsAreKept) {
  const std::string dir = mdt_test::temp_dir();
  Volume v = noise(SampleType::u8, {4, 3, 2}, 2);
  write_bytes(dir + "/a.raw", bytes_of(v));
  write_text(dir + "/a.nhdr", header("uchar", "4 3 2", 3,
                                     "kinds: list domain ???\nlabels: \"grad\" \"y \\\"in\\\" \\\\ mm\"  \"\"\n"
                                     "units: \"\" \"mm\" \"s\"\ncenterings: none Cell node\nencoding: raw\ndata file: a.raw\n"));
  auto r = mdt::read_nrrd(dir + "/a.nhdr");
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  const std::vector<mdt::AxisInfo> want = {{"list", "grad", "", ""}, {"domain", "y \"in\" \\ mm", "mm", "cell"}, {"", "", "s", "node"}};
  EXPECT_EQ(r->axes(), want);
  ASSERT_TRUE(mdt::write_nrrd(*r, dir + "/w.nhdr").is_ok());
  const std::vector<uint8_t> wb = slurp(dir + "/w.nhdr");
  const std::string text(wb.begin(), wb.end());
  EXPECT_NE(text.find("kinds: list domain ???\n"), std::string::npos) << text;
  EXPECT_NE(text.find("labels: \"grad\" \"y \\\"in\\\" \\\\ mm\" \"\"\n"), std::string::npos) << text;
  EXPECT_EQ(mdt::read_nrrd(dir + "/w.nhdr")->axes(), want);
  // No per-axis fields: none kept, none written.
  write_text(dir + "/b.nhdr", header("uchar", "4 3 2", 3, "encoding: raw\ndata file: a.raw\n"));
  EXPECT_TRUE(mdt::read_nrrd(dir + "/b.nhdr")->axes().empty());
  // Malformed.
  expect_parse_errors(dir, {
           {"kinds: domain domain\n", "line 5: kinds has 2 values but dimension is 3"},
           {"centerings: cell middle cell\n", "line 5: centering 'middle' is neither cell nor node"},
           {"labels: \"a\" \"b\n", "line 5: labels: a string has no closing quote"},
           {"units: mm mm mm\n", "line 5: units: expected a quoted string"}});
}

// "space units" (with a space), "axis mins" and "thicknesses" are kept ("nan": not given) and
// written back; an axis min on an axis with a space direction is refused, as teem does.
TEST(NrrdRead, SpaceUnitsAxisMinsAndThicknessesAreKept) {
  const std::string dir = mdt_test::temp_dir();
  Volume v = noise(SampleType::u8, {4, 3, 2}, 2);
  write_bytes(dir + "/a.raw", bytes_of(v));
  write_text(dir + "/a.nhdr", header("uchar", "4 3 2", 3,
                                     "space: RAS\nspace directions: (0.5,0,0) (0,0.5,0) none\n"
                                     "space units: \"mm\" \"\\\"um\\\"\" \"mm\"\n"
                                     "axis mins: nan nan -3.25\nthicknesses: 1.2 nan 4\nspacings: nan nan 2\n"
                                     "encoding: raw\ndata file: a.raw\n"));
  auto r = mdt::read_nrrd(dir + "/a.nhdr");
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  ASSERT_TRUE(r->frame().has_value());
  EXPECT_EQ(r->frame()->units, (std::vector<std::string>{"mm", "\"um\"", "mm"}));
  ASSERT_EQ(r->axes().size(), 3u);
  EXPECT_EQ(r->axes()[0].min, std::nullopt);
  EXPECT_EQ(r->axes()[2].min, -3.25);
  EXPECT_EQ(r->axes()[0].thickness, 1.2);
  EXPECT_EQ(r->axes()[1].thickness, std::nullopt);
  EXPECT_EQ(r->axes()[2].thickness, 4.0);
  ASSERT_TRUE(mdt::write_nrrd(*r, dir + "/w.nhdr").is_ok());
  const std::vector<uint8_t> wb = slurp(dir + "/w.nhdr");
  const std::string text(wb.begin(), wb.end());
  EXPECT_NE(text.find("space units: \"mm\" \"\\\"um\\\"\" \"mm\"\n"), std::string::npos) << text;
  EXPECT_NE(text.find("axis mins: nan nan -3.25\n"), std::string::npos) << text;
  EXPECT_NE(text.find("thicknesses: 1.2 nan 4\n"), std::string::npos) << text;
  auto back = mdt::read_nrrd(dir + "/w.nhdr");
  ASSERT_TRUE(back.is_ok()) << back.status().to_string();
  EXPECT_EQ(back->frame(), r->frame());
  EXPECT_EQ(back->axes(), r->axes());
  // The writer refuses what teem would refuse to read.
  Volume bad = *r;
  std::vector<mdt::AxisInfo> ax = r->axes();
  ax[0].min = 1.0;
  bad.set_axes(ax);
  EXPECT_EQ(mdt::write_nrrd(bad, dir + "/x.nhdr").code(), Error::invalid_argument);
  EXPECT_FALSE(fs::exists(dir + "/x.nhdr"));
  // Malformed.
  expect_parse_errors(dir, {
           {"axis mins: 1 2\n", "line 5: axis mins has 2 values but dimension is 3"},
           {"thicknesses: 1 x 2\n", "line 5: thickness 'x' is not a finite number or nan"},
           {"axis mins: 1 inf 2\n", "line 5: axis min 'inf' is not a finite number or nan"},
           {"space: RAS\nspace directions: (1,0,0) (0,1,0) (0,0,1)\naxis mins: 0 nan nan\n",
            "line 7: axis 0 has both an axis min and a space direction"},
           {"space: RAS\nspace directions: (1,0,0) (0,1,0) (0,0,1)\nspace units: \"mm\" \"mm\"\n",
            "line 7: space units has 2 values but the space dimension is 3"}});
}

// "sample units", "content", "old min" and "old max" are kept and written back.
TEST(NrrdRead, SampleInfoIsKept) {
  const std::string dir = mdt_test::temp_dir();
  Volume v = noise(SampleType::u8, {4, 3, 2}, 2);
  write_bytes(dir + "/a.raw", bytes_of(v));
  write_text(dir + "/a.nhdr", header("uchar", "4 3 2", 3,
                                     "sample units:  HU \ncontent: CT head, quantized\noldmin: -1024\nold max: 3071.5\n"
                                     "encoding: raw\ndata file: a.raw\n"));
  auto r = mdt::read_nrrd(dir + "/a.nhdr");
  ASSERT_TRUE(r.is_ok()) << r.status().to_string();
  const mdt::SampleInfo want{"HU", "CT head, quantized", -1024.0, 3071.5};
  EXPECT_EQ(r->sample_info(), want);
  ASSERT_TRUE(mdt::write_nrrd(*r, dir + "/w.nhdr").is_ok());
  const std::vector<uint8_t> wb = slurp(dir + "/w.nhdr");
  const std::string text(wb.begin(), wb.end());
  EXPECT_NE(text.find("content: CT head, quantized\nsample units: HU\nold min: -1024\nold max: 3071.5\n"), std::string::npos) << text;
  EXPECT_EQ(mdt::read_nrrd(dir + "/w.nhdr")->sample_info(), want);
  // None given: none kept, none written.
  write_text(dir + "/b.nhdr", header("uchar", "4 3 2", 3, "old min: nan\nencoding: raw\ndata file: a.raw\n"));
  auto b = mdt::read_nrrd(dir + "/b.nhdr");
  ASSERT_TRUE(b.is_ok()) << b.status().to_string();
  EXPECT_TRUE(b->sample_info().empty());
  expect_parse_errors(dir, {
           {"old min: low\n", "line 5: old min 'low' is not a finite number or nan"},
           {"old max: -inf\n", "line 5: old max '-inf' is not a finite number or nan"},
           {"old min: 5\nold max: 1\n", "line 6: sample info: old min is above old max"},
           {"content: a\ncontent: b\n", "line 6: duplicate field 'content'"},
           {std::string("sample units: a\rb\n"), "line 5: sample units holds a carriage return or NUL"},
           {std::string("content: a\0b\n", 13), "line 5: content holds a carriage return or NUL"}});
}

// nrrd_data_file: the data file a header names, resolved against the header's directory (an
// absolute path as given), "" for an attached header; a malformed or multi-file header is the
// read's own error.
TEST(NrrdRead, DataFileTheHeaderNames) {
  const std::string dir = mdt_test::temp_dir();
  fs::create_directories(dir + "/sub");
  write_text(dir + "/sub/a.nhdr", header("uchar", "2 2", 2, "encoding: raw\ndata file: ../data/a.bin\n"));
  auto a = mdt::nrrd_data_file(dir + "/sub/a.nhdr");
  ASSERT_TRUE(a.is_ok()) << a.status().to_string();
  EXPECT_EQ(fs::path(*a), fs::path(dir + "/sub/../data/a.bin"));
  write_text(dir + "/b.nhdr", header("uchar", "2 2", 2, "encoding: raw\ndatafile: /somewhere/b.raw\n"));
  EXPECT_EQ(mdt::nrrd_data_file(dir + "/b.nhdr").value(), "/somewhere/b.raw");
  write_text(dir + "/c.nrrd", header("uchar", "2 2", 2, "encoding: raw\n\n") + std::string(4, '\0'));
  EXPECT_EQ(mdt::nrrd_data_file(dir + "/c.nrrd").value(), "");
  write_text(dir + "/d.nhdr", header("uchar", "2 2", 2, "encoding: raw\ndata file: LIST\nd0.raw\n"));
  EXPECT_EQ(mdt::nrrd_data_file(dir + "/d.nhdr").code(), Error::unsupported);
  write_text(dir + "/e.nhdr", "NRRD0004\ntype: uchar\n");
  EXPECT_EQ(mdt::nrrd_data_file(dir + "/e.nhdr").code(), mdt::read_nrrd(dir + "/e.nhdr").code());
  EXPECT_EQ(mdt::nrrd_data_file(dir + "/missing.nhdr").code(), Error::io_open);
}

TEST(NrrdWrite, RefusesAFrameOrAxesThatDoNotFitTheVolume) {
  const std::string dir = mdt_test::temp_dir();
  Volume v = noise(SampleType::u8, {4, 4}, 1);
  v.set_frame(mdt::SpaceFrame{"left-posterior-superior", 3, {}, {{1, 0, 0}}});  // one direction, two axes
  const mdt::Status st = mdt::write_nrrd(v, dir + "/x.nhdr");
  EXPECT_EQ(st.code(), Error::invalid_argument) << st.to_string();
  EXPECT_FALSE(fs::exists(dir + "/x.nhdr"));
  // Axis descriptions that do not fit: one entry for two axes, or a centering NRRD lacks.
  v.set_frame(std::nullopt);
  v.set_axes({{"domain", "", "", ""}});
  const mdt::Status sa = mdt::write_nrrd(v, dir + "/x.nhdr");
  EXPECT_EQ(sa.code(), Error::invalid_argument) << sa.to_string();
  EXPECT_NE(sa.message().find("axis info has 1 entries for 2 axes"), std::string::npos) << sa.message();
  v.set_axes({{"domain", "", "", "middle"}, {}});
  EXPECT_EQ(mdt::write_nrrd(v, dir + "/x.nhdr").code(), Error::invalid_argument);
  EXPECT_FALSE(fs::exists(dir + "/x.nhdr"));
}

// A detached write is one operation: when the header cannot be written (here its path is a
// directory) the data file is not left behind, and an old pair is left as it was. The data
// file used to be written (and an old one replaced) before the header failed.
TEST(NrrdWrite, FailedDetachedWriteLeavesNoDataFile) {
  const std::string dir = mdt_test::temp_dir();
  const Volume v = noise(SampleType::u8, {4, 4}, 1);
  // A name with a line break cannot be the header's 'data file' line (a header no reader could
  // parse was written), for NRRD and MetaImage alike; nothing is written.
  for (const std::string name : {"new\nline.nhdr", "cr\rname.mhd"}) {
    const mdt::Status st = name.ends_with(".nhdr") ? mdt::write_nrrd(v, dir + "/" + name) : mdt::write_metaimage(v, dir + "/" + name);
    EXPECT_EQ(st.code(), Error::invalid_argument) << name << ": " << st.to_string();
    EXPECT_NE(st.message().find("holds a line break"), std::string::npos) << st.message();
  }
  EXPECT_TRUE(fs::is_empty(dir));
  fs::create_directory(dir + "/x.nhdr");
  const mdt::Status st = mdt::write_nrrd(v, dir + "/x.nhdr");
  EXPECT_EQ(st.code(), Error::io_write) << st.to_string();
  EXPECT_FALSE(fs::exists(dir + "/x.raw"));
  const mdt::Status sg = mdt::write_nrrd(v, dir + "/x.nhdr", {.gzip = true});
  EXPECT_EQ(sg.code(), Error::io_write) << sg.to_string();
  EXPECT_FALSE(fs::exists(dir + "/x.raw.gz"));
  // An existing data file whose header cannot be replaced keeps its bytes.
  fs::remove(dir + "/x.nhdr");
  ASSERT_TRUE(mdt::write_nrrd(v, dir + "/x.nhdr").is_ok());
  const auto old_raw = mdt::read_file(dir + "/x.raw");
  ASSERT_TRUE(old_raw.is_ok());
  fs::remove(dir + "/x.nhdr");
  fs::create_directory(dir + "/x.nhdr");
  EXPECT_EQ(mdt::write_nrrd(noise(SampleType::u8, {4, 4}, 2), dir + "/x.nhdr").code(), Error::io_write);
  const auto raw = mdt::read_file(dir + "/x.raw");
  ASSERT_TRUE(raw.is_ok());
  EXPECT_EQ(raw.value(), old_raw.value());
  // Nothing else (no temporary) is left in the directory.
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"x.nhdr", "x.raw"}));
}

struct BadHeader {
  const char* name;
  std::string text;
  Error code;
  const char* message_part;
};

TEST(NrrdRead, MalformedHeadersGiveExactErrors) {
  const std::string ok_tail = "endian: little\nencoding: raw\n\n";
  const std::vector<BadHeader> cases = {
      {"sizes count", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 4\nencoding: raw\n\n", Error::parse_error,
       "line 4: sizes has 2 values but dimension is 3"},
      {"spacings count", header("uchar", "4 4", 2, "spacings: 1\nencoding: raw\n\n"), Error::parse_error,
       "line 5: spacings has 1 values but dimension is 2"},
      {"bad magic", "NRRX0004\ntype: uchar\n", Error::parse_error, "line 1:"},
      // An editor's byte-order mark is named (quoted, it is invisible: "'NRRD0004' is not a magic").
      {"byte-order mark", "\xEF\xBB\xBFNRRD0004\ntype: uchar\n", Error::parse_error,
       "line 1: the file starts with a UTF-8 byte-order mark before 'NRRD0004'"},
      {"empty", "", Error::parse_error, "line 1:"},
      {"future version", "NRRD0009\ntype: uchar\n", Error::unsupported, "line 1:"},
      {"no type", "NRRD0004\ndimension: 1\nsizes: 4\nencoding: raw\n\n", Error::parse_error, "no 'type'"},
      {"no encoding", header("uchar", "4", 1, "\n"), Error::parse_error, "no 'encoding'"},
      {"no sizes", "NRRD0004\ntype: uchar\ndimension: 1\nencoding: raw\n\n", Error::parse_error, "no 'sizes'"},
      {"no dimension", "NRRD0004\ntype: uchar\nsizes: 4\nencoding: raw\n\n", Error::parse_error, "no 'dimension'"},
      {"unknown type", header("quaternion", "4", 1, ok_tail), Error::parse_error, "line 2: unknown type"},
      {"our short name is not NRRD", header("u8", "4", 1, ok_tail), Error::parse_error, "line 2: unknown type"},
      {"block type", header("block", "4", 1, ok_tail), Error::unsupported, "line 2:"},
      {"bad dimension", header("uchar", "4", 0, ok_tail), Error::parse_error, "line 3: dimension"},
      {"dimension 9", header("uchar", "1 1 1 1 1 1 1 1 1", 9, ok_tail), Error::unsupported, "line 3: dimension 9"},
      {"bad size", header("uchar", "4 x", 2, ok_tail), Error::parse_error, "line 4: size 'x'"},
      {"negative size", header("uchar", "-4", 1, ok_tail), Error::parse_error, "line 4:"},
      {"zero size", header("uchar", "0", 1, ok_tail), Error::parse_error, "line 4:"},
      {"size overflow", header("uchar", "99999999999999999999999", 1, ok_tail), Error::parse_error, "line 4:"},
      {"no colon", header("uchar", "4", 1, "this is not a field\n"), Error::parse_error, "line 5: expected 'field: value'"},
      {"unknown field", header("uchar", "4", 1, "colour: blue\n"), Error::parse_error, "line 5: unknown field 'colour'"},
      // A carriage return inside a key/value line: a malformed header here, not a usage error
      // when the encoder refuses the metadata later (exit 1).
      {"zero spacing", header("uchar", "4 4", 2, "spacings: 1 0\n" + ok_tail), Error::parse_error,
       "line 5: spacing '0' is zero or infinite"},
      {"infinite spacing", header("uchar", "4 4", 2, "spacings: inf 1\n" + ok_tail), Error::parse_error,
       "line 5: spacing 'inf' is zero or infinite"},
      {"CR in a value", header("uchar", "4", 1, "note:=a\rb\n" + ok_tail), Error::parse_error,
       "line 5: key/value 'note' holds a carriage return or NUL"},
      {"duplicate", header("uchar", "4", 1, "encoding: raw\nencoding: raw\n"), Error::parse_error, "line 6: duplicate"},
      // Colour and complex axes are channels, not a spatial axis (README: refused).
      {"RGB kind", header("uchar", "3 4 4", 3, "kinds: RGB-color domain domain\n" + ok_tail), Error::unsupported,
       "line 5: axis 0 has kind 'RGB-color'"},
      {"complex kind", header("float", "2 4", 2, "kinds: complex domain\n" + ok_tail), Error::unsupported,
       "axis 0 has kind 'complex'"},
      {"rgba kind last", header("uchar", "4 4 4", 3, "kinds: domain domain rgba-color\n" + ok_tail), Error::unsupported,
       "axis 2 has kind 'rgba-color'"},
      {"ascii", header("uchar", "4", 1, "encoding: ascii\n\n1 2 3 4\n"), Error::unsupported, "line 5: encoding 'ascii'"},
      {"text", header("uchar", "4", 1, "encoding: text\n\n"), Error::unsupported, "encoding 'text'"},
      {"txt", header("uchar", "4", 1, "encoding: txt\n\n"), Error::unsupported, "encoding 'txt'"},
      {"hex", header("uchar", "4", 1, "encoding: hex\n\n"), Error::unsupported, "encoding 'hex'"},
      {"bz2", header("uchar", "4", 1, "encoding: bz2\n\n"), Error::unsupported, "encoding 'bz2'"},
      {"bzip2", header("uchar", "4", 1, "encoding: bzip2\n\n"), Error::unsupported, "encoding 'bzip2'"},
      {"unknown encoding", header("uchar", "4", 1, "encoding: lz4\n\n"), Error::parse_error, "line 5: unknown encoding"},
      {"bad endian", header("short", "4", 1, "endian: middle\nencoding: raw\n\n"), Error::parse_error, "line 5: endian"},
      {"missing endian", header("short", "4", 1, "encoding: raw\n\n"), Error::parse_error, "line 2:"},
      {"bad byte skip", header("uchar", "4", 1, "encoding: raw\nbyte skip: -2\n\n"), Error::parse_error, "line 6: byte skip"},
      {"bad line skip", header("uchar", "4", 1, "encoding: raw\nline skip: two\n\n"), Error::parse_error, "line 6: line skip"},
      {"byte skip -1 gzip", header("uchar", "4", 1, "encoding: gzip\nbyte skip: -1\n\n"), Error::unsupported, "byte skip -1"},
      {"data file list", header("uchar", "4", 1, "encoding: raw\ndata file: LIST\na.raw\n"), Error::unsupported, "line 6:"},
      {"data file format", header("uchar", "4 4", 2, "encoding: raw\ndata file: s%03d.raw 1 4 1\n"), Error::unsupported, "line 6:"},
      {"huge declared size", header("uchar", "100000 100000 100000", 3, ok_tail), Error::limit_exceeded, ""},
      {"huge byte skip", header("uchar", "4", 1, "encoding: gzip\nbyte skip: 9000000000000000000\n\n"), Error::limit_exceeded, "byte skip"},
      {"data file is a device", header("uchar", "4", 1, "encoding: raw\ndata file: /dev/zero\n"), Error::io_open, "not a regular file"},
      {"missing data file", header("uchar", "4", 1, "encoding: raw\ndata file: nowhere.raw\n"), Error::io_open, "nowhere.raw"},
      {"unknown space", header("uchar", "4 4", 2, "space: upside-down\nencoding: raw\n\n"), Error::unsupported, "line 5: unknown space 'upside-down'"},
      {"space and space dimension", header("uchar", "4 4", 2, "space: RAS\nspace dimension: 3\nencoding: raw\n\n"), Error::parse_error, "line 6: 'space' and 'space dimension'"},
      {"space without directions", header("uchar", "4 4", 2, "space: RAS\nencoding: raw\n\n"), Error::parse_error, "line 5: a space is given without"},
      {"directions count", header("uchar", "4 4", 2, "space: RAS\nspace directions: (1,0,0)\nencoding: raw\n\n"), Error::parse_error, "line 6: space directions has 1 entries but dimension is 2"},
      {"direction length", header("uchar", "4 4", 2, "space: RAS\nspace directions: (1,0,0) (0,1)\nencoding: raw\n\n"), Error::parse_error, "line 6: direction of axis 1 has 2 values"},
      {"zero direction", header("uchar", "4 4", 2, "space: RAS\nspace directions: (1,0,0) (0,0,0)\nencoding: raw\n\n"), Error::parse_error, "line 6: direction of axis 1 is zero"},
      {"nan direction", header("uchar", "4 4", 2, "space: RAS\nspace directions: (1,0,0) (0,nan,0)\nencoding: raw\n\n"), Error::parse_error, "line 6: space directions: 'nan' is not finite"},
      {"bad number", header("uchar", "4 4", 2, "space: RAS\nspace directions: (1,0,0) (0,1,x)\nencoding: raw\n\n"), Error::parse_error, "line 6: space directions: 'x' is not a number"},
      {"unclosed vector", header("uchar", "4 4", 2, "space: RAS\nspace directions: (1,0,0) (0,1,0\nencoding: raw\n\n"), Error::parse_error, "line 6: space directions: a vector has no ')'"},
      {"all none", header("uchar", "4 4", 2, "space: RAS\nspace directions: none none\nencoding: raw\n\n"), Error::parse_error, "line 6: space directions are all 'none'"},
      {"spacing and direction", header("uchar", "4 4", 2, "space: RAS\nspace directions: (1,0,0) (0,1,0)\nspacings: 1 nan\nencoding: raw\n\n"), Error::parse_error, "line 7: axis 0 has both a spacing and a space direction"},
      {"origin length", header("uchar", "4 4", 2, "space: RAS\nspace directions: (1,0,0) (0,1,0)\nspace origin: (1,2)\nencoding: raw\n\n"), Error::parse_error, "line 7: space origin has 2 values"},
      {"two origins", header("uchar", "4 4", 2, "space: RAS\nspace directions: (1,0,0) (0,1,0)\nspace origin: (1,2,3) (4,5,6)\nencoding: raw\n\n"), Error::parse_error, "line 7: space origin has 2 vectors"},
      {"origin alone", header("uchar", "4 4", 2, "space origin: (1,2,3)\nencoding: raw\n\n"), Error::parse_error, "line 5: space origin without"},
      {"measurement frame count", header("uchar", "4 4", 2, "space: RAS\nspace directions: (1,0,0) (0,1,0)\nmeasurement frame: (1,0,0) (0,1,0)\nencoding: raw\n\n"), Error::parse_error, "line 7: measurement frame has 2 vectors"},
      {"measurement frame alone", header("uchar", "4 4", 2, "measurement frame: (1,0) (0,1)\nencoding: raw\n\n"), Error::parse_error, "line 5: measurement frame without"},
      {"none in origin", header("uchar", "4 4", 2, "space: RAS\nspace directions: (1,0,0) (0,1,0)\nspace origin: none\nencoding: raw\n\n"), Error::parse_error, "line 7: space origin: expected '('"},
  };
  const std::string dir = mdt_test::temp_dir();
  for (const auto& c : cases) {
    const std::string path = dir + "/bad.nrrd";
    write_text(path, c.text);
    auto r = mdt::read_nrrd(path);
    ASSERT_FALSE(r.is_ok()) << c.name;
    EXPECT_EQ(r.code(), c.code) << c.name << ": " << r.status().to_string();
    EXPECT_NE(r.status().message().find(c.message_part), std::string::npos)
        << c.name << ": '" << r.status().message() << "' lacks '" << c.message_part << "'";
  }
}

// A comment line has no length limit (the format sets none); other lines stay bounded.
TEST(NrrdRead, CommentsOfAnyLengthAreSkipped) {
  const auto dir = mdt_test::temp_dir();
  const std::string comment = "# " + std::string(200000, 'c') + "\n";
  std::string text = "NRRD0004\n" + comment + "type: uchar\ndimension: 1\nsizes: 3\n" + comment + "encoding: raw\n\n";
  text += std::string("\x01\x02\x03", 3);
  write_text(dir + "/c.nrrd", text);
  auto v = mdt::read_nrrd(dir + "/c.nrrd");
  ASSERT_TRUE(v.is_ok()) << v.status().to_string();
  EXPECT_EQ(bytes_of(*v), (std::vector<uint8_t>{1, 2, 3}));
  write_text(dir + "/k.nrrd", "NRRD0004\ntype: uchar\ndimension: 1\nsizes: 3\nencoding: raw\ncontent: " +
                                  std::string(200000, 'k') + "\n\n\x01\x02\x03");
  EXPECT_EQ(mdt::read_nrrd(dir + "/k.nrrd").code(), Error::parse_error);
}

TEST(NrrdRead, ShortDataSaysExpectedAndFound) {
  const std::string dir = mdt_test::temp_dir();
  write_bytes(dir + "/s.raw", std::vector<uint8_t>(100, 1));
  write_text(dir + "/s.nhdr", header("ushort", "10 10", 2, "endian: little\nencoding: raw\ndata file: s.raw\n"));
  auto r = mdt::read_nrrd(dir + "/s.nhdr");
  EXPECT_EQ(r.code(), Error::short_data);
  EXPECT_NE(r.status().message().find("100"), std::string::npos) << r.status().message();
  EXPECT_NE(r.status().message().find("200"), std::string::npos) << r.status().message();

  // Attached raw with too few bytes after the blank line.
  write_text(dir + "/a.nrrd", header("uchar", "8", 1, "encoding: raw\n\nabc"));
  auto a = mdt::read_nrrd(dir + "/a.nrrd");
  EXPECT_EQ(a.code(), Error::short_data);
  EXPECT_NE(a.status().message().find("holds 3 data bytes but 8 are expected"), std::string::npos) << a.status().message();

  // Attached without any blank line: no data at all.
  write_text(dir + "/n.nrrd", header("uchar", "8", 1, "encoding: raw\n"));
  EXPECT_EQ(mdt::read_nrrd(dir + "/n.nrrd").code(), Error::short_data);

  // Line skip running past the end.
  write_text(dir + "/l.nrrd", header("uchar", "8", 1, "encoding: raw\nline skip: 5\n\nonly one line\n"));
  EXPECT_EQ(mdt::read_nrrd(dir + "/l.nrrd").code(), Error::short_data);

  // byte skip -1 with too small a file.
  write_text(dir + "/m.nrrd", header("uchar", "8", 1, "encoding: raw\nbyte skip: -1\n\n1234"));
  EXPECT_EQ(mdt::read_nrrd(dir + "/m.nrrd").code(), Error::short_data);

  // gzip that decompresses to too little, and a truncated gzip stream.
  write_bytes(dir + "/g.raw.gz", gzip(std::vector<uint8_t>(150, 2)));
  write_text(dir + "/g.nhdr", header("ushort", "10 10", 2, "endian: little\nencoding: gzip\ndata file: g.raw.gz\n"));
  auto g = mdt::read_nrrd(dir + "/g.nhdr");
  EXPECT_EQ(g.code(), Error::short_data);
  EXPECT_NE(g.status().message().find("decompresses to 150 data bytes but 200 are expected"), std::string::npos)
      << g.status().message();
  auto full = gzip(std::vector<uint8_t>(200, 3));
  full.resize(full.size() / 2);
  write_bytes(dir + "/g.raw.gz", full);
  EXPECT_EQ(mdt::read_nrrd(dir + "/g.nhdr").code(), Error::short_data);
}

TEST(NrrdRead, CorruptGzipIsCorruptData) {
  const std::string dir = mdt_test::temp_dir();
  std::vector<uint8_t> ramp(4000);
  for (std::size_t i = 0; i < ramp.size(); ++i) ramp[i] = static_cast<uint8_t>(i * 7);
  auto z = gzip(ramp);
  for (std::size_t i = 12; i < z.size() - 8; i += 3) z[i] ^= 0x5A;
  write_bytes(dir + "/z.raw.gz", z);
  write_text(dir + "/z.nhdr", header("uchar", "4000", 1, "encoding: gzip\ndata file: z.raw.gz\n"));
  auto r = mdt::read_nrrd(dir + "/z.nhdr");
  EXPECT_EQ(r.code(), Error::corrupt_data) << r.status().to_string();
  // Not gzip at all.
  write_bytes(dir + "/z.raw.gz", ramp);
  EXPECT_EQ(mdt::read_nrrd(dir + "/z.nhdr").code(), Error::corrupt_data);
}

TEST(NrrdRead, LimitsAreCheckedBeforeReading) {
  const std::string dir = mdt_test::temp_dir();
  Volume v = noise(SampleType::u8, {10, 10});
  ASSERT_TRUE(mdt::write_nrrd(v, dir + "/v.nhdr").is_ok());
  mdt::VolumeLimits lim;
  lim.max_samples = 99;
  EXPECT_EQ(mdt::read_nrrd(dir + "/v.nhdr", lim).code(), Error::limit_exceeded);
  lim.max_samples = 100;
  lim.max_extent = 9;
  EXPECT_EQ(mdt::read_volume(dir + "/v.nhdr", lim).code(), Error::limit_exceeded);
  lim.max_extent = 10;
  EXPECT_TRUE(mdt::read_volume(dir + "/v.nhdr", lim).is_ok());
}

TEST(NrrdWrite, RejectsEmptyVolumeAndSelfOverwrite) {
  const std::string dir = mdt_test::temp_dir();
  EXPECT_EQ(mdt::write_nrrd(Volume{}, dir + "/e.nhdr").code(), Error::invalid_argument);
  Volume v = noise(SampleType::u8, {4});
  EXPECT_EQ(mdt::write_nrrd(v, dir + "/x.raw").code(), Error::invalid_argument);
  EXPECT_FALSE(fs::exists(dir + "/x.raw"));
}

TEST(RawIo, RoundTripBothEndiansAndSizeChecks) {
  const std::string dir = mdt_test::temp_dir();
  for (auto t : kAllTypes) {
    Volume v = noise(t, {9, 4});
    std::vector<uint64_t> dims = {9, 4};
    for (auto e : {mdt::Endian::little, mdt::Endian::big}) {
      const std::string p = dir + "/r.raw";
      ASSERT_TRUE(mdt::write_raw(v, p, e).is_ok());
      const auto file = slurp(p);
      EXPECT_EQ(file, e == mdt::Endian::little ? bytes_of(v) : swapped(v));
      auto r = mdt::read_raw(p, t, dims, e);
      ASSERT_TRUE(r.is_ok()) << r.status().to_string();
      EXPECT_EQ(bytes_of(*r), bytes_of(v));
    }
  }
  write_bytes(dir + "/s.raw", std::vector<uint8_t>(35));
  std::vector<uint64_t> dims = {9, 4};
  // A size either side of the declared one is the same error: the caller's dims or type.
  EXPECT_EQ(mdt::read_raw(dir + "/s.raw", SampleType::u8, dims).code(), Error::invalid_argument);
  write_bytes(dir + "/s.raw", std::vector<uint8_t>(37));
  EXPECT_EQ(mdt::read_raw(dir + "/s.raw", SampleType::u8, dims).code(), Error::invalid_argument);
  EXPECT_EQ(mdt::read_raw(dir + "/none.raw", SampleType::u8, dims).code(), Error::io_open);
  mdt::VolumeLimits lim;
  lim.max_samples = 10;
  EXPECT_EQ(mdt::read_raw(dir + "/s.raw", SampleType::u8, dims, mdt::Endian::little, lim).code(), Error::limit_exceeded);
}

TEST(ReadVolume, DispatchesByExtension) {
  const std::string dir = mdt_test::temp_dir();
  Volume v = noise(SampleType::f32, {3, 3});
  ASSERT_TRUE(mdt::write_nrrd(v, dir + "/v.NRRD", {.gzip = false, .detached = false}).is_ok());
  EXPECT_TRUE(mdt::read_volume(dir + "/v.NRRD").is_ok());
  ASSERT_TRUE(mdt::write_raw(v, dir + "/v.raw").is_ok());
  EXPECT_EQ(mdt::read_volume(dir + "/v.raw").code(), Error::unsupported);
  EXPECT_EQ(mdt::read_volume(dir + "/missing.nhdr").code(), Error::io_open);
}

TEST(ReadFile, ErrorsAndLimit) {
  const std::string dir = mdt_test::temp_dir();
  EXPECT_EQ(mdt::read_file(dir + "/missing").code(), Error::io_open);
  EXPECT_EQ(mdt::read_file(dir).code(), Error::io_open);
  write_text(dir + "/f", "hello");
  auto r = mdt::read_file(dir + "/f");
  ASSERT_TRUE(r.is_ok());
  EXPECT_EQ(r.value(), (std::vector<uint8_t>{'h', 'e', 'l', 'l', 'o'}));
  EXPECT_EQ(mdt::read_file(dir + "/f", 4).code(), Error::limit_exceeded);
  EXPECT_TRUE(mdt::read_file(dir + "/f", 5).is_ok());
}

TEST(AtomicWrite, ReplacesAndLeavesNoTemporary) {
  const std::string dir = mdt_test::temp_dir();
  const std::string p = dir + "/out.bin";
  const std::vector<uint8_t> a = {1, 2, 3}, b(100000, 9);
  ASSERT_TRUE(mdt::write_file_atomic(p, a).is_ok());
  EXPECT_EQ(slurp(p), a);
  ASSERT_TRUE(mdt::write_file_atomic(p, b).is_ok());
  EXPECT_EQ(slurp(p), b);
  ASSERT_TRUE(mdt::write_file_atomic(p, {}).is_ok());
  EXPECT_TRUE(slurp(p).empty());
  EXPECT_TRUE(no_temp_files(dir));
}

// The writers of single-file formats (.nrrd, .nii, .mha) write the header and the samples as
// two parts rather than copying the volume into one buffer (a decode to .nrrd peaked at twice
// the volume). The file, and the gzip stream over parts, equal those of the concatenation,
// whatever the part boundaries, empty parts included.
TEST(AtomicWrite, PartsWriteAndGzipAsTheirConcatenation) {
  const std::string dir = mdt_test::temp_dir();
  std::vector<uint8_t> all(200003);
  uint32_t x = 12345;
  for (auto& b : all) b = static_cast<uint8_t>((x = x * 1103515245u + 12345u) >> 24 & 0x0f);
  auto gunzip = [](const std::vector<uint8_t>& z) {
    z_stream zs{};
    EXPECT_EQ(inflateInit2(&zs, 15 + 16), Z_OK);
    std::vector<uint8_t> out(1 << 20);
    zs.next_in = const_cast<Bytef*>(z.data());
    zs.avail_in = static_cast<uInt>(z.size());
    zs.next_out = out.data();
    zs.avail_out = static_cast<uInt>(out.size());
    EXPECT_EQ(inflate(&zs, Z_FINISH), Z_STREAM_END);
    EXPECT_EQ(zs.avail_in, 0u);
    out.resize(zs.total_out);
    inflateEnd(&zs);
    return out;
  };
  const std::span<const uint8_t> whole(all);
  for (std::size_t cut : {std::size_t{0}, std::size_t{1}, std::size_t{352}, std::size_t{65536}, all.size()}) {
    SCOPED_TRACE(cut);
    const std::span<const uint8_t> parts[4] = {whole.first(cut), {}, whole.subspan(cut), {}};
    ASSERT_TRUE(mdt::internal::write_file_atomic(dir + "/p.bin", parts).is_ok());
    EXPECT_EQ(slurp(dir + "/p.bin"), all);
    auto z = mdt::internal::gzip_bytes(parts);
    ASSERT_TRUE(z.is_ok());
    EXPECT_EQ(gunzip(z.value()), all);
  }
  const std::span<const uint8_t> none[2] = {};
  auto z = mdt::internal::gzip_bytes(none);
  ASSERT_TRUE(z.is_ok());
  EXPECT_TRUE(gunzip(z.value()).empty());
  EXPECT_TRUE(no_temp_files(dir));
}

// remove_temporary_files() (the tools' signal handlers call it) removes the temporary files of
// writes in progress and nothing else: Ctrl-C during a write left a 16 MiB hidden temporary
// beside the output. A child process ended by SIGTERM in the middle of a two-file write, with
// the tools' handler (remove_temporary_files_on_signals), leaves neither temporary nor output.

TEST(AtomicWrite, TemporariesOfWritesInProgressCanBeRemoved) {
  const std::string dir = mdt_test::temp_dir();
  const std::vector<uint8_t> a(1000, 7);
  auto t1 = mdt::internal::write_temp_file(dir + "/one.bin", a);
  auto t2 = mdt::internal::write_temp_file(dir + "/two.bin", a);
  ASSERT_TRUE(t1.is_ok() && t2.is_ok());
  ASSERT_TRUE(mdt::internal::commit_temp_file(t1.value(), dir + "/one.bin").is_ok());
  EXPECT_FALSE(no_temp_files(dir));
  mdt::remove_temporary_files();
  EXPECT_TRUE(no_temp_files(dir));
  EXPECT_EQ(slurp(dir + "/one.bin"), a);  // a committed output stays
  EXPECT_FALSE(std::filesystem::exists(dir + "/two.bin"));
  // Slots are reused: many writes later it still tracks them.
  for (int i = 0; i < 200; ++i) ASSERT_TRUE(mdt::write_file_atomic(dir + "/one.bin", a).is_ok());
  auto t3 = mdt::internal::write_temp_file(dir + "/three.bin", a);
  ASSERT_TRUE(t3.is_ok());
  mdt::remove_temporary_files();
  EXPECT_TRUE(no_temp_files(dir));
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    mdt::remove_temporary_files_on_signals();
    auto d = mdt::internal::write_temp_file(dir + "/v.raw", a);
    auto h = mdt::internal::write_temp_file(dir + "/v.nhdr", a);
    if (!d || !h) ::_exit(3);
    std::raise(SIGTERM);
    ::_exit(4);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFSIGNALED(status)) << status;
  EXPECT_EQ(WTERMSIG(status), SIGTERM);
  EXPECT_TRUE(no_temp_files(dir));
  EXPECT_FALSE(std::filesystem::exists(dir + "/v.raw"));
  EXPECT_FALSE(std::filesystem::exists(dir + "/v.nhdr"));
}

// A data file and its header are committed as a pair (commit_temp_pair: the two renames with
// the ending signals held, so Ctrl-C cannot leave the new data beside the old header); when the
// data file cannot be renamed, the header keeps its old content and no temporary is left.
TEST(AtomicWrite, PairCommitKeepsTheOldHeaderWhenTheDataFails) {
  const std::string dir = mdt_test::temp_dir();
  const std::vector<uint8_t> oldh = {'o', 'l', 'd'}, d(5000, 1), h = {'n', 'e', 'w'};
  ASSERT_TRUE(mdt::write_file_atomic(dir + "/v.nhdr", oldh).is_ok());
  auto td = mdt::internal::write_temp_file(dir + "/v.raw", d);
  auto th = mdt::internal::write_temp_file(dir + "/v.nhdr", h);
  ASSERT_TRUE(td.is_ok() && th.is_ok());
  ASSERT_TRUE(mdt::internal::commit_temp_pair(td.value(), dir + "/v.raw", th.value(), dir + "/v.nhdr").is_ok());
  EXPECT_EQ(slurp(dir + "/v.raw"), d);
  EXPECT_EQ(slurp(dir + "/v.nhdr"), h);
  // A directory (not empty) where the data file goes, made after the temporaries were written.
  td = mdt::internal::write_temp_file(dir + "/w.raw", d);
  th = mdt::internal::write_temp_file(dir + "/v.nhdr", oldh);
  ASSERT_TRUE(td.is_ok() && th.is_ok());
  fs::create_directories(dir + "/w.raw/x");
  const mdt::Status st = mdt::internal::commit_temp_pair(td.value(), dir + "/w.raw", th.value(), dir + "/v.nhdr");
  EXPECT_EQ(st.code(), Error::io_write) << st.to_string();
  EXPECT_EQ(slurp(dir + "/v.nhdr"), h);  // untouched
  EXPECT_TRUE(no_temp_files(dir));
  // Nothing left tracked for a signal handler to remove: the outputs stay.
  mdt::remove_temporary_files();
  EXPECT_EQ(slurp(dir + "/v.raw"), d);
}

// A replaced file keeps its permission bits (a 0600 file became 0644 under umask 022) and its
// group where the writer may keep it (the current group, always); a new file follows the umask.
// Set-id bits are not carried over. The NRRD pair writer goes through the same path.
TEST(AtomicWrite, ReplacedFileKeepsItsMode) {
  const std::string dir = mdt_test::temp_dir();
  const std::string p = dir + "/out.bin";
  const mode_t old_mask = ::umask(022);
  const std::vector<uint8_t> a = {1, 2, 3};
  ASSERT_TRUE(mdt::write_file_atomic(p, a).is_ok());
  struct stat st{};
  ASSERT_EQ(::stat(p.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 07777, 0644u);
  for (const mode_t m : {mode_t{0600}, mode_t{0640}, mode_t{0444}, mode_t{04755}}) {
    ASSERT_EQ(::chmod(p.c_str(), m), 0);
    ASSERT_TRUE(mdt::write_file_atomic(p, a).is_ok());
    ASSERT_EQ(::stat(p.c_str(), &st), 0);
    EXPECT_EQ(st.st_mode & 07777, m & 0777) << std::oct << m;
    EXPECT_EQ(st.st_gid, ::getegid());
  }
  ASSERT_EQ(::chmod(p.c_str(), 0600), 0);
  const std::string hdr = dir + "/v.nhdr";
  auto v = mdt::Volume::create(mdt::SampleType::u8, std::vector<uint64_t>{4, 3, 2});
  ASSERT_TRUE(v.is_ok());
  ASSERT_TRUE(mdt::write_nrrd(*v, hdr, {}).is_ok());
  const std::string raw = dir + "/v.raw";
  ASSERT_EQ(::chmod(hdr.c_str(), 0600), 0);
  ASSERT_EQ(::chmod(raw.c_str(), 0600), 0);
  ASSERT_TRUE(mdt::write_nrrd(*v, hdr, {}).is_ok());
  ASSERT_EQ(::stat(hdr.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  ASSERT_EQ(::stat(raw.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  ::umask(old_mask);
  EXPECT_TRUE(no_temp_files(dir));
}

TEST(AtomicWrite, MissingDirectoryAndNonRegularTargets) {
  const std::string dir = mdt_test::temp_dir();
  const std::vector<uint8_t> a = {1, 2, 3};
  auto st = mdt::write_file_atomic(dir + "/no/such/dir/out.bin", a);
  EXPECT_EQ(st.code(), Error::io_write);
  EXPECT_NE(st.message().find(dir + "/no/such/dir/out.bin"), std::string::npos) << st.message();
  EXPECT_NE(st.message().find(std::strerror(ENOENT)), std::string::npos) << st.message();
  // A directory in the way: rename cannot replace it, and the temporary is removed.
  fs::create_directories(dir + "/adir");
  const mdt::Status ds = mdt::write_file_atomic(dir + "/adir", a);
  EXPECT_EQ(ds.code(), Error::io_write);
  EXPECT_NE(ds.message().find("adir: is a directory"), std::string::npos) << ds.message();
  EXPECT_TRUE(fs::is_directory(dir + "/adir"));
  EXPECT_TRUE(no_temp_files(dir));
  EXPECT_EQ(mdt::write_file_atomic("", a).code(), Error::invalid_argument);
  // A device is never replaced (as root, /dev would otherwise be writable).
  EXPECT_EQ(mdt::write_file_atomic("/dev/null", a).code(), Error::io_write);
  EXPECT_TRUE(fs::is_character_file("/dev/null"));
}

// An output that is a symbolic link replaces the file it points to and stays a link (through a
// chain of links, and a dangling one creates its target). The rename replaced the link itself,
// so a link to /proc/self/fd/1 (such as /dev/stdout) became a regular file holding the output
// while the data never reached the stream; a link to a pipe's fd is now refused.
TEST(AtomicWrite, SymbolicLinksKeepTheirPlaceAndTheirTarget) {
  const std::string dir = mdt_test::temp_dir();
  const std::vector<uint8_t> a = {1, 2, 3}, b = {4, 5};
  ASSERT_TRUE(mdt::write_file_atomic(dir + "/real.bin", a).is_ok());
  fs::create_directories(dir + "/sub");
  fs::create_symlink("../real.bin", dir + "/sub/link1");
  fs::create_symlink(dir + "/sub/link1", dir + "/link2");
  ASSERT_TRUE(mdt::write_file_atomic(dir + "/link2", b).is_ok());
  EXPECT_TRUE(fs::is_symlink(dir + "/link2"));
  EXPECT_TRUE(fs::is_symlink(dir + "/sub/link1"));
  EXPECT_EQ(slurp(dir + "/real.bin"), b);
  fs::create_symlink("made.bin", dir + "/dangling");
  ASSERT_TRUE(mdt::write_file_atomic(dir + "/dangling", a).is_ok());
  EXPECT_TRUE(fs::is_symlink(dir + "/dangling"));
  EXPECT_EQ(slurp(dir + "/made.bin"), a);
  EXPECT_TRUE(no_temp_files(dir));
  EXPECT_TRUE(no_temp_files(dir + "/sub"));
  int fds[2];
  ASSERT_EQ(::pipe(fds), 0);
  fs::create_symlink("/proc/self/fd/" + std::to_string(fds[1]), dir + "/to_pipe");
  const mdt::Status st = mdt::write_file_atomic(dir + "/to_pipe", a);
  EXPECT_EQ(st.code(), Error::io_write);
  EXPECT_NE(st.message().find("not a regular file"), std::string::npos) << st.message();
  EXPECT_TRUE(fs::is_symlink(dir + "/to_pipe"));
  ::close(fds[0]);
  ::close(fds[1]);
}

// Runs `body` in a child with a private mount namespace and a tmpfs at `mnt`; returns the
// child's exit code, or -1 if the mount could not be made (not root, no namespaces).
template <class F>
int in_private_tmpfs(const std::string& mnt, const char* options, unsigned long flags, F body) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    if (::unshare(CLONE_NEWNS) != 0) ::_exit(77);
    if (::mount("none", "/", nullptr, MS_REC | MS_PRIVATE, nullptr) != 0) ::_exit(77);
    if (::mount("tmpfs", mnt.c_str(), "tmpfs", flags, options) != 0) ::_exit(77);
    ::_exit(body());
  }
  int status = 0;
  if (pid < 0 || ::waitpid(pid, &status, 0) != pid || !WIFEXITED(status)) return -2;
  return WEXITSTATUS(status) == 77 ? -1 : WEXITSTATUS(status);
}

TEST(AtomicWrite, UnwritableDirectoryKeepsOldFile) {
  const std::string dir = mdt_test::temp_dir();
  const std::string ro = dir + "/ro";
  fs::create_directories(ro);
  const std::vector<uint8_t> old_bytes = {'o', 'l', 'd'}, fresh(64, 'n');
  if (::geteuid() != 0) {
    write_bytes(ro + "/f", old_bytes);
    ::chmod(ro.c_str(), 0555);
    auto st = mdt::write_file_atomic(ro + "/f", fresh);
    ::chmod(ro.c_str(), 0755);
    EXPECT_EQ(st.code(), Error::io_write) << st.to_string();
    EXPECT_NE(st.message().find(ro + "/f"), std::string::npos);
    EXPECT_EQ(slurp(ro + "/f"), old_bytes);
    EXPECT_TRUE(no_temp_files(ro));
    return;
  }
  // Root ignores permission bits: use a read-only tmpfs holding the old file instead. The
  // child first fills a writable tmpfs, then remounts it read-only.
  const int rc = in_private_tmpfs(ro, "size=1m", 0, [&]() -> int {
    { std::ofstream f(ro + "/f", std::ios::binary); f << "old"; }
    if (::mount("tmpfs", ro.c_str(), nullptr, MS_REMOUNT | MS_RDONLY, "size=1m") != 0) return 77;
    auto st = mdt::write_file_atomic(ro + "/f", fresh);
    if (st.code() != Error::io_write) return 10 + static_cast<int>(st.code());
    if (st.message().find(ro + "/f") == std::string::npos) return 2;
    if (slurp(ro + "/f") != old_bytes) return 3;
    if (!no_temp_files(ro)) return 4;
    return 0;
  });
  if (rc == -1) GTEST_SKIP() << "running as root and cannot mount a read-only tmpfs here";
  EXPECT_EQ(rc, 0) << "child check failed (10+n: got error code n)";
}

TEST(AtomicWrite, DiskFullIsNoSpaceAndKeepsOldFile) {
  const std::string dir = mdt_test::temp_dir();
  const std::string mnt = dir + "/tiny";
  fs::create_directories(mnt);
  const int rc = in_private_tmpfs(mnt, "size=64k", 0, [&]() -> int {
    { std::ofstream f(mnt + "/f", std::ios::binary); f << "old"; }
    const std::vector<uint8_t> big(1 << 20, 0x42);
    auto st = mdt::write_file_atomic(mnt + "/f", big);
    if (st.code() != Error::no_space) return 10 + static_cast<int>(st.code());
    if (slurp(mnt + "/f") != std::vector<uint8_t>{'o', 'l', 'd'}) return 3;
    if (!no_temp_files(mnt)) return 4;
    // write_nrrd surfaces the same code.
    Volume v = noise(SampleType::f64, {128, 128});
    if (mdt::write_nrrd(v, mnt + "/v.nhdr").code() != Error::no_space) return 5;
    if (!no_temp_files(mnt)) return 6;
    // So do the NIfTI and MetaImage writers (the .mhd pair writes its data file first).
    if (mdt::write_nifti(v, mnt + "/v.nii").code() != Error::no_space) return 7;
    if (mdt::write_metaimage(v, mnt + "/v.mhd").code() != Error::no_space) return 8;
    if (mdt::write_metaimage(v, mnt + "/v.mha").code() != Error::no_space) return 9;
    if (!no_temp_files(mnt) || fs::exists(mnt + "/v.raw") || fs::exists(mnt + "/v.nii")) return 6;
    return 0;
  });
  if (rc == -1) GTEST_SKIP() << "cannot mount a tiny tmpfs here (needs root or user namespaces); disk-full path untested";
  EXPECT_EQ(rc, 0) << "child check failed (10+n: got error code n)";
}

// A FIFO (or any file that is not regular) is refused at once, not waited on: named by a
// header as its data file, given as the header itself, given as a raw input, or opened as an
// .mdt file; read_file (transfer functions) reads a FIFO with no writer as empty, at once.
// Should a call wait, the test opens the FIFO's other end to release it, then fails.
TEST(RawIo, FifoInputsAreRefusedWithoutWaiting) {
  const std::string dir = mdt_test::temp_dir();
  std::string fifo = dir + "/pipe.raw";  // the FIFO refused_at_once releases
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0) << std::strerror(errno);
  { std::ofstream h(dir + "/v.nhdr"); h << "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 4 4\nencoding: raw\ndata file: pipe.raw\n"; }
  auto refused_at_once = [&](auto&& call) {
    auto fut = std::async(std::launch::async, call);
    if (fut.wait_for(std::chrono::seconds(20)) != std::future_status::ready) {
      const int fd = ::open(fifo.c_str(), O_WRONLY | O_NONBLOCK);
      if (fd >= 0) ::close(fd);
      fut.wait();
      return Error::ok;  // waited: reported below as not io_open
    }
    return fut.get();
  };
  EXPECT_EQ(refused_at_once([&] { return mdt::read_nrrd(dir + "/v.nhdr").code(); }), Error::io_open);
  const uint64_t dims[3] = {4, 4, 4};
  EXPECT_EQ(refused_at_once([&] { return mdt::read_raw(fifo, SampleType::u8, dims).code(); }), Error::io_open);
  EXPECT_EQ(refused_at_once([&] { return mdt::Reader::open(fifo).status().code(); }), Error::io_open);
  const std::string fifo_header = dir + "/pipe.nhdr";
  ASSERT_EQ(::mkfifo(fifo_header.c_str(), 0600), 0) << std::strerror(errno);
  fifo = fifo_header;
  EXPECT_EQ(refused_at_once([&] { return mdt::read_nrrd(fifo_header).code(); }), Error::io_open);
  EXPECT_EQ(refused_at_once([&] { return mdt::nrrd_data_file(fifo_header).status().code(); }), Error::io_open);
  EXPECT_EQ(refused_at_once([&] { return mdt::read_volume(fifo_header).code(); }), Error::io_open);
  EXPECT_EQ(refused_at_once([&] {
              auto r = mdt::read_file(fifo_header);
              return r.is_ok() && r->empty() ? Error::io_open : Error::ok;
            }),
            Error::io_open);
}

}  // namespace
