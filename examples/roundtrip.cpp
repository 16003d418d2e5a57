// The smallest complete use of the mdt library: synthesize a volume, encode it to .mdt bytes
// in memory with a 1 % (of sigma) maximum-error bound, decode the bytes, and check the bound.
// Exit status 0 on success; on failure one line on stderr.
#include <cmath>
#include <cstdio>

#include "mdt/mdt.hpp"

static int fail(const char* step, const mdt::Status& s) {
  std::fprintf(stderr, "roundtrip: %s: %s\n", step, s.to_string().c_str());
  return 1;
}

int main() {
  mdt::SynthOptions so;
  so.dims = {32, 32, 32};
  auto vol = mdt::synthesize(mdt::SynthKind::marschner_lobb, so);
  if (!vol) return fail("synthesize", vol.status());

  const mdt::EncodeOptions opt = mdt::EncodeOptions::max_error(0.01, mdt::Model::voxel_linear);
  auto enc = mdt::encode(*vol, opt);
  if (!enc) return fail("encode", enc.status());

  // The Reader reads caller-owned memory, which must outlive it.
  auto reader = mdt::Reader::open_memory(enc->bytes);
  if (!reader) return fail("open", reader.status());
  auto dec = reader->decode();
  if (!dec) return fail("decode", dec.status());

  double max_abs = 0;
  for (uint64_t i = 0; i < vol->sample_count(); ++i)
    max_abs = std::fmax(max_abs, std::fabs(dec->get(i) - vol->get(i)));
  const mdt::EncodeReport& r = enc->report;
  std::printf(
      "mdt %s: %llu bytes -> %llu bytes (ratio %.2f), %llu nodes, max abs error %.3g (bound "
      "%.3g)\n",
      mdt::version_string(), static_cast<unsigned long long>(r.input_bytes),
      static_cast<unsigned long long>(r.output_bytes), r.ratio,
      static_cast<unsigned long long>(r.nodes), max_abs, r.eps);
  if (max_abs > r.eps * (1 + 1e-6)) {
    std::fprintf(stderr, "roundtrip: max abs error %g exceeds the bound %g\n", max_abs, r.eps);
    return 1;
  }
  return 0;
}
