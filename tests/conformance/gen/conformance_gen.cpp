// Regenerates format-spec/conformance/ and the annotated sample file. Run by hand after a
// deliberate format change (then bump the version history in the spec):
//   build/bin/mdt_conformance_gen format-spec
#include <cinttypes>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "../conformance_files.hpp"

namespace {

bool write(const std::string& path, const std::vector<uint8_t>& b) {
  std::ofstream f(path, std::ios::binary);
  f.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
  return static_cast<bool>(f);
}

mdt::Volume synth(mdt::SynthKind kind, std::vector<uint64_t> dims, mdt::SampleType t) {
  mdt::SynthOptions o;
  o.dims = std::move(dims);
  o.type = t;
  o.seed = 7;
  o.value = 42;
  return mdt::synthesize(kind, o).value();
}

std::string hex(const std::vector<uint8_t>& b, std::size_t off, std::size_t n) {
  std::string s;
  char buf[4];
  for (std::size_t i = 0; i < n; ++i) {
    std::snprintf(buf, sizeof buf, "%02x", b[off + i]);
    if (i) s += ' ';
    s += buf;
  }
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: mdt_conformance_gen FORMAT_SPEC_DIR\n");
    return 1;
  }
  const std::string dir = argv[1];
  std::ostringstream valid_manifest, invalid_manifest;
  valid_manifest << "# file fnv1a64-of-decoded-samples: FNV-1a 64 (offset basis cbf29ce484222325, prime 100000001b3) over the decoded samples' bytes, each sample at its Sample_Type width, little-endian, x fastest\n";
  for (const auto& c : mdt_conf::valid_cases()) {
    mdt::Volume v = synth(c.kind, c.dims, c.type);
    mdt_conf::apply_frame(c, v);
    auto e = mdt::encode(v, c.options);
    if (!e) { std::fprintf(stderr, "%s: %s\n", c.name.c_str(), e.status().to_string().c_str()); return 1; }
    auto r = mdt::Reader::open_memory(e->bytes);
    auto d = r->decode();
    if (!d) { std::fprintf(stderr, "%s: %s\n", c.name.c_str(), d.status().to_string().c_str()); return 1; }
    const uint64_t h = mdt_conf::fnv1a64(d->data(), d->byte_size());
    write(dir + "/conformance/valid/" + c.name + ".mdt", e->bytes);
    char line[160];
    std::snprintf(line, sizeof line, "%s.mdt %016" PRIx64 "\n", c.name.c_str(), h);
    valid_manifest << line;
  }
  {
    mdt::Volume v = synth(mdt::SynthKind::blobs, {12, 10, 8}, mdt::SampleType::u8);
    mdt::Volume labels = synth(mdt::SynthKind::labels, {24, 20, 18}, mdt::SampleType::f32);
    const std::vector<uint8_t> base[4] = {{}, mdt::encode(v, mdt_conf::invalid_base_options(1)).value().bytes,
                                          mdt::encode(v, mdt_conf::invalid_base_options(2)).value().bytes,
                                          mdt::encode(labels, mdt_conf::rank_base_options()).value().bytes};
    invalid_manifest << "# file expected-error\n";
    for (const auto& c : mdt_conf::invalid_cases()) {
      auto b = base[c.base_version];
      c.mutate(b);
      write(dir + "/conformance/invalid/" + c.name + ".mdt", b);
      invalid_manifest << c.name << ".mdt " << mdt::error_name(c.expected) << "\n";
    }
  }
  std::ofstream(dir + "/conformance/valid/MANIFEST") << valid_manifest.str();
  std::ofstream(dir + "/conformance/invalid/MANIFEST") << invalid_manifest.str();

  // The annotated sample: a 4x4 u8 image, mean model, lossless, H = 1, P = 2, raw samples.
  mdt::Volume img = mdt::Volume::create(mdt::SampleType::u8, std::vector<uint64_t>{4, 4}).value();
  const uint8_t px[16] = {7, 7, 7, 7, 7, 7, 7, 7, 1, 2, 9, 9, 3, 4, 9, 9};
  std::memcpy(img.data(), px, 16);
  mdt::EncodeOptions o;
  o.record_height = 1;
  o.page_height = 2;
  o.codec = mdt::CodecChoice::plain;
  o.prefer_zstd = false;
  o.zlib_level = 0;
  o.centred_tree = false;  // the paper's tree (4 x 4: the same splits; Flags stays 0)
  const auto b = mdt::encode(img, o).value().bytes;
  write(dir + "/sample-4x4-mean.mdt", b);
  std::ostringstream md;
  md << "# Annotated sample: `sample-4x4-mean.mdt`\n\n"
        "A 4×4 u8 image (k = 2), voxel mean model, lossless, Record_Height 1, Page_Height 2.\n"
        "Samples (x fastest): rows `7 7 7 7`, `7 7 7 7`, `1 2 9 9`, `3 4 9 9`.\n"
        "The two 2×2 blocks of rows 0-1 (all 7) and the block at x 2-3, y 2-3 (all 9) are exact\n"
        "leaves; the block at x 0-1, y 2-3 (1 2 / 3 4) is interior and keeps its four samples. Every line `OFFSET: BYTES` below is checked against the file by\n"
        "`tests/conformance` (test `Conformance.AnnotatedSampleMatchesFile`).\n\n";
  auto row = [&](std::size_t off, std::size_t n, const std::string& what) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%06zx", off);
    md << "    " << buf << ": " << hex(b, off, n) << "\n        " << what << "\n";
  };
  md << "## Header (§5)\n\n";
  row(0, 8, "Magic");
  row(8, 2, "Format_Version = 2");
  row(10, 2, "Header_Size = 256");
  row(12, 4, "Flags = 0");
  row(16, 10, "Rank 2, Sample_Type 1 (u8), Model 0, Convention 0, Inner_Product 0, Coef_Type 1, Root_Height 2, Record_Height 1, Page_Height 2, Prune_Height 1");
  row(26, 6, "Reserved");
  row(32, 16, "Extent[0..1] = 4, 4 (Extent[2..7] are zero)");
  row(96, 16, "Spacing[0..1] = 1.0, 1.0");
  row(160, 8, "Norm_Q = +inf");
  row(168, 16, "Error_Threshold = 0, Error_Bound = 0");
  row(184, 32, "Sigma = 2.4462982238476156 (the population standard deviation of the 16 samples), Min = 1, Max = 9, Mean = 6.375 (102 / 16)");
  row(216, 8, "Top_Node_Count = 1");
  row(224, 8, "Page_Count = 1");
  row(232, 8, "Section_Table_Offset = 256");
  row(240, 4, "Section_Count = 3");
  row(244, 8, "Reserved");
  row(252, 4, "Header_CRC");
  md << "\n## Section table (§6)\n\n";
  for (int s = 0; s < 3; ++s) row(256 + 32 * static_cast<std::size_t>(s), 32, std::string("entry ") + std::to_string(s) + ": Type, Flags, Offset, Size, CRC, Reserved");
  row(256 + 96, 4, "table CRC");
  uint64_t top_off, idx_off, dat_off, dat_size;
  std::memcpy(&top_off, b.data() + 256 + 8, 8);
  std::memcpy(&idx_off, b.data() + 256 + 32 + 8, 8);
  std::memcpy(&dat_off, b.data() + 256 + 64 + 8, 8);
  std::memcpy(&dat_size, b.data() + 256 + 64 + 16, 8);
  uint64_t top_size, idx_size;
  std::memcpy(&top_size, b.data() + 256 + 16, 8);
  std::memcpy(&idx_size, b.data() + 256 + 32 + 16, 8);
  md << "\n## TOP_NODES (§6.1): one zlib stream of the root record (height 2, the page root)\n\n";
  row(top_off, top_size,
      "zlib (level 9) of the 13-byte record: First_Child = 0 (page 0), Branch = 3 (splits x and y), Record_Flags = 0, "
      "Importance = 255, Reserved = 0, Nodal_Error (f32) = 5.375 (max |g - 6.375|: the error is of the exact mean, before rounding, §4), the mean rounded to u8 = 6");
  // The index entry: three varints, then the two CRCs (Records_Stored > 0).
  auto varint_at = [&](std::size_t at, std::size_t& len) {
    uint64_t v = 0;
    len = 0;
    for (int sh = 0;; sh += 7) {
      const uint8_t c = b[at + len++];
      v |= uint64_t{c & 0x7fu} << sh;
      if (!(c & 0x80)) return v;
    }
  };
  md << "\n## PAGE_INDEX (§6.2): one entry\n\n";
  std::size_t at = idx_off, len = 0;
  const uint64_t rec_stored = varint_at(at, len);
  row(at, len, "Records_Stored = " + std::to_string(rec_stored) + " (varint)");
  at += len;
  const uint64_t smp_stored = varint_at(at, len);
  row(at, len, "Samples_Stored = " + std::to_string(smp_stored) + " (varint)");
  at += len;
  varint_at(at, len);
  row(at, len, "Record_Count = 4 (varint)");
  at += len;
  row(at, 4, "Records_CRC");
  row(at + 4, 4, "Samples_CRC");
  if (at + 8 != idx_off + idx_size) { std::fprintf(stderr, "sample: the index entry is not as annotated\n"); return 1; }
  md << "\n## PAGE_DATA (§7)\n\n";
  row(dat_off, rec_stored, "Record block: zlib stream (level 9) of four 13-byte height-1 records; leaves have Record_Flags bit 0 set");
  row(dat_off + rec_stored, 4, "Sample block header: Sample_Codec 0 (raw), then the varints Structure_Stored 0, Structure_Raw 0, Retained_Count 4");
  row(dat_off + rec_stored + 4, smp_stored - 4, "Payload: the four retained samples 1 2 3 4 in page-grid raster order");
  md << "\nEnd of file at byte " << b.size() << ".\n";
  std::ofstream(dir + "/sample-4x4-mean.md") << md.str();
  std::printf("wrote %zu valid, %zu invalid files and the annotated sample\n", mdt_conf::valid_cases().size(),
              mdt_conf::invalid_cases().size());
  return 0;
}
