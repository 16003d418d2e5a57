// Rank sample codec (Sample_Codec 6, format-spec/mdt-format.md §7.5): exact float pages whose
// retained samples take few distinct values (floats written from decimal text or converted
// from integer sensors). The page's distinct bit patterns form a sorted palette; each retained
// sample is replaced by its index in it (an order-preserving integer image, 1, 2 or 4 bytes
// wide) and palette and indices go through zstd or LZMA2. Internal API: not installed, may
// change.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "mdt/error.hpp"
#include "mdt/volume.hpp"

namespace mdt::detail {

// The encoder tries the codec only where the retained samples have at most this many
// distinct values, and at most one per kRankMinRepeat samples.
constexpr std::size_t kRankMaxPalette = 65536;
constexpr std::size_t kRankMinRepeat = 4;

// The sorted distinct order keys (spec §7.5) of `count` f32 or f64 samples in `raw` (the raw
// layout of §7.3); empty when the codec does not apply (integer type, no sample, more distinct
// values than the limits above).
std::vector<uint64_t> rank_palette(SampleType type, std::span<const uint8_t> raw, uint64_t count);

// The bytes the inner stream codes (§7.5): the index of each of the `count` samples of `raw`
// in `palette`, then the palette's varints. Built once per page for every inner codec tried.
struct RankBody {
  std::vector<uint8_t> bytes;
  uint64_t palette_count = 0, palette_bytes = 0;
  std::size_t index_width = 1;  // W of §7.5
};
RankBody rank_body(SampleType type, std::span<const uint8_t> raw, uint64_t count, const std::vector<uint64_t>& palette);

// The payload: inner codec `inner` (SampleCodec zstd = 2 at `level`, or lzma = 4 at preset
// `level`, lzma_compress's `variant`) over a body. Empty on failure.
std::vector<uint8_t> rank_encode(const RankBody& body, uint8_t inner, int level, int variant = 0);

// Rebuilds the raw layout of `count` samples from a payload; corrupt_data / truncated
// name what is wrong with it; it inflates to at most 14 bytes a sample.
Status rank_decode(SampleType type, std::span<const uint8_t> payload, uint64_t count, std::vector<uint8_t>& raw);

}  // namespace mdt::detail
