// Private: one page's sample block (format-spec §7): known mask from the page's leaves,
// retained samples coded by a per-page codec, shared by encoder, decoder and check.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <vector>

#include "internal/format.hpp"
#include "internal/grid.hpp"
#include "mdt/codec.hpp"

namespace mdt::detail {

// The leaves of one page: their boxes and N_Coef coefficients each, flat (a page can hold
// tens of thousands of leaves; one allocation per leaf was a tenth of the decode time).
struct PageLeaves {
  std::size_t ncoef = 1;
  std::vector<NodeBox> box;
  std::vector<double> coef;
  std::size_t size() const noexcept { return box.size(); }
  const double* coef_of(std::size_t i) const noexcept { return coef.data() + i * ncoef; }
  // Appends a leaf and returns where its coefficients go.
  double* add(const NodeBox& b) {
    box.push_back(b);
    coef.resize(coef.size() + ncoef);
    return coef.data() + coef.size() - ncoef;
  }
};

struct PageInput {
  NodeBox root_box;
  PageLeaves leaves;                  // every leaf inside the page (record and implicit)
  std::vector<uint8_t> structure;     // leaf bits then implicit leaf models (raw)
  double eps = 0;
  // Every leaf reproduces its samples exactly (set by the encoder: no lossy pruning); with an
  // exact codec the page then decodes without error and its error sum is skipped.
  bool leaves_exact = false;
};

struct PageOutput {
  std::vector<uint8_t> block;
  uint64_t retained = 0;
  SampleCodec codec = SampleCodec::raw;
  int interpolation = 0;  // predictive pages: the predictor used (1, 3; 4, 5 multi-axis), else 0
  int predictive_mode = 0;  // predictive pages: payload mode (1 range coder, 2 stored, 3 streams)
  // What a decoder reconstructs for the samples the page owns, against the original:
  // the sum of squared errors and the largest absolute error.
  long double sse = 0;
  double max_abs = 0;
};

struct SampleBlock {
  SampleCodec codec = SampleCodec::raw;
  std::vector<uint8_t> structure;  // inflated
  std::span<const uint8_t> payload;
  uint32_t retained = 0;
};
// The block's header layout depends on the file's format version (format-spec §7.2).
Status parse_sample_block(std::span<const uint8_t> block, int version, const DecodeLimits& limits, SampleBlock& out);
// The header alone (format-spec §7.2, both versions): its fields and its size in bytes. Checks
// only the header's own layout (reserved bytes, 32-bit fields), not the codec's value.
struct SampleBlockHeader {
  uint8_t codec = 0;
  uint64_t structure_stored = 0, structure_raw = 0, retained = 0;
  std::size_t size = 0;
};
Status read_sample_block_header(std::span<const uint8_t> block, int version, SampleBlockHeader& out);

// The page grid: the page root's samples (voxel: [lo, hi); cell: [lo, hi] closed).
OwnedRange page_grid_range(const BonGeometry& g, const NodeBox& root);

// Buffers reused from page to page: a page grid holds up to 2^18 samples and more, and fresh
// allocations of that size cost a fifth of the decode time in page faults and zero fills.
struct PageScratch {
  std::vector<uint8_t> known;  // 1 = the sample is given by a leaf model
  std::vector<uint8_t> raw;    // retained samples in raw layout
  std::vector<uint8_t> state;  // predictive codec context state
  std::vector<uint8_t> payload;  // decoder: a version 2 predictive payload made whole again
  Volume trial;                // encoder: the predictive candidate's grid
  Volume scaled;               // scaled codec: the page grid's integers
  std::vector<uint8_t> scaled_raw;  // encoder: their raw layout
};

// Format version 2 stores a predictive payload (predictive-codec.md §3) without the header
// fields the file already gives (mdt-format.md §7.3): Sample_Type (the file's), Eps (the
// file's Error_Bound as the codec stores it) and Coded_Count (the page's Retained_Count).
// The payload's Eps for a page of a file with this header and sample type.
double predictive_page_eps(const Header& h) noexcept;
// Drops the three fields; false if the payload's values are not the ones implied (the caller
// then keeps the page out of the predictive codec).
bool compact_predictive_payload(const Header& h, uint64_t retained, std::vector<uint8_t>& payload);
// The whole payload again, in `out`; corrupt_data / truncated if the compact header is cut off.
Status expand_predictive_payload(const Header& h, uint64_t retained, std::span<const uint8_t> compact,
                                 std::vector<uint8_t>& out);

// Makes `v` a volume of this type and these extents, reusing its storage when it already is
// one. The contents are unspecified (callers overwrite every sample).
Status reshape_volume(Volume& v, SampleType type, std::span<const uint64_t> dims);

class PageCoder {
 public:
  PageCoder(const BonGeometry& g, const Header& h, const Volume& original, const LeafEvaluator& eval)
      : g_(g), h_(h), v_(&original), eval_(eval) {}
  // Decoder-side constructor (no original volume).
  PageCoder(const BonGeometry& g, const Header& h, const LeafEvaluator& eval)
      : g_(g), h_(h), eval_(eval) {}

  CodecChoice choice = CodecChoice::auto_select;
  // When set, only this codec is tried (raw remains the fallback): the encoder's second,
  // unpruned candidate of a page tries just the codec that won the first.
  std::optional<SampleCodec> only;
  int zstd_level = 9, zlib_level = 6;
  int lzma_preset = 9;  // lossless pages: LZMA2 candidate preset (-1 = never try LZMA)
  bool prefer_zstd = true;
  Effort effort = Effort::best;
  Entropy entropy = Entropy::auto_select;
  // When non-zero, the predictive codec uses only this interpolation (1, 3, 4 or 5).
  int interp_hint = 0;
  // 1 or 3: the predictive codec uses only this payload mode (1 range coder, 3 streams);
  // anything else (0, or 2 = the first encode stored exactly) is no hint.
  int entropy_hint = 0;
  // With `only` = lzma on a lossy page (the encoder's exact LZMA2 candidate): LZMA2 runs only
  // where zstd -1 of the exact samples is under 1.4x this many bytes (0: never on lossy pages).
  std::size_t lzma_beat = 0;

  Status encode(const PageInput& in, PageOutput& out);
  // Rebuilds the page grid from leaves and the coded samples. grid is created here.
  // `grid` keeps its storage when it already has the page's extents; `scratch` (optional)
  // lends its buffers.
  Status decode(const NodeBox& root, const PageLeaves& leaves, const SampleBlock& sb,
                Volume& grid, PageScratch* scratch = nullptr) const;

 private:
  struct CodecPick {
    std::vector<uint8_t> bytes;  // the payload (empty for raw: the raw layout itself)
    SampleCodec codec = SampleCodec::raw;
    int interpolation = 0, pmode = 0;  // as in PageOutput
  };
  void search_codecs(SampleType type, double eps, std::optional<SampleCodec> only_opt, CodecChoice ch, Volume& grid,
                     const std::vector<uint8_t>& known, uint64_t unknown, const std::vector<uint8_t>& raw,
                     const std::array<uint64_t, kMaxDims>& gd, CodecPick& out);
  Status decode_samples(const Header& hh, SampleCodec codec, std::span<const uint8_t> payload, Volume& grid,
                        const std::vector<uint8_t>& known, uint64_t unknown, PageScratch& sc,
                        const std::array<uint64_t, kMaxDims>& gd) const;
  // Fills grid values of leaves and the known mask; returns number of unknown samples.
  uint64_t apply_leaves(const NodeBox& root, const PageLeaves& leaves, Volume& grid,
                        std::vector<uint8_t>& known) const;
  const BonGeometry& g_;
  const Header& h_;
  const Volume* v_ = nullptr;
  LeafEvaluator eval_;
  PageScratch scratch_;  // encoder buffers
  Volume grid_;          // encoder page grid
};

}  // namespace mdt::detail
