// The conformance corpus: how each file in format-spec/conformance/ is made, shared by the
// generator (mdt_conformance_gen) and the test that checks the committed files.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <string>
#include <optional>
#include <vector>

#include "mdt/mdt.hpp"

namespace mdt_conf {

// FNV-1a 64 of the decoded sample bytes (little-endian, x fastest): the recorded hash.
inline uint64_t fnv1a64(const uint8_t* p, std::size_t n) {
  uint64_t h = 0xcbf29ce484222325ull;  // FNV-1a 64: offset basis, prime 0x100000001b3
  for (std::size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 1099511628211ull;
  }
  return h;
}

struct ValidCase {
  std::string name;
  mdt::SynthKind kind;
  std::vector<uint64_t> dims;
  mdt::SampleType type;
  mdt::EncodeOptions options;
  std::optional<mdt::SpaceFrame> frame;  // written as a SPACE_FRAME section (spec §6.3)
  std::vector<std::pair<std::string, std::string>> metadata;  // a METADATA section (spec §6.4)
  std::vector<mdt::AxisInfo> axes;                             // an AXES section (spec §6.5)
  int decimals = -1;  // >= 0: every sample, less `shift`, rounded to this many decimals (text-like floats)
  double shift = 0;
};

// The volume of a valid case: its frame set, and each spatial axis' spacing its direction's length.
inline void apply_frame(const ValidCase& c, mdt::Volume& v) {
  if (c.decimals >= 0) {
    const double scale = std::pow(10.0, c.decimals);
    for (uint64_t i = 0; i < v.sample_count(); ++i) v.set(i, std::round((v.get(i) - c.shift) * scale) / scale);
  }
  v.set_metadata(c.metadata);
  v.set_axes(c.axes);
  if (!c.frame) return;
  v.set_frame(c.frame);
  std::vector<double> sp(v.spacing());
  for (std::size_t j = 0; j < c.frame->directions.size() && j < sp.size(); ++j)
    if (!c.frame->directions[j].empty()) sp[j] = mdt::direction_length(c.frame->directions[j]);
  if (!v.set_spacing(std::move(sp))) std::abort();  // the cases' frames have finite directions
}

inline std::vector<ValidCase> valid_cases() {
  using mdt::Model;
  using mdt::SampleType;
  std::vector<ValidCase> v;
  auto add = [&](std::string name, mdt::SynthKind kind, std::vector<uint64_t> dims, SampleType t,
                 Model m, double error, double q, mdt::CodecChoice codec, int H, int P) {
    mdt::EncodeOptions o;
    o.model = m;
    o.error = error;
    o.norm_q = q;
    o.codec = codec;
    o.record_height = H;
    o.page_height = P;
    o.lzma_preset = -1;  // the files from before codec 4 stay byte-identical
    o.try_unpruned_pages = false;  // and keep their leaves: they exercise the page structure
    v.push_back({std::move(name), kind, std::move(dims), t, o});
  };
  const double inf = std::numeric_limits<double>::infinity();
  using K = mdt::SynthKind;
  using C = mdt::CodecChoice;
  add("mean-u8-lossless-plain", K::blobs, {9, 7, 5}, SampleType::u8, Model::voxel_mean, 0, inf, C::plain, 1, 2);
  add("mean-u8-lossless-predictive", K::blobs, {9, 7, 5}, SampleType::u8, Model::voxel_mean, 0, inf, C::predictive, 2, 3);
  add("mean-i16-linf-0.1", K::marschner_lobb, {12, 12, 12}, SampleType::i16, Model::voxel_mean, 0.1, inf, C::auto_select, 2, 3);
  add("mean-f32-l2-0.05", K::blobs, {10, 11, 6}, SampleType::f32, Model::voxel_mean, 0.05, 2, C::auto_select, 1, 2);
  add("voxel-linear-f32-lossless", K::ramp, {8, 8, 8}, SampleType::f32, Model::voxel_linear, 0, inf, C::plain, 1, 3);
  add("voxel-linear-u8-linf-0.1", K::blobs, {13, 9, 7}, SampleType::u8, Model::voxel_linear, 0.1, inf, C::auto_select, 2, 3);
  add("cell-linear-u16-lossless", K::blobs, {9, 9, 9}, SampleType::u16, Model::cell_linear, 0, inf, C::plain, 1, 3);
  add("cell-linear-f64-linf-0.05", K::marschner_lobb, {9, 10, 11}, SampleType::f64, Model::cell_linear, 0.05, inf, C::predictive, 2, 3);
  add("mean-f32-4d-lossless", K::blobs4d, {6, 5, 4, 3}, SampleType::f32, Model::voxel_mean, 0, inf, C::auto_select, 1, 2);
  add("mean-u8-2d-linf-0.2", K::blobs, {16, 11}, SampleType::u8, Model::voxel_mean, 0.2, inf, C::auto_select, 1, 3);
  add("mean-i32-1d-lossless", K::noise, {37}, SampleType::i32, Model::voxel_mean, 0, inf, C::plain, 1, 4);
  add("mean-u8-constant", K::constant, {16, 16, 16}, SampleType::u8, Model::voxel_mean, 0, inf, C::auto_select, 3, 4);
  add("mean-u8-lossless-lzma", K::mandelbrot, {32, 32, 32}, SampleType::u8, Model::voxel_mean, 0, inf, C::plain, 2, 5);
  v.back().options.lzma_preset = 6;
  add("mean-i16-lossless-zlib", K::blobs, {11, 6, 5}, SampleType::i16, Model::voxel_mean, 0, inf, C::plain, 1, 3);
  v.back().options.prefer_zstd = false;
  // Predictive payload mode 3 (symbol streams, rANS-Nx16 sections): the fast effort codes a page
  // of at least 2^16 unknown samples that way.
  add("mean-u8-lossless-streams", K::marschner_lobb, {48, 48, 40}, SampleType::u8, Model::voxel_mean, 0, inf, C::predictive, 2, 6);
  v.back().options.effort = mdt::Effort::fast;
  add("mean-f32-linf-0.01-streams", K::marschner_lobb, {48, 44, 40}, SampleType::f32, Model::voxel_mean, 0.01, inf, C::predictive, 2, 6);
  v.back().options.effort = mdt::Effort::fast;
  // Sample_Codec 5 (context, spec §7.4): label maps, a 3-D one with pages that keep leaves and a
  // 4-D one (neighbours along the fourth axis).
  add("context-u8-labels-lossless", K::labels, {24, 20, 18}, SampleType::u8, Model::voxel_mean, 0, inf, C::context, 2, 4);
  add("context-i16-4d-labels-lossless", K::labels, {10, 9, 8, 6}, SampleType::i16, Model::voxel_mean, 0, inf, C::context, 1, 3);
  // Sample_Codec 6 (rank, spec §7.5): float label maps, lossless; LZMA2 inside (3-D f32) and
  // zstd inside (4-D f64, LZMA2 off).
  add("rank-f32-labels-lossless", K::labels, {24, 20, 18}, SampleType::f32, Model::voxel_mean, 0, inf, C::plain, 2, 4);
  v.back().options.lzma_preset = 6;
  add("rank-f64-4d-labels-lossless-zstd", K::labels, {10, 9, 8, 6}, SampleType::f64, Model::voxel_mean, 0, inf, C::plain, 1, 3);
  // Sample_Codec 7 (scaled, spec §7.6): whole numbers as f32 (a label map: integers through the
  // context codec), and f64 text of three decimals, negative ones too (integers through the
  // predictive codec, with a bound below the step); both in the automatic choice.
  add("scaled-f32-labels-lossless", K::labels, {24, 20, 18}, SampleType::f32, Model::voxel_mean, 0, inf, C::auto_select, 2, 4);
  add("scaled-f64-decimals-linf-0.001", K::marschner_lobb, {17, 15, 12}, SampleType::f64, Model::voxel_mean, 0.001, inf,
      C::auto_select, 2, 3);
  v.back().decimals = 3;
  v.back().shift = 0.25;
  // And hundredths with leaves inside the pages: known samples mapped to integers by a step
  // of 1/100 (hunt 14: no file had them).
  add("scaled-f32-decimals-leaves-lossless", K::blobs, {20, 16, 12}, SampleType::f32, Model::voxel_mean, 0, inf,
      C::auto_select, 1, 3);
  v.back().decimals = 2;
  v.back().shift = 0.3;
  // Noise in hundredths: integers that nothing predicts, stored by a plain inner codec (raw);
  // and in tenths, 11 values as f64: through zstd.
  add("scaled-f32-noise-decimals-lossless", K::noise, {12, 10, 9}, SampleType::f32, Model::voxel_mean, 0, inf,
      C::auto_select, 1, 3);
  v.back().decimals = 2;
  add("scaled-f64-noise-tenths-lossless", K::noise, {16, 12, 10}, SampleType::f64, Model::voxel_mean, 0, inf,
      C::auto_select, 1, 4);
  v.back().decimals = 1;
  // Tenths of [-0.5, 0.5) as f64: the small negatives round to -0 ("-0.0"), a page of
  // Signed_Zero (the leaves file above has a few -0 too, in f32).
  add("scaled-f64-noise-tenths-negative-zeros-lossless", K::noise, {16, 12, 10}, SampleType::f64, Model::voxel_mean, 0,
      inf, C::auto_select, 1, 4);
  v.back().decimals = 1;
  v.back().shift = 0.5;
  // Integers wider than 16 bits: five decimals of [0, 1] as f64 (u32 inner), and five decimals of
  // [-0.5, 0.5] as f32 (i32 inner); and tenths through LZMA2 inside (hunt 14's list).
  add("scaled-f64-decimals5-lossless", K::marschner_lobb, {14, 12, 10}, SampleType::f64, Model::voxel_mean, 0, inf,
      C::auto_select, 1, 3);
  v.back().decimals = 5;
  add("scaled-f32-signed-decimals5-lossless", K::marschner_lobb, {13, 11, 9}, SampleType::f32, Model::voxel_mean, 0, inf,
      C::auto_select, 1, 3);
  v.back().decimals = 5;
  v.back().shift = 0.5;
  add("scaled-f32-mandelbrot-tenths-lossless-lzma", K::mandelbrot, {32, 32, 32}, SampleType::f32, Model::voxel_mean, 0,
      inf, C::auto_select, 2, 5);
  v.back().options.lzma_preset = 6;
  v.back().decimals = 1;
  // The optional SPACE_FRAME, METADATA and AXES sections: a 4-D series whose time axis has no direction.
  add("mean-f32-4d-space-frame-metadata-axes", K::blobs4d, {6, 5, 4, 3}, SampleType::f32, Model::voxel_mean, 0, inf, C::auto_select, 1, 2);
  v.back().frame = mdt::SpaceFrame{"right-anterior-superior", 3, {-12.5, 30, 4.75}, {{-0.5, 0, 0}, {0, 0.5, 0}, {0, 0, 1.25}, {}},
                                   {{-1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
  v.back().metadata = {{"modality", "DWMRI"}, {"DWMRI_gradient_0001", "0.707 0.707 0"}};
  v.back().axes = {{"domain", "x", "mm", "cell"}, {"domain", "y", "mm", "cell"}, {"domain", "z", "mm", "cell"}, {"time", "", "s", ""}};
  // Header flag 2, the centred lattice (spec §3.1; the encoder's default, so most files above
  // have it): pads 7, 3, 1 (voxel) and 2, 4, 0 (cells); and a version 2 file of the paper's tree.
  add("mean-u8-centred-lossless", K::blobs, {18, 11, 7}, SampleType::u8, Model::voxel_mean, 0, inf, C::predictive, 1, 3);
  v.back().options.centred_tree = true;
  add("cell-linear-u8-centred-linf-0.1", K::blobs, {13, 10, 9}, SampleType::u8, Model::cell_linear, 0.1, inf, C::auto_select, 2, 3);
  v.back().options.centred_tree = true;
  add("mean-u8-lossless-origin-tree", K::blobs, {18, 11, 7}, SampleType::u8, Model::voxel_mean, 0, inf, C::predictive, 1, 3);
  v.back().options.centred_tree = false;
  // Header flag 4 (limited pruning, spec §5): detail kept in a region only, leaves elsewhere.
  add("mean-u8-region-limited-linf-0.01", K::blobs, {18, 11, 7}, SampleType::u8, Model::voxel_mean, 0.01, inf, C::auto_select, 1, 3);
  v.back().options.region = mdt::Region{{0, 0, 0}, {9, 6, 4}};
  // Features an outside decoder written from the spec found no file for (hunt 11): clusters of
  // 125 (Prune_Height 2), importance weighting (header flag 1 and the IMPORTANCE section),
  // records down to H = 3 inside pages of height 5 (the implicit nodes' one breadth-first walk
  // over several height-H records), a predictive page of rank 1, and lossless floats through
  // the predictive codec (Float_Image).
  add("cell-linear-u8-cluster125-linf-0.1", K::blobs, {19, 17, 15}, SampleType::u8, Model::cell_linear, 0.1, inf, C::auto_select, 2, 4);
  v.back().options.cluster = 125;
  add("mean-u8-importance-linf-0.2", K::blobs, {20, 18, 14}, SampleType::u8, Model::voxel_mean, 0.2, inf, C::auto_select, 1, 3);
  v.back().options.importance = mdt::ImportanceFunction::from_points({{0, 0.25}, {128, 1}, {255, 1}}).value();
  add("mean-u8-records-h3-p5-lossless", K::blobs, {40, 36, 33}, SampleType::u8, Model::voxel_mean, 0, inf, C::plain, 3, 5);
  add("mean-f32-1d-linf-0.01-predictive", K::marschner_lobb, {300}, SampleType::f32, Model::voxel_mean, 0.01, inf, C::predictive, 1, 5);
  add("mean-f32-lossless-predictive", K::blobs, {12, 10, 8}, SampleType::f32, Model::voxel_mean, 0, inf, C::predictive, 1, 3);
  // Predictive payloads no file above has: mode 2 (stored, payload version 1) with a stored
  // section (noise) and with a zstd section (lossless floats the predictor cannot beat), mode 3
  // with Multi (payload version 3), and pages of rank 4.
  add("mean-u8-lossless-predictive-stored", K::noise, {12, 12, 12}, SampleType::u8, Model::voxel_mean, 0, inf, C::predictive, 1, 3);
  add("mean-f32-lossless-predictive-stored-zstd", K::marschner_lobb, {16, 16, 16}, SampleType::f32, Model::voxel_mean, 0, inf, C::predictive, 1, 4);
  add("mean-u8-lossless-streams-multi", K::blobs, {40, 40, 40}, SampleType::u8, Model::voxel_mean, 0, inf, C::predictive, 2, 6);
  v.back().options.try_unpruned_pages = true;  // as the encoder does by default: every sample coded
  add("mean-f32-4d-linf-0.01-predictive", K::blobs4d, {8, 8, 8, 8}, SampleType::f32, Model::voxel_mean, 0.01, inf, C::predictive, 1, 3);
  // Format version 1 (32-byte page index entries, 16-byte sample block headers, top records as
  // they are): the same cases written by a version 1 encoder, byte-identical to the files of
  // before version 2, so that readers keep reading them.
  for (const char* name : {"mean-u8-lossless-plain", "mean-i16-linf-0.1", "cell-linear-u16-lossless",
                           "mean-u8-lossless-streams", "context-u8-labels-lossless"}) {
    for (std::size_t i = 0; i < v.size(); ++i) {
      if (v[i].name != name) continue;
      ValidCase c = v[i];
      c.name = std::string("v1-") + name;
      c.options.format_version = 1;
      v.push_back(std::move(c));
      break;
    }
  }
  return v;
}

// Invalid files: a valid base file with one defect. `mutate` returns the bad bytes.
struct InvalidCase {
  std::string name;
  mdt::Error expected;
  std::function<void(std::vector<uint8_t>&)> mutate;
  // The base file: 1 or 2, the format version of the u8 base (1: fixed fields, patched in place);
  // 3, the version 1 rank base (rank_base_options), whose pages hold rank payloads.
  uint16_t base_version = 1;
};

inline uint32_t crc32_ref(const uint8_t* p, std::size_t n) {
  uint32_t c = 0xFFFFFFFFu;
  for (std::size_t i = 0; i < n; ++i) {
    c ^= p[i];
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
  }
  return ~c;
}
inline void put32(std::vector<uint8_t>& b, std::size_t at, uint32_t v) { std::memcpy(b.data() + at, &v, 4); }
inline void put64(std::vector<uint8_t>& b, std::size_t at, uint64_t v) { std::memcpy(b.data() + at, &v, 8); }
inline void put_f64(std::vector<uint8_t>& b, std::size_t at, double x) { std::memcpy(b.data() + at, &x, 8); }
inline void fix_header(std::vector<uint8_t>& b) { put32(b, 252, crc32_ref(b.data(), 252)); }
inline void fix_table(std::vector<uint8_t>& b) {
  uint32_t n;
  std::memcpy(&n, b.data() + 240, 4);
  put32(b, 256 + n * 32, crc32_ref(b.data() + 256, n * 32));
}

// Applies `f` to the payload of the first rank page (Sample_Codec 6) of a version 1 file and
// fixes that page's Samples_CRC, the PAGE_INDEX section's CRC and the table's CRC. Version 1:
// sections TOP_NODES, PAGE_INDEX, PAGE_DATA first; 32-byte index entries; 16-byte sample block
// headers (§7.2), the payload after the structure.
inline void mutate_rank_payload(std::vector<uint8_t>& b, const std::function<void(uint8_t*)>& f) {
  uint64_t idx_off, idx_size, data_off;
  std::memcpy(&idx_off, b.data() + 256 + 32 + 8, 8);
  std::memcpy(&idx_size, b.data() + 256 + 32 + 16, 8);
  std::memcpy(&data_off, b.data() + 256 + 64 + 8, 8);
  for (uint64_t e = idx_off; e + 32 <= idx_off + idx_size; e += 32) {
    uint64_t page_off;
    uint32_t rec_stored, samp_stored, struct_stored;
    std::memcpy(&page_off, b.data() + e, 8);
    std::memcpy(&rec_stored, b.data() + e + 8, 4);
    std::memcpy(&samp_stored, b.data() + e + 16, 4);
    uint8_t* sb = b.data() + data_off + page_off + rec_stored;
    std::memcpy(&struct_stored, sb + 4, 4);
    if (sb[0] != 6) continue;
    f(sb + 16 + struct_stored);
    put32(b, e + 28, crc32_ref(sb, samp_stored));
    put32(b, 256 + 32 + 24, crc32_ref(b.data() + idx_off, idx_size));
    fix_table(b);
    return;
  }
  std::abort();  // the rank base has rank pages
}

inline std::vector<InvalidCase> invalid_cases() {
  using E = mdt::Error;
  return {
      {"truncated-header", E::truncated, [](auto& b) { b.resize(100); }},
      {"v1-centred-flag", E::reserved_bits, [](auto& b) { b[12] |= 2; fix_header(b); }},
      {"v1-limited-flag", E::reserved_bits, [](auto& b) { b[12] |= 4; fix_header(b); }},
      {"truncated-end", E::truncated, [](auto& b) { b.resize(b.size() - 1); }},
      {"bad-magic", E::bad_magic, [](auto& b) { b[0] = 'P'; }},
      {"future-version", E::unsupported_version, [](auto& b) { b[8] = 9; fix_header(b); }},
      {"reserved-header-flag", E::reserved_bits, [](auto& b) { b[13] = 1; fix_header(b); }},
      {"reserved-header-byte", E::reserved_bits, [](auto& b) { b[27] = 1; fix_header(b); }},
      {"header-checksum", E::checksum_mismatch, [](auto& b) { b[190] ^= 0x40; }},
      // Header statistics that cannot describe one volume (§5), their CRC fixed.
      {"stats-min-above-max", E::corrupt_data, [](auto& b) { put_f64(b, 192, 1e300); fix_header(b); }},
      {"stats-mean-outside", E::corrupt_data, [](auto& b) { put_f64(b, 208, -1); fix_header(b); }},
      {"stats-sigma-over-range", E::corrupt_data, [](auto& b) { put_f64(b, 184, 1e6); fix_header(b); }},
      {"stats-bound-not-threshold-sigma", E::corrupt_data, [](auto& b) { put_f64(b, 176, 1); fix_header(b); }},
      {"table-checksum", E::checksum_mismatch, [](auto& b) { b[256 + 8] ^= 1; }},
      {"page-checksum", E::checksum_mismatch, [](auto& b) { b[b.size() - 2] ^= 0x01; }},
      {"extent-overflow", E::size_overflow, [](auto& b) {
         put64(b, 32, uint64_t{1} << 31); put64(b, 40, uint64_t{1} << 31); put64(b, 48, uint64_t{1} << 31);
         fix_header(b); }},
      {"extent-over-limit", E::limit_exceeded, [](auto& b) { put64(b, 32, uint64_t{1} << 40); fix_header(b); }},
      {"unknown-required-section", E::unsupported, [](auto& b) {
         uint32_t t = 99; std::memcpy(b.data() + 256 + 2 * 32, &t, 4);  // page data -> unknown type
         fix_table(b); }},
      {"link-backwards", E::bad_link, [](auto& b) {
         uint64_t off, size;
         std::memcpy(&off, b.data() + 256 + 8, 8);
         std::memcpy(&size, b.data() + 256 + 16, 8);
         put32(b, off, 0);  // root's first child -> itself
         put32(b, 256 + 24, crc32_ref(b.data() + off, size));
         fix_table(b); }},
      {"section-outside-file", E::truncated, [](auto& b) {
         put64(b, 256 + 32 * 2 + 16, uint64_t{1} << 33); fix_table(b); }},
      // Version 2: the top section's zlib header damaged (its CRC fixed), and the first page
      // index entry's Records_Stored set to 0 while its Record_Count is not (the CRC fixed).
      {"v2-top-not-zlib", E::corrupt_data, [](auto& b) {
         uint64_t off, size;
         std::memcpy(&off, b.data() + 256 + 8, 8);
         std::memcpy(&size, b.data() + 256 + 16, 8);
         b[off] ^= 0x0f;
         put32(b, 256 + 24, crc32_ref(b.data() + off, size));
         fix_table(b); }, 2},
      {"v2-records-without-size", E::corrupt_data, [](auto& b) {
         uint64_t off, size;
         std::memcpy(&off, b.data() + 256 + 32 + 8, 8);
         std::memcpy(&size, b.data() + 256 + 32 + 16, 8);
         b[off] = 0;  // Records_Stored of page 0 (a one-byte varint in the base file)
         put32(b, 256 + 32 + 24, crc32_ref(b.data() + off, size));
         fix_table(b); }, 2},
      // The rank codec (§7.5), its CRCs fixed: an inner codec other than zstd or LZMA2, and an
      // empty palette.
      {"rank-inner-codec", E::corrupt_data, [](auto& b) { mutate_rank_payload(b, [](uint8_t* p) { p[0] = 3; }); }, 3},
      {"rank-palette-count-zero", E::corrupt_data, [](auto& b) { mutate_rank_payload(b, [](uint8_t* p) { p[1] = 0; }); }, 3},
  };
}

// The rank base (base_version 3): a 24x20x18 f32 label map, lossless, plain codecs with LZMA2,
// H = 2, P = 4, format version 1: pages of Sample_Codec 6.
inline mdt::EncodeOptions rank_base_options() {
  mdt::EncodeOptions o;
  o.format_version = 1;
  o.record_height = 2;
  o.page_height = 4;
  o.codec = mdt::CodecChoice::plain;
  o.lzma_preset = 6;
  o.try_unpruned_pages = false;
  return o;
}

// The base file for the invalid cases: 12x10x8 u8 blobs, lossless, mean, H=2, P=3, in the
// given format version.
inline mdt::EncodeOptions invalid_base_options(uint16_t version = 1) {
  mdt::EncodeOptions o;
  o.format_version = version;
  o.record_height = 2;
  o.page_height = 3;
  o.codec = mdt::CodecChoice::plain;
  o.lzma_preset = -1;
  o.try_unpruned_pages = false;
  return o;
}

}  // namespace mdt_conf
