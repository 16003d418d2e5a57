// Synthetic volumes written by us for tests, the demo and benchmarks.
#pragma once

#include <cstdint>
#include <optional>
#include <string_view>
#include <vector>

#include "mdt/error.hpp"
#include "mdt/volume.hpp"

namespace mdt {

enum class SynthKind : uint8_t {
  marschner_lobb,  // Marschner & Lobb 1994 test signal, fM = 6, alpha = 0.25, on [-1,1]^3
  mandelbrot,      // 3-D escape-time field: z <- z^2 + c in the complex plane for c = (x, y),
                   // with z0 = z-axis offset; value = smoothed escape count (the paper's data)
  blobs,           // sum of Gaussian blobs at seeded positions (any k)
  constant,        // every sample = `value`
  noise,           // white noise, uniform in [0, 1) (integer types: full range), seeded
  ramp,            // linear ramp: sum over axes of coordinate / extent
  blobs4d,         // 4-D time series: blobs moving along seeded straight paths over t
  labels,          // segmentation-like label map (any k): 0 outside a blobby body, inside it
                   // 1 + the index of the nearest of 12 seeded sites (values 0..12, unscaled)
};

std::optional<SynthKind> parse_synth_kind(std::string_view name) noexcept;  // "marschner-lobb", ...
const char* synth_kind_name(SynthKind k) noexcept;
// True for the kinds SynthOptions::seed changes (blobs, noise, blobs4d, labels).
bool synth_kind_is_seeded(SynthKind k) noexcept;

struct SynthOptions {
  std::vector<uint64_t> dims;             // sample extents; blobs4d needs 4 of them
  SampleType type = SampleType::f32;      // integer types are scaled to the type's range
  uint64_t seed = 1;
  double value = 0.0;                     // constant: the value
};

// invalid_argument for dims the kind does not support (mandelbrot: 2 or 3 dims; blobs4d:
// exactly 4; the rest: 1..8). marschner-lobb uses the first three axes (missing axes sit at
// 0, extra axes repeat the field). Unit-range kinds store u in [0, 1] in float types and
// round(u * type max) in integer types ([0, 255] for u8, [0, 32767] for i16); `constant`
// stores `value` unscaled, `noise` spans the full integer range, and `ramp` in integer types
// is scaled from sum / k. Deterministic: splitmix64 seeded by `seed`, no <random>.
Result<Volume> synthesize(SynthKind kind, const SynthOptions& opt);

}  // namespace mdt
