// Target: full decode, then region, coarse-threshold and max-depth decodes (each on one or
// two threads) picked from the last input bytes.
#include "fuzz_common.hpp"
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  auto r = mdt::Reader::open_memory({data, size}, mdt_fuzz::limits());
  if (!r) return 0;
  (void)r->decode();
  const auto& info = r->info();
  const uint8_t a = size ? data[size - 1] : 0, b = size > 1 ? data[size - 2] : 0;
  mdt::DecodeOptions d;
  d.region = mdt::Region{};
  for (int j = 0; j < info.rank; ++j) {
    const uint64_t n = info.dims[static_cast<size_t>(j)];
    const uint64_t lo = (a * (j + 1)) % n;
    d.region->lo.push_back(lo);
    d.region->hi.push_back(lo + 1 + (b % (n - lo)));
  }
  d.threads = 1 + (b & 1u);  // half of the inputs take the threaded page decode
  (void)r->decode(d);
  mdt::DecodeOptions c;
  c.error = (a % 16) * 0.05;
  c.max_depth = b % 8 == 0 ? -1 : b % 8;
  c.threads = 1 + ((b >> 1) & 1u);  // and of the coarse decodes, their dry run
  (void)r->decode(c);
  if (info.rank >= 4) {
    mdt::DecodeOptions s;
    s.fixed = {{3, a % info.dims[3]}};
    (void)r->decode(s);
  }
  return 0;
}
