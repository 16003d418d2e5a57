// Deterministic corruption sweeps: every single-byte change (xor 0x01, xor 0x80, set 0, set 255)
// and every truncation of a small valid file of each model. Either check() reports the damage
// or the decoded volume is identical to the intact file's — never a crash, a hang, or
// different data reported as fine.
#include <gtest/gtest.h>
#include <zlib.h>

#include <array>
#include <cstring>

#include "mdt/mdt.hpp"
#include "test_support.hpp"

namespace {

struct Small {
  const char* name;
  mdt::Model model;
  mdt::SampleType type;
  double error;
  mdt::CodecChoice codec;
  uint16_t format_version = mdt::kFormatVersion;  // 2: compact index; 1: the 32-byte entries
};

std::vector<uint8_t> make_file(const Small& s, std::vector<uint8_t>& decoded) {
  mdt::SynthOptions so;
  so.dims = {7, 6, 5};
  so.type = s.type;
  so.seed = 11;
  auto v = mdt::synthesize(mdt::SynthKind::blobs, so).value();
  mdt::EncodeOptions o;
  o.model = s.model;
  o.error = s.error;
  o.codec = s.codec;
  o.format_version = s.format_version;
  o.record_height = 1;
  o.page_height = 2;
  o.try_unpruned_pages = false;  // keep the leaves: the sweeps should hit leaf bits and models
  mdt::ImportanceFunction imp = mdt::ImportanceFunction::from_points({{0, 0.5}, {1e9, 1}}).value();
  o.importance = imp;  // exercises the optional IMPORTANCE section
  auto e = mdt::encode(v, o);
  EXPECT_TRUE(e.is_ok()) << e.status().to_string();
  auto r = mdt::Reader::open_memory(e->bytes);
  EXPECT_TRUE(r.is_ok());
  auto d = r->decode();
  EXPECT_TRUE(d.is_ok());
  decoded.assign(d->data(), d->data() + d->byte_size());
  return e->bytes;
}

// true if the damage was reported; false if the decode is identical. Fails the test otherwise.
void expect_reported_or_identical(const std::vector<uint8_t>& bad, const std::vector<uint8_t>& good_decoded,
                                  const std::string& what) {
  const mdt::Status st = mdt::check_memory(bad);
  auto r = mdt::Reader::open_memory(bad);
  if (!st.is_ok()) {
    EXPECT_EQ(st.to_string().find('\n'), std::string::npos);
    return;
  }
  ASSERT_TRUE(r.is_ok()) << what << ": check passed but open failed";
  auto d = r->decode();
  ASSERT_TRUE(d.is_ok()) << what << ": check passed but decode failed";
  ASSERT_EQ(d->byte_size(), good_decoded.size()) << what;
  ASSERT_EQ(0, std::memcmp(d->data(), good_decoded.data(), good_decoded.size()))
      << what << ": different data reported as fine";
}

class Corruption : public ::testing::TestWithParam<Small> {};

TEST_P(Corruption, EverySingleByteChange) {
  std::vector<uint8_t> decoded;
  const auto good = make_file(GetParam(), decoded);
  ASSERT_GT(good.size(), 300u);
  int reported = 0;
  for (std::size_t i = 0; i < good.size(); ++i) {
    for (int kind = 0; kind < 4; ++kind) {
      auto bad = good;
      const uint8_t before = bad[i];
      bad[i] = kind == 0 ? static_cast<uint8_t>(before ^ 0x01) : kind == 1 ? static_cast<uint8_t>(before ^ 0x80)
             : kind == 2 ? uint8_t{0} : uint8_t{255};
      if (bad[i] == before) continue;
      expect_reported_or_identical(bad, decoded, "byte " + std::to_string(i) + " kind " + std::to_string(kind));
      reported += !mdt::check_memory(bad).is_ok();
      if (HasFatalFailure()) return;
    }
  }
  EXPECT_GT(reported, 0);
}

TEST_P(Corruption, EveryTruncation) {
  std::vector<uint8_t> decoded;
  const auto good = make_file(GetParam(), decoded);
  for (std::size_t n = 0; n < good.size(); ++n) {
    std::vector<uint8_t> bad(good.begin(), good.begin() + static_cast<std::ptrdiff_t>(n));
    const mdt::Status st = mdt::check_memory(bad);
    EXPECT_FALSE(st.is_ok()) << "truncation to " << n << " bytes passed check";
  }
}

// Bytes appended to a file lie in no section and under no checksum: check reports them (the
// count and the file size, one line), while a reader ignores them and decodes the same volume.
TEST_P(Corruption, AppendedBytesFailCheckButDecode) {
  std::vector<uint8_t> decoded;
  const auto good = make_file(GetParam(), decoded);
  ASSERT_TRUE(mdt::check_memory(good).is_ok());
  EXPECT_EQ(mdt::Reader::open_memory(good)->info().uncovered_bytes, 0u);
  for (std::size_t extra : {1, 7, 300}) {
    std::vector<uint8_t> bad = good;
    bad.resize(good.size() + extra, 0x5A);
    const mdt::Status st = mdt::check_memory(bad);
    EXPECT_EQ(st.code(), mdt::Error::corrupt_data);
    EXPECT_NE(st.message().find(std::to_string(extra) + " of the file's " + std::to_string(bad.size()) + " bytes"),
              std::string::npos) << st.message();
    auto r = mdt::Reader::open_memory(bad);
    ASSERT_TRUE(r.is_ok()) << r.status().to_string();
    EXPECT_EQ(r->info().uncovered_bytes, extra);
    auto d = r->decode();
    ASSERT_TRUE(d.is_ok());
    EXPECT_EQ(std::vector<uint8_t>(d->data(), d->data() + d->byte_size()), decoded);
  }
}

INSTANTIATE_TEST_SUITE_P(
    Models, Corruption,
    ::testing::Values(Small{"mean_plain", mdt::Model::voxel_mean, mdt::SampleType::u8, 0, mdt::CodecChoice::plain},
                      Small{"mean_pred", mdt::Model::voxel_mean, mdt::SampleType::i16, 0.05, mdt::CodecChoice::predictive},
                      Small{"vlin", mdt::Model::voxel_linear, mdt::SampleType::f32, 0.05, mdt::CodecChoice::auto_select},
                      Small{"cell", mdt::Model::cell_linear, mdt::SampleType::u16, 0.02, mdt::CodecChoice::auto_select},
                      Small{"mean_plain_v1", mdt::Model::voxel_mean, mdt::SampleType::u8, 0, mdt::CodecChoice::plain, 1},
                      Small{"mean_pred_v1", mdt::Model::voxel_mean, mdt::SampleType::i16, 0.05, mdt::CodecChoice::predictive, 1}),
    [](const auto& info) { return std::string(info.param.name); });

}  // namespace

namespace {

// With checksums off, damage reaches the decoders themselves (the fuzzers' view). Every
// single-byte change of a file of each sample codec must then give an error or a decode:
// never a crash, a hang or a sample outside the type's range (ASan/UBSan builds check the rest).
TEST(CorruptionWithoutChecksums, EverySampleCodecSurvivesEveryByteChange) {
  mdt::SynthOptions so;
  so.dims = {16, 12, 10};
  so.type = mdt::SampleType::u8;
  const auto mandel = mdt::synthesize(mdt::SynthKind::mandelbrot, so).value();
  mdt::DecodeLimits lim;
  lim.verify_checksums = false;
  lim.max_samples = 1u << 16;  // a damaged extent must not make each decode allocate megabytes
  // The context codec needs few distinct values: a label map.
  so.seed = 4;
  const auto labels = mdt::synthesize(mdt::SynthKind::labels, so).value();
  // The rank codec needs floats of few distinct values: the Mandelbrot bytes as f32 (lossless);
  // the scaled codec takes them too, as whole numbers.
  auto float_labels = mdt::Volume::create(mdt::SampleType::f32, mandel.dims()).value();
  for (uint64_t i = 0; i < mandel.sample_count(); ++i) float_labels.as<float>()[i] = mandel.as<uint8_t>()[i];
  struct Variant {
    mdt::CodecChoice choice;
    int lzma;
    const mdt::Volume* v;
  };
  const Variant variants[] = {{mdt::CodecChoice::plain, 9, &mandel},        {mdt::CodecChoice::plain, -1, &mandel},
                              {mdt::CodecChoice::predictive, -1, &mandel}, {mdt::CodecChoice::context, -1, &labels},
                              {mdt::CodecChoice::plain, 9, &float_labels}, {mdt::CodecChoice::plain, -1, &float_labels},
                              // The automatic choice codes the whole numbers as integers (scaled).
                              {mdt::CodecChoice::auto_select, -1, &float_labels}};
  std::array<int, std::tuple_size_v<decltype(mdt::EncodeReport::pages_by_codec)>> codecs_seen{};
  for (const auto& [choice, lzma, vp] : variants) {
    const mdt::Volume& v = *vp;
    mdt::EncodeOptions o;
    o.codec = choice;
    o.lzma_preset = lzma;
    o.record_height = 2;
    o.page_height = 3;
    const auto good = mdt::encode(v, o).value().bytes;
    for (const auto& p : mdt::Reader::open_memory(good).value().page_stats())
      codecs_seen.at(static_cast<std::size_t>(p.codec))++;
    int decoded_ok = 0, failed = 0;
    for (std::size_t i = 0; i < good.size(); ++i) {
      auto bad = good;
      bad[i] = static_cast<uint8_t>(bad[i] ^ (i % 2 ? 0x10 : 0x01));
      auto r = mdt::Reader::open_memory(bad, lim);
      if (!r) { ++failed; continue; }
      auto d = r->decode();
      if (d) ++decoded_ok;
      else ++failed;
    }
    EXPECT_GT(failed, 0);
    EXPECT_GT(decoded_ok, 0);  // the checksums were skipped: some damage decodes (to other data)
  }
  EXPECT_GT(codecs_seen[static_cast<std::size_t>(mdt::SampleCodec::lzma)], 0);
  EXPECT_GT(codecs_seen[static_cast<std::size_t>(mdt::SampleCodec::predictive)], 0);
  EXPECT_GT(codecs_seen[static_cast<std::size_t>(mdt::SampleCodec::context)], 0);
  EXPECT_GT(codecs_seen[static_cast<std::size_t>(mdt::SampleCodec::rank)], 0);
  EXPECT_GT(codecs_seen[static_cast<std::size_t>(mdt::SampleCodec::scaled)], 0);
  EXPECT_GT(codecs_seen[static_cast<std::size_t>(mdt::SampleCodec::zstd)] +
                codecs_seen[static_cast<std::size_t>(mdt::SampleCodec::raw)], 0);
}

TEST(CorruptionWithoutChecksums, DefaultLimitsVerifyChecksums) {
  EXPECT_TRUE(mdt::DecodeLimits{}.verify_checksums);
}

}  // namespace

namespace {

// A forged record whose checksums were recomputed decodes without any error, but a lossless
// file must decode to exactly the Min and Max its header declares, and an L-infinity file to
// within its bound of them: check_memory reports the forgery (before, `check` said ok and 128
// samples of a file of Max 12 decoded to 128).
TEST(CorruptionForged, LeafOutsideTheHeaderRangeFailsCheck) {
  mdt::Volume v = mdt::Volume::create(mdt::SampleType::u8, std::vector<uint64_t>{32, 32, 32}).value();
  for (uint64_t z = 0; z < 6; ++z)
    for (uint64_t y = 0; y < 6; ++y)
      for (uint64_t x = 0; x < 6; ++x) v.as<uint8_t>()[x + 32 * (y + 32 * z)] = static_cast<uint8_t>(2 * (x + y + z));
  for (double err : {0.0, 0.01}) {
    SCOPED_TRACE(err);
    mdt::EncodeOptions o = err > 0 ? mdt::EncodeOptions::max_error(err) : mdt::EncodeOptions::lossless();
    o.format_version = 1;  // top records stored as they are
    o.page_height = 3;
    o.record_height = 2;
    o.try_unpruned_pages = false;
    auto good = mdt::encode(v, o).value().bytes;
    ASSERT_TRUE(mdt::check_memory(good).is_ok());
    // TOP_NODES is the first section: offset, size and CRC at 256 + 8, + 16, + 24.
    uint64_t off = 0, size = 0;
    std::memcpy(&off, good.data() + 256 + 8, 8);
    std::memcpy(&size, good.data() + 256 + 16, 8);
    const std::size_t rec = 12 + 1;  // u8 mean records
    std::size_t forged = 0;
    for (std::size_t at = off; at + rec <= off + size; at += rec)
      if ((good[at + 5] & 1) && good[at + 12] == 0) {  // a leaf of the zero background
        good[at + 12] = 128;
        forged++;
        break;
      }
    ASSERT_EQ(forged, 1u);
    const uint32_t crc = static_cast<uint32_t>(crc32(0, good.data() + off, static_cast<uInt>(size)));
    std::memcpy(good.data() + 256 + 24, &crc, 4);
    uint32_t sections = 0;
    std::memcpy(&sections, good.data() + 240, 4);
    const uint32_t tcrc = static_cast<uint32_t>(crc32(0, good.data() + 256, sections * 32));
    std::memcpy(good.data() + 256 + sections * 32, &tcrc, 4);
    auto r = mdt::Reader::open_memory(good);
    ASSERT_TRUE(r.is_ok()) << r.status().to_string();
    ASSERT_TRUE(r->decode().is_ok());  // no checksum or structure rule is broken
    const mdt::Status s = mdt::check_memory(good);
    EXPECT_EQ(s.code(), mdt::Error::corrupt_data) << s.to_string();
    EXPECT_NE(s.message().find("Max 30"), std::string::npos) << s.message();
  }
}

}  // namespace

// A volume over check's 64 MiB slab size is verified in slabs of whole page rows along its
// last axis: every page is still decoded (damage in any third of the file is reported) and
// the range check merges every slab (a lossless ramp's Min is in the first, its Max in the
// last). check used to decode the whole volume at once (533 MB for 512^3 f32).
TEST(CorruptionLarge, CheckVerifiesEveryPageInSlabs) {
  mdt::SynthOptions so;
  so.dims = {256, 256, 130};  // f64: 68 MB, over the slab size
  so.type = mdt::SampleType::f64;
  auto v = mdt::synthesize(mdt::SynthKind::ramp, so).value();
  mdt::EncodeOptions o = mdt::EncodeOptions::lossless();
  o.effort = mdt::Effort::fast;
  o.page_height = 5;  // 5 page rows along z (with the centred tree's offset), several per slab
  auto e = mdt::encode(v, o);
  ASSERT_TRUE(e.is_ok()) << e.status().to_string();
  const std::vector<uint8_t>& good = e->bytes;
  ASSERT_TRUE(mdt::check_memory(good).is_ok()) << mdt::check_memory(good).to_string();
  const auto pages = mdt::Reader::open_memory(good)->page_stats();
  ASSERT_GT(pages.size(), 8u);
  for (double at : {0.3, 0.5, 0.7, 0.9}) {
    std::vector<uint8_t> bad = good;
    const std::size_t i = static_cast<std::size_t>(at * static_cast<double>(bad.size()));
    bad[i] ^= 0x10;
    EXPECT_FALSE(mdt::check_memory(bad).is_ok()) << "byte " << i << " of " << bad.size();
  }
}
