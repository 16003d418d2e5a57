// Context sample codec (Sample_Codec 5, format-spec/mdt-format.md §7.4): exact integer pages
// of few distinct values, such as label maps and segmentations. Samples are visited in
// page-grid raster order; each retained sample is coded as "equal to which already-known
// neighbour" (the samples before it along each axis and the two diagonal ones of the previous
// row) under a context of the neighbours' equalities, or else as an index into the page's
// palette of distinct values, with an adaptive binary range coder. Internal API: not
// installed, may change.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "mdt/error.hpp"
#include "mdt/volume.hpp"

namespace mdt::detail {

// At most this many distinct values among a page's retained samples.
constexpr std::size_t kContextMaxPalette = 256;

// The payload for the unknown samples (known[i] == 0) of the dense page grid `values` (type
// `type`, extents `dims`, dimension 0 fastest; known samples hold their values). Empty when
// the codec does not apply: a float type, no unknown sample, or more than
// kContextMaxPalette distinct values among them.
// `new_values` (optional) receives how many samples were coded as palette indices rather
// than as a neighbour: the decoder's costly case (about 8 binary decisions each). The encode
// gives up (returns empty) as soon as more than `max_new` samples are new values, or, when
// max_new < unknown, once 2048 or more samples have been coded and the share of new values
// among them is above twice max_new / unknown.
std::vector<uint8_t> context_encode(SampleType type, std::span<const uint64_t> dims, const void* values,
                                    const uint8_t* known, uint64_t unknown, uint64_t* new_values = nullptr,
                                    uint64_t max_new = UINT64_MAX);

// Writes the unknown samples of `values` (the known ones must already hold their values).
// corrupt_data / truncated name what is wrong with the payload; never reads past it.
Status context_decode(SampleType type, std::span<const uint64_t> dims, std::span<const uint8_t> payload,
                      void* values, const uint8_t* known, uint64_t unknown);

}  // namespace mdt::detail
