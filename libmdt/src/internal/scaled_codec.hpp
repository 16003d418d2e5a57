// Scaled sample codec (Sample_Codec 7, format-spec/mdt-format.md §7.6): exact float pages whose
// retained samples are all whole multiples of one step (floats converted from integer scanners,
// or written from decimal text with a fixed number of places). Each sample is coded as its
// integer k, in the narrowest integer type that holds them, by the integer codecs (predictive,
// context, LZMA2, zstd); the decoder takes T(k * step). Internal API: not installed, may change.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <vector>

#include "mdt/error.hpp"
#include "mdt/volume.hpp"

namespace mdt::detail {

// The payload's fixed head (§7.6): Inner_Type (1), Scale (f64), Divisor (f64), Inner_Codec (1).
constexpr std::size_t kScaledHeadBytes = 18;
// Bit 7 of Inner_Type, Signed_Zero: the integers of the negative side are k - 1, and -1 is -0.
constexpr uint8_t kScaledSignedZero = 0x80;

// Each sample is T((k * scale) / divisor): whole-number and binary steps as the scale (divisor
// 1), decimal ones 10^-d as the divisor 10^d, since k / 10^d is what a parser makes of text.
struct ScaledStep {
  SampleType inner = SampleType::u8;  // the integer type of the k
  double scale = 1, divisor = 1;
  // Signed_Zero (§7.6): a sample k * step below 0 is stored as k - 1, and -0 as -1 (T(0 * step)
  // is +0, so a page holding -0, decimal text's "-0.000", needs it).
  bool signed_zero = false;
};

// The payload's head as stored: the step (inner type included) and the Inner_Codec byte.
struct ScaledHead {
  ScaledStep step;
  uint8_t inner_type = 0, inner_codec = 0;  // the bytes as read, Inner_Type without bit 7 (step.inner is it as a type)
};
// Appends the head to `out` (the inner payload follows it).
void write_scaled_head(const ScaledStep& st, uint8_t inner_codec, std::vector<uint8_t>& out);
// The head of a payload of at least kScaledHeadBytes bytes; nullopt when it is shorter. Its
// fields are not checked (the decoder does that, in the order §7.6 gives).
std::optional<ScaledHead> read_scaled_head(std::span<const uint8_t> payload);

// The value of integer k in binary64, before its rounding to the float type (§7.6), k as the
// multiple of the step (not the stored integer of a Signed_Zero page's negative side).
inline double scaled_value(int64_t k, const ScaledStep& st) noexcept {
  return static_cast<double>(k) * st.scale / st.divisor;
}

// A step such that every one of the `count` f32 or f64 samples of `raw` (the raw layout of
// §7.3) is exactly T(scaled_value(k)) for an integer k, bit for bit, or -0 (then with
// signed_zero), the stored integers fitting the returned inner type;
// nullopt when none of the tried steps does (informative: the encoder tries 1, 2^-m (m <= 16)
// and 10^-d (d <= 9), coarsest first, then the largest common factor of the k).
std::optional<ScaledStep> find_scaled_step(SampleType type, std::span<const uint8_t> raw, uint64_t count);

// Whether an Inner_Type byte names an integer sample type of at most 32 bits.
bool scaled_inner_type_ok(uint8_t code) noexcept;

// The page grid of integers the inner codec codes: every sample v of `grid` (type `type`) as
// quantize_to<inner>(v * divisor / scale), less 1 on the negative side with signed_zero, known
// and retained alike. The retained ones are
// exact when the step came from find_scaled_step. `out` must already have the grid's extents.
// With `known_only`, only the samples it marks are mapped (the decoder, whose other samples
// are not decoded yet); the others are set to 0.
void scaled_to_integers(SampleType type, const Volume& grid, const ScaledStep& st, Volume& out,
                        const std::vector<uint8_t>* known_only = nullptr);

// The decoder's map back, retained samples only (known[i] == 0): grid[i] = T(scaled_value(k)),
// with signed_zero -0 for -1 and T(scaled_value(k + 1)) below it.
// corrupt_data when a result is beyond the type's finite range.
Status scaled_from_integers(const Volume& ints, const ScaledStep& st, const std::vector<uint8_t>& known, Volume& grid);

}  // namespace mdt::detail
