// Target: selective traversal with options drawn from the input's last bytes.
#include "fuzz_common.hpp"
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  auto r = mdt::Reader::open_memory({data, size}, mdt_fuzz::limits());
  if (!r) return 0;
  const uint8_t a = size ? data[size - 1] : 0, b = size > 1 ? data[size - 2] : 0;
  mdt::TraversalOptions o;
  o.error = (a % 8) * 0.05;
  o.use_importance = a & 0x80;
  o.max_depth = b % 10 == 0 ? -1 : b % 10;
  o.view_dir = {(a & 1) ? 1.0 : -1.0, (a & 2) ? 1.0 : -1.0, (a & 4) ? 1.0 : -1.0};
  o.coverage_pixels = (b & 0x40) ? 4 : 0;
  o.threads = 1 + ((b >> 7) & 1u);  // half of the inputs plan their pages by a dry run
  o.projected_pixels = [](const std::array<double, 3>& lo, const std::array<double, 3>& hi) {
    return (hi[0] - lo[0]) * (hi[1] - lo[1]);
  };
  uint64_t n = 0;
  (void)mdt::traverse(r.value(), o, [&](const mdt::DrawNode&) { ++n; });
  return 0;
}
