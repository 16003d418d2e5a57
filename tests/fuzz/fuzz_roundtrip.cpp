// Target: encode -> decode round trip of a small volume built from the input; asserts the
// L-infinity bound (and bit-exactness at error 0) on every sample, at every encoder effort; u8,
// i16, u16, f32 and f64.
#include <cmath>
#include <cstdlib>
#include <cstring>

#include "fuzz_common.hpp"
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 4) return 0;
  const mdt::SampleType types[] = {mdt::SampleType::u8, mdt::SampleType::i16, mdt::SampleType::f32, mdt::SampleType::u16,
                                   mdt::SampleType::f64};
  const mdt::SampleType t = types[data[0] % 5];
  const bool is_float = t == mdt::SampleType::f32 || t == mdt::SampleType::f64;
  const mdt::Model m = static_cast<mdt::Model>(data[1] % 3);
  const double err = (data[2] % 5) * 0.05;
  const int k = 1 + data[3] % 3;
  std::vector<uint64_t> dims(static_cast<size_t>(k), 1);
  const size_t payload = size - 4;
  const size_t n = std::max<size_t>(1, std::min<size_t>(payload / mdt::sample_size(t), 4096));
  dims[0] = n;
  if (k >= 2) { dims[0] = std::max<size_t>(1, static_cast<size_t>(std::sqrt(static_cast<double>(n)))); dims[1] = n / dims[0]; }
  if (k == 3) { dims[1] = std::max<uint64_t>(1, dims[1] / 2); dims[2] = 2; }
  auto vr = mdt::Volume::create(t, dims);
  if (!vr) return 0;
  mdt::Volume v = std::move(vr.value());
  const size_t bytes = std::min(v.byte_size(), payload);
  std::memcpy(v.data(), data + 4, bytes);
  if (!mdt::check_finite(v)) return 0;
  // Keep float magnitudes sane so sigma * error stays finite.
  if (is_float)
    for (uint64_t i = 0; i < v.sample_count(); ++i)
      if (std::fabs(v.get(i)) > 1e30) v.set(i, 0);
  // Half the float volumes as text-like numbers, k / 10^d (d = 0..3, |k| < 2^20), so the scaled
  // sample codec (spec §7.6) sees pages on a lattice, and some just off it; a small negative
  // rounds to -0 ("-0.000", its Signed_Zero).
  if (is_float && (data[1] & 8u)) {
    const double scale = std::pow(10.0, (data[1] >> 4) % 4);
    for (uint64_t i = 0; i < v.sample_count(); ++i)
      v.set(i, std::round(std::fmod(v.get(i), 1048576.0 / scale) * scale) / scale);
  }
  mdt::EncodeOptions o;
  o.model = m;
  o.error = err;
  o.page_height = 2;
  o.record_height = 1 + data[3] / 128;
  o.effort = static_cast<mdt::Effort>((data[2] / 5) % 3);  // fast, balanced, best
  auto e = mdt::encode(v, o);
  if (!e) std::abort();
  auto r = mdt::Reader::open_memory(e->bytes);
  if (!r) std::abort();
  auto d = r->decode();
  if (!d) std::abort();
  if (err == 0) {  // lossless is bit for bit (-0 included)
    if (d->byte_size() != v.byte_size() || std::memcmp(d->data(), v.data(), v.byte_size()) != 0) std::abort();
    return 0;
  }
  const double eps = e->report.eps;
  for (uint64_t i = 0; i < v.sample_count(); ++i)
    if (std::fabs(d->get(i) - v.get(i)) > eps) std::abort();
  return 0;
}
