// Predictive sample codec for the retained samples of one page (format-spec/predictive-codec.md).
//
// Samples are predicted coarse to fine over dyadic levels (SZ3-style linear or cubic interpolation
// along each axis in turn), residuals are quantized (floats: bin 2*eps; integers: odd bin
// 2*floor(eps)+1 against the rounded prediction), and the codes are entropy coded with a static,
// context-modelled rANS coder (contexts from the local activity of the prediction stencil), with
// raw extra bits and an exact escape path. Internal API: not installed, may change.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "mdt/error.hpp"
#include "mdt/volume.hpp"

namespace mdt::detail {

struct PredictiveParams {
  // 1 = linear, 3 = cubic (SZ3-style interpolation predictor), 4 / 5 = linear / cubic in the
  // multi-axis order (predictive-codec.md §5.2: each sample predicted along every axis on which
  // it is odd, the predictions weighted by the local smoothness; flag Multi: payload version 3, or 4 in mode 1), 0 = pick 1
  // or 3 by a cost estimate on a subsample (one coding pass; try_both_interpolations and
  // try_multi are then ignored).
  int interpolation = 3;
  // Entropy back end: 0 = adaptive binary range coder (payload mode 1, smallest), 1 = static
  // symbol streams under rANS-Nx16 (mode 3, several times faster to decode), 2 = both, keep the
  // smaller payload; 3 = streams, and also the range coder when the streams come out below 1.5
  // bits per coded sample (where the range coder's neighbour contexts gain most).
  int entropy = 0;
  // With entropy 2 or 3: a mode 3 payload is kept unless mode 1 is smaller by more than this
  // factor (1 = strictly the smaller; clamped to 1..2).
  double stream_slack = 1.0;
  int zstd_level = 3;     // back-end level (sections that zstd shrinks, and the stored fallback)
  // Encoder search (never changes what the decoder accepts):
  bool try_both_interpolations = true;  // also code with the other predictor, keep the smaller
  // also code in the multi-axis order (k > 1) with the stencil that won, keep the smaller
  bool try_multi = true;
  // ... with both stencils, not only the one that won (then the search includes every candidate
  // a slack-weighted search tries, so its payload is never the larger of the two)
  bool try_multi_both_stencils = false;
  // ... kept only if smaller by this factor (clamped to 1..2): it decodes about half as fast
  // (its passes sweep the block more often: 2^k - 1 per level against k).
  double multi_slack = 1.0;
  bool try_stored_fallback = true;      // also try zstd of the raw samples (exact), keep the smaller
  bool screen_order1 = false;  // streams: order-1 rANS only where an entropy estimate says it may pay
  // entropy 2: the symbol streams are tried on the other stencils only if on the first they
  // came within 1.15x of the range coder
  bool screen_streams = false;
  // zstd level of the stored fallback for lossless floats, whose bit patterns often repeat
  // exactly (symmetric fields) where LZ matching beats any predictor. 0 = use zstd_level.
  int float_lossless_stored_level = 19;
  // Level-wise error bound (lossy only): level l (stride 2^(l-1), l = 1 finest) is quantized with
  // eps_l = eps / min(alpha^(l-1), beta); alpha = 1 + alpha_code/16, beta = 1 + beta_code/16.
  // Any eps_l <= eps, so the bound always holds; a tighter bound on the few coarse samples makes the
  // many fine predictions better. alpha_code = 0 disables it.
  int alpha_code = 8;   // alpha = 1.5
  int beta_code = 48;   // beta = 4
};

// A page block: dense k-D array (k = 1..8, x fastest) of native-typed samples.
// known (may be null = nothing known): known[i] != 0 means the decoder already has values[i]; such
// samples are not coded but ARE used as predictors.
// eps: absolute L-infinity bound in data units (0 = lossless; negative or NaN is treated as 0).
// On return `values` holds, at every unknown position, exactly what predictive_decode will
// reconstruct. |decoded - original| <= eps for every unknown sample, evaluated in the output type.
// Integers: eps < 1 means exact. Deterministic: the same input gives the same bytes on any x86-64.
// state_scratch and unknown_count (optional): as for predictive_decode below.
std::vector<uint8_t> predictive_encode(SampleType type, std::span<const uint32_t> dims, void* values,
                                       const uint8_t* known, double eps,
                                       const PredictiveParams& p = {},
                                       std::vector<uint8_t>* state_scratch = nullptr,
                                       uint64_t unknown_count = UINT64_MAX);

// Decodes a payload made by predictive_encode for the same type, dims and known mask. Fills the
// unknown positions of `values` (known positions must already hold the decoder's values). Malformed,
// truncated or hostile payloads return truncated / corrupt_data / reserved_bits /
// unsupported_version / invalid_argument / limit_exceeded with a message naming the problem; the
// decoder never reads outside `payload` and allocates at most O(sample count) bytes.
// state_scratch (optional): a buffer of one byte per sample lent from page to page.
// unknown_count (optional): the number of unknown samples in `known`, when the caller has
// counted them already (saves a pass over the mask); must be exact.
Status predictive_decode(SampleType type, std::span<const uint32_t> dims,
                         std::span<const uint8_t> payload, void* values, const uint8_t* known,
                         std::vector<uint8_t>* state_scratch = nullptr,
                         uint64_t unknown_count = UINT64_MAX);

// What a payload says about itself (cheap header peek, for tools and tests).
struct PredictiveInfo {
  int version = 0;
  int mode = 0;           // 0 empty, 1 predictive, 2 stored (zstd of exact samples), 3 streams
  int interpolation = 0;  // 1 or 3 (modes 1 and 3)
  bool multi = false;     // the multi-axis order (flag Multi: payload version 3, or 4 in mode 1)
  bool float_image = false;
  double eps = 0;
  uint64_t coded = 0;     // samples coded (unknown positions)
};
Result<PredictiveInfo> predictive_peek(std::span<const uint8_t> payload);

}  // namespace mdt::detail
