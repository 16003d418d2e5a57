// The committed conformance files (format-spec/conformance) and the annotated sample.
#include <gtest/gtest.h>

#include <array>
#include <fstream>
#include <set>
#include <sstream>

#include "conformance_files.hpp"
#include "test_support.hpp"

namespace {

std::string spec_dir() { return mdt_test::source_dir() + "/format-spec"; }

std::vector<std::pair<std::string, std::string>> manifest(const std::string& path) {
  std::ifstream f(path);
  EXPECT_TRUE(f) << path;
  std::vector<std::pair<std::string, std::string>> out;
  std::string line;
  while (std::getline(f, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream is(line);
    std::string a, b;
    is >> a >> b;
    out.emplace_back(a, b);
  }
  return out;
}

// The MANIFEST's hash is the published FNV-1a 64 (an outside decoder computes it from the
// header line's constants): its test vectors "" and "a". Its offset basis once lacked a digit.
TEST(Conformance, ManifestHashIsPublishedFnv1a64) {
  EXPECT_EQ(mdt_conf::fnv1a64(nullptr, 0), 0xcbf29ce484222325ull);
  const uint8_t a = 'a';
  EXPECT_EQ(mdt_conf::fnv1a64(&a, 1), 0xaf63dc4c8601ec8cull);
  const std::vector<uint8_t> constant(4096, 42);  // mean-u8-constant.mdt decodes to these
  EXPECT_EQ(mdt_conf::fnv1a64(constant.data(), constant.size()), 0x7120dc316175a325ull);
}

TEST(Conformance, ValidFilesDecodeToRecordedHashes) {
  const auto m = manifest(spec_dir() + "/conformance/valid/MANIFEST");
  ASSERT_EQ(m.size(), mdt_conf::valid_cases().size());
  for (const auto& [file, hash] : m) {
    const std::string path = spec_dir() + "/conformance/valid/" + file;
    EXPECT_TRUE(mdt::check_file(path).is_ok()) << file;
    auto r = mdt::Reader::open(path);
    ASSERT_TRUE(r.is_ok()) << file << ": " << r.status().to_string();
    auto v = r->decode();
    ASSERT_TRUE(v.is_ok()) << file << ": " << v.status().to_string();
    char buf[20];
    std::snprintf(buf, sizeof buf, "%016llx",
                  static_cast<unsigned long long>(mdt_conf::fnv1a64(v->data(), v->byte_size())));
    EXPECT_EQ(hash, buf) << file;
  }
}

TEST(Conformance, LosslessValidFilesEqualTheirSource) {
  for (const auto& c : mdt_conf::valid_cases()) {
    if (c.options.error != 0) continue;
    mdt::SynthOptions o;
    o.dims = c.dims;
    o.type = c.type;
    o.seed = 7;
    o.value = 42;
    auto src = mdt::synthesize(c.kind, o);
    ASSERT_TRUE(src.is_ok());
    mdt_conf::apply_frame(c, *src);  // and its decimals
    auto r = mdt::Reader::open(spec_dir() + "/conformance/valid/" + c.name + ".mdt");
    ASSERT_TRUE(r.is_ok());
    auto v = r->decode();
    ASSERT_TRUE(v.is_ok());
    ASSERT_EQ(v->byte_size(), src->byte_size());
    EXPECT_EQ(0, std::memcmp(v->data(), src->data(), v->byte_size())) << c.name;
  }
}

TEST(Conformance, ValidFilesCarryTheirSpaceFrameMetadataAndAxes) {
  int framed = 0;
  for (const auto& c : mdt_conf::valid_cases()) {
    auto r = mdt::Reader::open(spec_dir() + "/conformance/valid/" + c.name + ".mdt");
    ASSERT_TRUE(r.is_ok()) << c.name;
    EXPECT_EQ(r->info().frame, c.frame) << c.name;
    EXPECT_EQ(r->info().metadata, c.metadata) << c.name;
    EXPECT_EQ(r->info().axes, c.axes) << c.name;
    if (!c.frame) continue;
    ++framed;
    mdt::Volume src = mdt::Volume::create(c.type, c.dims).value();
    mdt_conf::apply_frame(c, src);
    EXPECT_EQ(r->info().spacing, src.spacing()) << c.name;
  }
  EXPECT_GT(framed, 0);
}

TEST(Conformance, InvalidFilesFailWithTheNamedError) {
  const auto m = manifest(spec_dir() + "/conformance/invalid/MANIFEST");
  ASSERT_EQ(m.size(), mdt_conf::invalid_cases().size());
  for (const auto& [file, err] : m) {
    const std::string path = spec_dir() + "/conformance/invalid/" + file;
    const mdt::Status s = mdt::check_file(path);
    ASSERT_FALSE(s.is_ok()) << file;
    EXPECT_EQ(err, mdt::error_name(s.code())) << file << ": " << s.to_string();
    EXPECT_EQ(s.to_string().find('\n'), std::string::npos) << "message must be one line";
  }
}

TEST(Conformance, AnnotatedSampleMatchesFile) {
  std::ifstream bf(spec_dir() + "/sample-4x4-mean.mdt", std::ios::binary);
  ASSERT_TRUE(bf);
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(bf)), {});
  std::ifstream md(spec_dir() + "/sample-4x4-mean.md");
  ASSERT_TRUE(md);
  std::string line;
  std::vector<bool> covered(bytes.size(), false);
  int rows = 0;
  while (std::getline(md, line)) {
    // "    OFFSET: aa bb cc"
    if (line.size() < 12 || line.compare(0, 4, "    ") != 0 || line[10] != ':') continue;
    const std::size_t off = std::stoul(line.substr(4, 6), nullptr, 16);
    std::istringstream is(line.substr(11));
    std::string byte;
    std::size_t i = off;
    while (is >> byte) {
      ASSERT_LT(i, bytes.size()) << line;
      EXPECT_EQ(std::stoul(byte, nullptr, 16), bytes[i]) << "byte " << i << " in: " << line;
      covered[i++] = true;
    }
    rows++;
  }
  EXPECT_GT(rows, 20);
  // Every byte of the header, tables and page is annotated except zero-filled reserved runs.
  std::size_t uncovered = 0;
  for (std::size_t i = 0; i < bytes.size(); ++i) uncovered += !covered[i] && bytes[i] != 0;
  EXPECT_EQ(uncovered, 0u);
  // And the file decodes to the pixels the annotation states.
  auto r = mdt::Reader::open_memory(bytes);
  ASSERT_TRUE(r.is_ok());
  auto v = r->decode();
  ASSERT_TRUE(v.is_ok());
  const uint8_t px[16] = {7, 7, 7, 7, 7, 7, 7, 7, 1, 2, 9, 9, 3, 4, 9, 9};
  EXPECT_EQ(0, std::memcmp(v->data(), px, 16));
}

}  // namespace

// Every sample codec of format-spec §7.3 is exercised by at least one valid file.
// The predictive payloads (predictive-codec.md §3, §4): modes 1, 2 and 3, the multi-axis order
// in modes 1 and 3 (payload versions 4 and 3), and pages of ranks 1 to 4. Mode 0 is left out:
// the encoder writes a page with nothing to code as raw samples of length 0.
TEST(Conformance, ValidFilesCoverEveryPredictivePayloadKind) {
  std::set<std::string> seen;
  for (const auto& c : mdt_conf::valid_cases()) {
    auto r = mdt::Reader::open(spec_dir() + "/conformance/valid/" + c.name + ".mdt");
    ASSERT_TRUE(r.is_ok()) << c.name;
    for (const auto& p : r->page_stats()) {
      if (p.codec != mdt::SampleCodec::predictive) continue;
      seen.insert("mode " + std::to_string(p.predictive_mode) + (p.predictive_multi_axis ? " multi" : ""));
      seen.insert("rank " + std::to_string(c.dims.size()));
    }
  }
  for (const char* want : {"mode 1", "mode 1 multi", "mode 2", "mode 3", "mode 3 multi", "rank 1", "rank 2", "rank 3", "rank 4"})
    EXPECT_TRUE(seen.count(want)) << "no valid file has a predictive page of " << want;
}

// The scaled codec's integers (spec §7.6) through the predictive, context, raw, zstd and LZMA2
// codecs, with -0 (Signed_Zero) in f32 and f64, in every inner integer type but i8 (signed integers that fit 8 bits are rarer than
// the u8 the encoder picks for them when none is negative).
TEST(Conformance, ValidScaledFilesCoverTheirIntegerCodecsAndTypes) {
  std::set<mdt::SampleCodec> codecs;
  std::set<mdt::SampleType> types;
  std::set<bool> signed_types;
  std::set<mdt::SampleType> negative_zero_files;  // float types of files with a Signed_Zero page
  for (const auto& c : mdt_conf::valid_cases()) {
    auto r = mdt::Reader::open(spec_dir() + "/conformance/valid/" + c.name + ".mdt");
    ASSERT_TRUE(r.is_ok()) << c.name;
    for (const auto& p : r->page_stats()) {
      if (p.codec != mdt::SampleCodec::scaled) continue;
      codecs.insert(p.scaled_codec);
      types.insert(p.scaled_type);
      signed_types.insert(p.scaled_type == mdt::SampleType::i8 || p.scaled_type == mdt::SampleType::i16 ||
                          p.scaled_type == mdt::SampleType::i32);
      EXPECT_GT(p.scaled_scale, 0) << c.name;
      EXPECT_GE(p.scaled_divisor, 1) << c.name;
      if (p.scaled_signed_zero) negative_zero_files.insert(c.type);
    }
  }
  // Signed_Zero pages (-0), in f32 and f64 files.
  EXPECT_TRUE(negative_zero_files.count(mdt::SampleType::f32));
  EXPECT_TRUE(negative_zero_files.count(mdt::SampleType::f64));
  for (mdt::SampleCodec c : {mdt::SampleCodec::predictive, mdt::SampleCodec::context, mdt::SampleCodec::raw,
                             mdt::SampleCodec::zstd, mdt::SampleCodec::lzma})
    EXPECT_TRUE(codecs.count(c)) << mdt::sample_codec_name(c);
  for (mdt::SampleType t : {mdt::SampleType::u8, mdt::SampleType::u16, mdt::SampleType::i16, mdt::SampleType::u32,
                            mdt::SampleType::i32})
    EXPECT_TRUE(types.count(t)) << "no scaled page has inner integers of type " << mdt::sample_type_name(t);
  EXPECT_EQ(signed_types.size(), 2u);
}

TEST(Conformance, ValidFilesCoverEverySampleCodec) {
  std::array<int, std::tuple_size_v<decltype(mdt::EncodeReport::pages_by_codec)>> seen{};  // one per SampleCodec
  for (const auto& c : mdt_conf::valid_cases()) {
    auto r = mdt::Reader::open(spec_dir() + "/conformance/valid/" + c.name + ".mdt");
    ASSERT_TRUE(r.is_ok()) << c.name;
    for (const auto& p : r->page_stats()) seen.at(static_cast<std::size_t>(p.codec))++;
  }
  for (std::size_t c = 0; c < seen.size(); ++c)
    EXPECT_GT(seen[c], 0) << "no valid file uses sample codec " << mdt::sample_codec_name(static_cast<mdt::SampleCodec>(c));
}
