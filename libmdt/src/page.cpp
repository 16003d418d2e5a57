// One page's sample block (format-spec §7).
#include "internal/page.hpp"

#include "internal/context_codec.hpp"
#include "internal/rank_codec.hpp"
#include "internal/scaled_codec.hpp"

#include <bit>
#include <cmath>
#include <cstring>

#if __has_include("internal/predictive.hpp")
#include "internal/predictive.hpp"
#define MDT_HAVE_PREDICTIVE 1
#endif

namespace mdt::detail {

// The fast effort codes pages with at least this many unknown samples as symbol streams
// (predictive mode 3), smaller ones with the range coder (mode 1): below it the streams'
// rANS tables cost more than the adaptive coder's learning.
static constexpr uint64_t kStreamsMinSamples = uint64_t{1} << 16;
// The balanced effort keeps a symbol-stream payload unless the range coder's is smaller by
// more than this factor (embryo 0.1 sigma: 0.3 % more bytes, much faster decodes).
static constexpr double kBalancedStreamSlack = 1.03;
// balanced keeps a multi-axis predictive payload only where it is this much smaller.
static constexpr double kBalancedMultiSlack = 1.03;
// The fast effort keeps a context-codec page only if at most 1 in this many retained samples
// is coded as a new value (decoded with about 8 adaptive binary decisions each, against one or
// two for a neighbour hit). Tissue label maps: under 1 in 20 on every page.
static constexpr uint64_t kContextFastNewShare = 16;

// balanced codes a page with LZMA2 at the asked preset only where LZMA2 at preset 1 (a
// probe, about 8x faster, kept where it wins) comes within this factor of the page's best so
// far. Over every page of the shared volumes and the generated mandelbrot256 and
// marschner-lobb64, lossless: preset 9 was at most 1.23x smaller than preset 1, and on no page
// where preset 9 won was the probe 1.15x or more the best (embryo's were at most 1.12x), so
// at 1.15 no file grew while 42 % of embryo's samples, every mandelbrot page and 84-100 % of
// the small scans' skipped the full LZMA2 encode.
static constexpr double kLzmaProbeSlack = 1.15;
static constexpr int kLzmaProbePreset = 1;

static_assert(std::endian::native == std::endian::little, "mdt assumes a little-endian host");

OwnedRange page_grid_range(const BonGeometry& g, const NodeBox& root) {
  std::array<bool, kMaxDims> closed{};
  closed.fill(true);
  return owned_samples(g, root, &closed);
}

Status read_sample_block_header(std::span<const uint8_t> block, int version, SampleBlockHeader& out) {
  ByteReader r(block);
  out.codec = r.u8();
  if (version >= 2) {
    // Version 2: the codec byte, then three varints.
    if (!r.ok()) return {Error::truncated, "sample block is empty"};
    out.structure_stored = r.varint();
    out.structure_raw = r.varint();
    out.retained = r.varint();
    if (!r.ok()) return {Error::truncated, "sample block header is cut off or malformed"};
    if (out.structure_stored > UINT32_MAX || out.structure_raw > UINT32_MAX || out.retained > UINT32_MAX)
      return {Error::corrupt_data, "sample block header field exceeds 32 bits"};
  } else {
    const uint8_t flags = r.u8();
    const uint16_t reserved = r.u16();
    out.structure_stored = r.u32();
    out.structure_raw = r.u32();
    out.retained = r.u32();
    if (!r.ok()) return {Error::truncated, "sample block is shorter than its 16-byte header"};
    if (flags != 0 || reserved != 0) return {Error::reserved_bits, "reserved sample block bits are set"};
  }
  out.size = r.pos();
  return Status::ok();
}

Status parse_sample_block(std::span<const uint8_t> block, int version, const DecodeLimits& limits, SampleBlock& out) {
  SampleBlockHeader hd;
  MDT_RETURN_IF_ERROR(read_sample_block_header(block, version, hd));
  const uint8_t codec = hd.codec;
  const uint64_t struct_stored = hd.structure_stored, struct_raw = hd.structure_raw, retained = hd.retained;
  ByteReader r(block);
  r.take(hd.size);
  out.retained = static_cast<uint32_t>(retained);
  if (codec > kSampleCodecMax) return {Error::corrupt_data, "unknown sample codec " + std::to_string(codec)};
  if (struct_raw > limits.max_page_bytes)
    return {Error::limit_exceeded, "page structure of " + std::to_string(struct_raw) + " bytes exceeds the limit"};
  auto s = r.take(struct_stored);
  if (!r.ok()) return {Error::truncated, "page structure extends past its block"};
  out.codec = static_cast<SampleCodec>(codec);
  out.structure.clear();
  if (struct_raw > 0) MDT_RETURN_IF_ERROR(zlib_inflate(s, struct_raw, out.structure));
  else if (struct_stored != 0) return {Error::corrupt_data, "empty page structure has stored bytes"};
  out.payload = block.subspan(r.pos());
  return Status::ok();
}

double predictive_page_eps(const Header& h) noexcept {
  double e = h.eps;
  if (!(e > 0)) e = 0;
  if (e > 1e300) e = 1e300;
  if (!is_float(h.type)) e = std::floor(e);
  return e;
}

// predictive-codec.md §3: Version, Mode, Sample_Type, Flags, Eps (8), Alpha_Code, Beta_Code,
// Coded_Count (varint), then the sections. The compact form: Version, Mode, Flags,
// Alpha_Code, Beta_Code, then the sections.
bool compact_predictive_payload(const Header& h, uint64_t retained, std::vector<uint8_t>& payload) {
  ByteReader r(payload);
  const uint8_t version = r.u8(), mode = r.u8(), type = r.u8(), flags = r.u8();
  const double eps = r.f64();
  const uint8_t alpha = r.u8(), beta = r.u8();
  const uint64_t coded = r.varint();
  if (!r.ok() || type != static_cast<uint8_t>(h.type) || coded != retained) return false;
  const double want = predictive_page_eps(h);
  if (std::memcmp(&eps, &want, 8) != 0) return false;
  std::vector<uint8_t> out{version, mode, flags, alpha, beta};
  out.insert(out.end(), payload.begin() + static_cast<std::ptrdiff_t>(r.pos()), payload.end());
  payload = std::move(out);
  return true;
}

Status expand_predictive_payload(const Header& h, uint64_t retained, std::span<const uint8_t> compact,
                                 std::vector<uint8_t>& out) {
  if (compact.size() < 5) return {Error::truncated, "predictive payload is shorter than its 5-byte header"};
  ByteWriter w;
  w.bytes().swap(out);  // reuse the caller's buffer from page to page
  w.bytes().clear();
  w.bytes().reserve(24 + compact.size());
  w.raw(compact.data(), 2);  // Version, Mode
  w.u8(static_cast<uint8_t>(h.type));
  w.u8(compact[2]);  // Flags
  w.f64(predictive_page_eps(h));
  w.raw(compact.data() + 3, 2);  // Alpha_Code, Beta_Code
  w.varint(retained);
  w.raw(compact.data() + 5, compact.size() - 5);
  out.swap(w.bytes());
  return Status::ok();
}

// The retained samples in page-grid raster order: the raw layout of codecs 0-2 and 4.
static void raw_view(const Volume& grid, const std::vector<uint8_t>& known, std::size_t ss, uint64_t unknown,
                     std::vector<uint8_t>& raw) {
  raw.resize(unknown * ss);
  const uint64_t n = grid.sample_count();
  if (unknown == n) {  // no leaves: the whole grid
    std::memcpy(raw.data(), grid.data(), n * ss);
    return;
  }
  // Branch-free: every sample is stored, the cursor advances past retained ones only (one
  // slot of slack at the end).
  raw.resize((unknown + 1) * ss);
  const uint8_t* kn = known.data();  // a local: byte stores through w may alias the vector
  auto gather = [&]<class U>() {
    const U* g = reinterpret_cast<const U*>(grid.data());
    U* w = reinterpret_cast<U*>(raw.data());
    for (uint64_t i = 0; i < n; ++i) {
      *w = g[i];
      w += kn[i] == 0;
    }
  };
  switch (ss) {
    case 1: gather.template operator()<uint8_t>(); break;
    case 2: gather.template operator()<uint16_t>(); break;
    case 4: gather.template operator()<uint32_t>(); break;
    default: gather.template operator()<uint64_t>(); break;
  }
  raw.resize(unknown * ss);
}

Status reshape_volume(Volume& v, SampleType type, std::span<const uint64_t> dims) {
  if (v.type() == type && v.dims().size() == dims.size() && std::equal(dims.begin(), dims.end(), v.dims().begin()) &&
      v.byte_size() > 0)
    return Status::ok();
  auto gv = Volume::create(type, dims);
  if (!gv) return gv.status();
  v = std::move(gv.value());
  return Status::ok();
}

// Puts the exact retained samples (raw layout) into the page grid: in the encoder when a
// plain codec won after the predictor had rewritten them with their lossy reconstruction.
// Also the decoder's scatter of a plain codec's samples.
static void restore_raw(Volume& grid, const std::vector<uint8_t>& known, std::span<const uint8_t> raw,
                        std::size_t ss) {
  const uint64_t n = grid.sample_count();
  const uint64_t retained = raw.size() / ss;
  if (retained == 0) return;
  if (retained == n) {  // no leaves: the whole grid
    std::memcpy(grid.data(), raw.data(), n * ss);
    return;
  }
  // Branch-free: a select per sample, the cursor advancing past retained ones only and
  // clamped to the last retained sample.
  auto scatter = [&]<class U>() {
    U* g = reinterpret_cast<U*>(grid.data());
    const uint8_t* r = raw.data();
    uint64_t j = 0;
    for (uint64_t i = 0; i < n; ++i) {
      U x;
      std::memcpy(&x, r + std::min(j, retained - 1) * sizeof(U), sizeof(U));
      const bool keep = known[i] != 0;
      g[i] = keep ? g[i] : x;
      j += keep ? 0 : 1;
    }
  };
  switch (ss) {
    case 1: scatter.template operator()<uint8_t>(); break;
    case 2: scatter.template operator()<uint16_t>(); break;
    case 4: scatter.template operator()<uint32_t>(); break;
    default: scatter.template operator()<uint64_t>(); break;
  }
}

// Sets n samples of a row to a leaf's constant and marks them known.
template <class T>
static inline void fill_known_row(T* g, uint8_t* kn, uint64_t off, uint64_t n, T c) {
  if (n <= 8) {  // most leaves are small: no library call per short row
    for (uint64_t x = 0; x < n; ++x) { g[off + x] = c; kn[off + x] = 1; }
  } else {
    std::fill(g + off, g + off + n, c);
    std::memset(kn + off, 1, n);
  }
}

uint64_t PageCoder::apply_leaves(const NodeBox& root, const PageLeaves& leaves, Volume& grid,
                                 std::vector<uint8_t>& known) const {
  const int k = g_.rank();
  const OwnedRange pr = page_grid_range(g_, root);
  std::array<uint64_t, kMaxDims> origin{}, gd{};
  for (int j = 0; j < k; ++j) { origin[j] = pr.lo[j]; gd[j] = pr.hi[j] - pr.lo[j]; }
  const Strides gs = make_strides(gd.data(), k);
  known.assign(grid.sample_count(), 0);
  uint8_t* kn = known.data();
  if (eval_.ncoef == 1 && k == 3 && g_.convention() == Convention::voxel) {
    // Constant 3-D voxel leaves (most pages): one typed loop; a voxel leaf owns its box.
    // Everything the loops read is copied to locals first: the byte stores may alias memory,
    // so the compiler would otherwise reload the box, origin and strides after each one.
    dispatch_type(h_.type, [&]<class T>() {
      T* g = grid.as<T>();
      const uint64_t o0 = origin[0], o1 = origin[1], o2 = origin[2], s1 = gs[1], s2 = gs[2];
      const NodeBox* boxes = leaves.box.data();
      const double* coef = leaves.coef.data();
      const std::size_t count = leaves.size(), stride = leaves.ncoef;
      for (std::size_t i = 0; i < count; ++i) {
        const NodeBox box = boxes[i];
        const T c = quantize_to<T>(coef[i * stride]);  // out_type is the sample type T
        const uint64_t n = box.hi[0] - box.lo[0], ny = box.hi[1] - box.lo[1], nz = box.hi[2] - box.lo[2];
        uint64_t plane = (box.lo[0] - o0) + (box.lo[1] - o1) * s1 + (box.lo[2] - o2) * s2;
        for (uint64_t z = 0; z < nz; ++z, plane += s2) {
          uint64_t off = plane;
          for (uint64_t y = 0; y < ny; ++y, off += s1) fill_known_row(g, kn, off, n, c);
        }
      }
    });
  } else {
    for (std::size_t i = 0; i < leaves.size(); ++i) {
      const NodeBox& box = leaves.box[i];
      std::array<bool, kMaxDims> closed{};
      for (int j = 0; j < k; ++j) closed[j] = box.hi[j] == root.hi[j];
      const OwnedRange r = owned_samples(g_, box, &closed);
      const double* coef = leaves.coef_of(i);
      if (eval_.ncoef == 1) {  // constant: fill and mark in one pass over the rows
        dispatch_type(h_.type, [&]<class T>() {
          const T c = quantize_to<T>(coef[0]);
          T* g = grid.as<T>();
          for_each_row(r, k, origin, gs, [&](const std::array<uint64_t, kMaxDims>&, uint64_t off, uint64_t n) {
            fill_known_row(g, kn, off, n, c);
          });
        });
        continue;
      }
      dispatch_type(h_.type, [&]<class T>() { fill_leaf<T>(grid.as<T>(), r, k, origin, gs, eval_, coef, box); });
      for_each_row(r, k, origin, gs, [&](const std::array<uint64_t, kMaxDims>&, uint64_t off, uint64_t n) {
        std::memset(kn + off, 1, n);
      });
    }
  }
  uint64_t unknown = 0;
  for (uint8_t m : known) unknown += m == 0;
  return unknown;
}

// The codec search of one page grid of `type` (the page's own, or a scaled page's integers):
// the smallest candidate into `out` (raw: none beat the raw layout). A lossy predictive winner
// leaves its reconstruction in `grid`.
void PageCoder::search_codecs(SampleType type, double eps, std::optional<SampleCodec> only_opt, CodecChoice ch,
                              Volume& grid, const std::vector<uint8_t>& known, uint64_t unknown,
                              const std::vector<uint8_t>& raw, const std::array<uint64_t, kMaxDims>& gd,
                              CodecPick& out) {
  // The optional as a plain value: tests like `!only_c || *only_c == c` then read no
  // indeterminate byte (a disengaged optional's payload; memcheck saw branches on it).
  struct OnlyCodec {
    int v = -1;
    explicit operator bool() const noexcept { return v >= 0; }
    SampleCodec operator*() const noexcept { return static_cast<SampleCodec>(v); }
  };
  const OnlyCodec only_c{only_opt ? static_cast<int>(*only_opt) : -1};
  const int k = g_.rank();
  const std::size_t ss = sample_size(type);
  // Exactly coded pages: no error, or integers with a bound below 1.
  const bool is_int = type != SampleType::f32 && type != SampleType::f64;
  const bool exact = eps == 0 || (is_int && eps < 1);
  const bool searching = effort != Effort::best;  // cheaper candidate search (Effort)
  std::vector<uint8_t> chosen;  // the winner's bytes; raw (the start) is `raw` itself
  SampleCodec codec = SampleCodec::raw;
  auto chosen_size = [&] { return codec == SampleCodec::raw ? raw.size() : chosen.size(); };
  auto offer = [&](std::vector<uint8_t>&& bytes, SampleCodec c) {
    if (bytes.empty() || bytes.size() >= chosen_size()) return false;
    chosen = std::move(bytes);
    codec = c;
    return true;
  };
  const bool want_lz = !only_c || *only_c == SampleCodec::zstd || *only_c == SampleCodec::zlib;
  auto plain_at = [&](int zstd_lvl) {
    return prefer_zstd ? zstd_compress(raw, zstd_lvl) : zlib_deflate(raw, zlib_level);
  };
  const SampleCodec lz_codec = prefer_zstd ? SampleCodec::zstd : SampleCodec::zlib;
  const std::array<uint64_t, kMaxDims> gd64 = gd;
  const std::span<const uint64_t> gdims(gd64.data(), static_cast<std::size_t>(k));
  // CodecChoice::context: the context codec wherever it applies, nothing else tried there.
  const bool context_ok = unknown > 0 && exact && is_int && (!only_c || *only_c == SampleCodec::context);
  if (context_ok && ch == CodecChoice::context) {
    std::vector<uint8_t> c = context_encode(type, gdims, grid.data(), known.data(), unknown);
    if (!c.empty()) {
      chosen = std::move(c);
      codec = SampleCodec::context;
    }
  }
  bool search = codec == SampleCodec::raw;
  // fast tries the context codec first: where it spends under 1 bit per sample (label maps)
  // nothing else could save more than that, and the predictor is not tried.
  const bool context_first = search && context_ok && ch == CodecChoice::auto_select && effort == Effort::fast;
  if (context_first &&
      offer(context_encode(type, gdims, grid.data(), known.data(), unknown, nullptr, unknown / kContextFastNewShare),
            SampleCodec::context) &&
      chosen.size() * 8 < unknown)
    search = false;
  // Lossy integer pages (a bound of 1 or more) code with the context codec only when the
  // encoder asks for it (its exact candidate, encode.cpp): it stores the samples exactly, which
  // meets every bound. With fast's budget of new values, so that it gives up early on scans.
  if (search && unknown > 0 && !exact && is_int && only_c && *only_c == SampleCodec::context)
    offer(context_encode(type, gdims, grid.data(), known.data(), unknown, nullptr, unknown / kContextFastNewShare),
          SampleCodec::context);
  // best tries plain first (the predictor must beat it); the cheaper efforts try the
  // predictor first and plain only when a fast probe says it may win.
  if (search && unknown > 0 && want_lz && !searching) offer(plain_at(zstd_level), lz_codec);
  std::size_t predictive_size = 0;
  int interpolation = 0, pmode = 0;
#ifdef MDT_HAVE_PREDICTIVE
  if (search && unknown > 0 && ch != CodecChoice::plain && (!only_c || *only_c == SampleCodec::predictive)) {
    // The predictor rewrites lossy samples with their reconstruction: it works on a copy
    // (reusing the previous page's storage), except exactly coded integers, which stay as they are.
    const bool keeps_input = is_int && exact;
    Volume& pgrid = keeps_input ? grid : scratch_.trial;
    if (!keeps_input) pgrid = grid;
    std::array<uint32_t, kMaxDims> d32{};
    for (int j = 0; j < k; ++j) d32[j] = static_cast<uint32_t>(gd[j]);
    PredictiveParams pp;
    // Entropy back end: mode 3 (symbol streams) decodes two to three times faster than mode 1
    // (range coder) and is about as small on large noisy pages, but loses on small or very
    // compressible ones. fast guesses by page size, balanced and best code both (balanced
    // prefers the streams within kBalancedStreamSlack); a hint repeats the first encode's mode.
    if (entropy == Entropy::range) pp.entropy = 0;
    else if (entropy == Entropy::streams) pp.entropy = 1;
    else if (entropy_hint == 1 || entropy_hint == 3) pp.entropy = entropy_hint == 3 ? 1 : 0;
    else if (effort == Effort::fast) pp.entropy = unknown >= kStreamsMinSamples ? 3 : 0;
    else pp.entropy = 2;
    if (effort == Effort::balanced) pp.stream_slack = kBalancedStreamSlack;
    // The multi-axis order decodes about half as fast: balanced keeps it where it saves more
    // than kBalancedMultiSlack, and the decode-oriented setting (streams forced) never tries it.
    if (effort == Effort::balanced) pp.multi_slack = kBalancedMultiSlack;
    // best: both multi-axis stencils. The classic winner's stencil is a good guess, but with
    // balanced's slacks the classic winner can differ, and best's page must not be the larger.
    // (At the automatic page height the two may still choose different heights.)
    pp.try_multi_both_stencils = effort == Effort::best;
    if (entropy == Entropy::streams) pp.try_multi = false;
    if (interp_hint != 0) {
      pp.interpolation = interp_hint;
      pp.try_both_interpolations = false;
      pp.try_multi = false;
    } else if (effort == Effort::fast) {
      pp.interpolation = 0;
      pp.try_multi = false;
    }
    // Order-1 rANS of a symbol stream only where its entropy gain can pay for its tables
    // (order1_may_pay): the order-1 table build was 15 % of a default encode (HeadMRVolume), and
    // the screen turned down no section that would have won on any shared or generated volume
    // at 0, 0.01 and 0.1 sigma (files byte-identical; CPU 3-35 % less). best still tries it always.
    pp.screen_order1 = effort != Effort::best;
    // And the symbol streams only on the stencils after the first if they came within 1.15x of
    // the range coder there (the same files again, 0.79x the CPU time with the screen above).
    pp.screen_streams = effort != Effort::best;
    const bool lossless_float = !is_int && eps == 0;
    // The stored fallback (zstd of the exact samples) duplicates the plain candidates below;
    // for lossless floats it is zstd -19, which LZMA2 (when on) supersedes. With the predictive
    // codec forced neither follows, and the fallback is what keeps an unpredictable page small.
    const bool plain_follows = ch != CodecChoice::predictive;
    if (effort == Effort::fast ||
        (searching && plain_follows && (!exact || (lossless_float && lzma_preset >= 0))))
      pp.try_stored_fallback = false;
    std::vector<uint8_t> p = predictive_encode(type, std::span<const uint32_t>(d32.data(), static_cast<std::size_t>(k)),
                                               pgrid.data(), known.data(), eps, pp, &scratch_.state, unknown);
    predictive_size = p.size();
    if (auto info = predictive_peek(p); info) {
      pmode = info->mode;
      if (info->mode == 1 || info->mode == 3) interpolation = info->multi ? (info->interpolation == 3 ? 5 : 4) : info->interpolation;
    }
    const bool forced = ch == CodecChoice::predictive;
    if (forced || offer(std::move(p), SampleCodec::predictive)) {
      if (forced) { chosen = std::move(p); codec = SampleCodec::predictive; }
      if (!keeps_input) std::swap(grid, pgrid);
    } else {
      interpolation = 0;
      pmode = 0;
    }
  }
#endif
  // An exact codec that beats the predictor puts the exact samples back into the grid.
  auto offer_exact = [&](std::vector<uint8_t>&& bytes, SampleCodec c) {
    const bool was_pred = codec == SampleCodec::predictive;
    if (!offer(std::move(bytes), c)) return;
    if (was_pred) restore_raw(grid, known, raw, ss);
    interpolation = 0;
    pmode = 0;
  };
  if (search && unknown > 0 && want_lz && searching && ch != CodecChoice::predictive) {
    std::vector<uint8_t> probe = prefer_zstd ? zstd_compress(raw, 1) : std::vector<uint8_t>{};
    const bool close = probe.empty() || predictive_size == 0 ||
                       static_cast<double>(probe.size()) < 1.25 * static_cast<double>(chosen_size());
    if (effort == Effort::fast || !close) offer_exact(std::move(probe), lz_codec);
    else offer_exact(plain_at(zstd_level), lz_codec);
  }
  // The encoder's exact LZMA2 candidate of a lossy page (lzma_beat): LZMA2, about 2 MB/s,
  // only where zstd -1 of the exact samples is under 1.4x the page to beat (on bolt at
  // 0.02 sigma every page LZMA2 won had a ratio under 1.35; LZMA2 beats zstd -1 by 20-35 %
  // where it wins).
  const bool lossy_lzma = search && unknown > 0 && !exact && only_c && *only_c == SampleCodec::lzma && lzma_beat > 0 &&
                          static_cast<double>(zstd_compress(raw, 1).size()) < 1.4 * static_cast<double>(lzma_beat);
  // Exact integer pages of at most 256 distinct values (label maps, segmentations) also try
  // the context codec: a fast raster pass that codes "equal to which neighbour", about half
  // the size of LZMA2 on tissue label maps. (fast tried it above, keeping it only where few
  // samples are new values, label maps: under 5 %, whose decodes stay fast; on noisy scans,
  // embryo: 12-75 % new, it would halve the decode speed.)
  // Exactly coded pages also try LZMA2: its longer matches and literal modelling beat zstd by
  // 10-25 % on piecewise-constant and mirror-symmetric volumes, and the predictor on some
  // lossless floats. It is the slowest candidate (about 2 MB/s), so lossy pages try it only
  // as the encoder's exact candidate (lossy_lzma).
  // The decode-oriented setting (Entropy::streams) keeps fast's budget: the context codec
  // only where few samples are new values, so noisy scans keep their fast predictive decodes.
  if (search && context_ok && ch == CodecChoice::auto_select && !context_first)
    offer_exact(context_encode(type, gdims, grid.data(), known.data(), unknown, nullptr,
                               entropy == Entropy::streams ? unknown / kContextFastNewShare : UINT64_MAX),
                SampleCodec::context);
  if (search && unknown > 0 && (exact || lossy_lzma) && lzma_preset >= 0 && effort != Effort::fast && ch != CodecChoice::predictive &&
      (!only_c || *only_c == SampleCodec::lzma)) {
    // A preset 1 probe first (kept if it wins); balanced codes the asked preset only where the
    // probe comes close enough to the best so far that it may win. best always does, and tries
    // the probe too, so that its page is never the larger.
    bool full = true;
    if (lzma_preset > kLzmaProbePreset) {
      std::vector<uint8_t> probe = lzma_compress(raw, ss, kLzmaProbePreset);
      full = effort == Effort::best ||
             (!probe.empty() && static_cast<double>(probe.size()) < kLzmaProbeSlack * static_cast<double>(chosen_size()));
      offer_exact(std::move(probe), SampleCodec::lzma);
    }
    if (full) offer_exact(lzma_compress(raw, ss, lzma_preset), SampleCodec::lzma);
    // best: where LZMA2 wins, its other literal-context and match-length settings too (0.3-2 %
    // of such pages: embryo's six LZMA2 pages make the file 0.55 % smaller; each costs one more
    // LZMA2 encode, the slowest candidate: balanced would take 1.5x as long on embryo).
    for (int var = 1; effort == Effort::best && codec == SampleCodec::lzma && var <= lzma_variants(ss); ++var)
      offer_exact(lzma_compress(raw, ss, lzma_preset, var), SampleCodec::lzma);
  }
  // Float pages of few distinct values (floats written from decimal text, or converted from
  // integers) also try the rank codec: each sample's index in the page's sorted palette of bit
  // patterns, through zstd and LZMA2 (zstd only at fast or without LZMA2). hydrogen, lossless:
  // LZMA2 of the floats 78,707 B, ranks 68,546 B. Lossy pages too (not at fast): their exact
  // samples meet any bound, and a bound must not make the file larger than lossless does (hydrogen
  // rounded to 2 decimals, f64: 6,140 B lossless, 20,349 B at 0.001 sigma before).
  if (search && unknown > 0 && !is_int && (eps == 0 || effort != Effort::fast) &&
      ch != CodecChoice::predictive && (!only_c || *only_c == SampleCodec::rank)) {
    const std::vector<uint64_t> pal = rank_palette(type, raw, unknown);
    if (!pal.empty()) {
      const RankBody body = rank_body(type, raw, unknown, pal);
      offer_exact(rank_encode(body, static_cast<uint8_t>(SampleCodec::zstd), zstd_level), SampleCodec::rank);
      if (lzma_preset >= 0 && effort != Effort::fast) {
        constexpr uint8_t kLzma = static_cast<uint8_t>(SampleCodec::lzma);
        offer_exact(rank_encode(body, kLzma, lzma_preset), SampleCodec::rank);
        for (int var = 1; effort == Effort::best && codec == SampleCodec::rank && var <= lzma_variants(body.index_width); ++var)
          offer_exact(rank_encode(body, kLzma, lzma_preset, var), SampleCodec::rank);
      }
    }
  }
  out.bytes = std::move(chosen);
  out.codec = codec;
  out.interpolation = interpolation;
  out.pmode = pmode;
}

Status PageCoder::encode(const PageInput& in, PageOutput& out) {
  const int k = g_.rank();
  const OwnedRange pr = page_grid_range(g_, in.root_box);
  std::array<uint64_t, kMaxDims> origin{}, gd{};
  for (int j = 0; j < k; ++j) { origin[j] = pr.lo[j]; gd[j] = pr.hi[j] - pr.lo[j]; }
  MDT_RETURN_IF_ERROR(reshape_volume(grid_, h_.type, std::span<const uint64_t>(gd.data(), static_cast<std::size_t>(k))));
  Volume& grid = grid_;
  const Strides gs = make_strides(gd.data(), k);
  const Strides vs = make_strides(v_->dims().data(), k);
  const std::size_t ss = sample_size(h_.type);
  // Copy the original samples of the page.
  for_each_row(pr, k, origin, gs, [&](const std::array<uint64_t, kMaxDims>& c, uint64_t off, uint64_t n) {
    uint64_t vo = 0;
    for (int j = 0; j < k; ++j) vo += c[j] * vs[j];
    std::memcpy(grid.data() + off * ss, v_->data() + vo * ss, n * ss);
  });
  std::vector<uint8_t>& known = scratch_.known;
  const uint64_t unknown = apply_leaves(in.root_box, in.leaves, grid, known);

  const bool is_int = !is_float(h_.type);
  const bool exact = in.eps == 0 || (is_int && in.eps < 1);
  std::vector<uint8_t>& raw = scratch_.raw;  // the raw layout, input of every plain codec and of LZMA2
  raw.clear();
  if (unknown > 0) raw_view(grid, known, ss, unknown, raw);
  // Float pages whose retained samples are all whole multiples of one step (integer scans
  // stored as floats, text with a fixed number of decimals) also try the scaled codec: the
  // integers k, exact, through the integer codecs. neghip converted to f32, lossless: 68,223
  // bytes rank-coded, 44,483 scaled (43,982 as u8). Coded first, while `grid` still holds the exact samples
  // (a lossy predictive candidate rewrites them).
  const bool scaled_only = only && *only == SampleCodec::scaled;
  std::vector<uint8_t> scaled;
  SampleType scaled_inner = SampleType::u8;  // the integers' type, when `scaled` is not empty
  // Only in the automatic choice (`plain` keeps the general-purpose codecs, `predictive` the
  // predictor), and on a lossy page only where the bound is below the step (where the float
  // quantizer's bins are at least a step wide, exact integers rarely win).
  if (!is_int && unknown > 0 && h_.version >= 2 && (choice == CodecChoice::auto_select || choice == CodecChoice::context) &&
      (!only || scaled_only)) {
    const std::optional<ScaledStep> st = find_scaled_step(h_.type, raw, unknown);
    if (st && (in.eps == 0 || in.eps < st->scale / st->divisor)) {
      Volume& ig = scratch_.scaled;
      MDT_RETURN_IF_ERROR(reshape_volume(ig, st->inner, std::span<const uint64_t>(gd.data(), static_cast<std::size_t>(k))));
      scaled_to_integers(h_.type, grid, *st, ig);
      std::vector<uint8_t>& iraw = scratch_.scaled_raw;
      raw_view(ig, known, sample_size(st->inner), unknown, iraw);
      CodecPick ip;
      search_codecs(st->inner, 0, std::nullopt, CodecChoice::auto_select, ig, known, unknown, iraw, gd, ip);
      Header hi = h_;
      hi.type = st->inner;
      hi.eps = 0;
      if (ip.codec != SampleCodec::predictive || compact_predictive_payload(hi, unknown, ip.bytes)) {
        const std::vector<uint8_t>& ipay = ip.codec == SampleCodec::raw ? iraw : ip.bytes;
        write_scaled_head(*st, static_cast<uint8_t>(ip.codec), scaled);
        scaled.insert(scaled.end(), ipay.begin(), ipay.end());
        scaled_inner = st->inner;
      }
    }
  }
  CodecPick pick;
  // fast: a page of whole multiples that fit 8 or 16 bits skips the float codecs (on embryo as
  // f32 they made the lossless encode 7x slower than the u8 volume's, to win 6 of 64 pages by a
  // few percent: the rank codec's sort, mostly). Wider integers keep them: fast's integer
  // codecs code them worse than the rank codec's indices (hydrogen, multiples of 10^-6 as u32:
  // 150,146 bytes, rank and zstd 104,403).
  const bool fast_skip = effort == Effort::fast && !scaled.empty() && sample_size(scaled_inner) <= 2;
  if (!scaled_only && !fast_skip) search_codecs(h_.type, in.eps, only, choice, grid, known, unknown, raw, gd, pick);
  if (!scaled.empty() && scaled.size() < (pick.codec == SampleCodec::raw ? raw.size() : pick.bytes.size())) {
    if (pick.codec == SampleCodec::predictive) restore_raw(grid, known, raw, ss);  // exact samples back
    pick.bytes = std::move(scaled);
    pick.codec = SampleCodec::scaled;
    pick.interpolation = 0;
    pick.pmode = 0;
  }
  std::vector<uint8_t> chosen = std::move(pick.bytes);
  const SampleCodec codec = pick.codec;
  const int interpolation = pick.interpolation, pmode = pick.pmode;
  // What the decoder reconstructs for the samples this page owns globally (it copies these
  // rows of the page grid), against the original.
  const OwnedRange own = owned_samples(g_, in.root_box);
  // Exactly coded pages whose leaves are exact decode without error.
  ErrorSum err;
  if (!(exact && in.leaves_exact)) dispatch_type(h_.type, [&]<class T>() {
    const T* gp = grid.as<T>();
    const T* vp = v_->as<T>();
    for_each_row(own, k, origin, gs, [&](const std::array<uint64_t, kMaxDims>& c, uint64_t off, uint64_t n) {
      uint64_t vo = 0;
      for (int j = 0; j < k; ++j) vo += c[j] * vs[j];
      err.add(gp + off, vp + vo, n);
    });
  });

  ByteWriter b;
  std::vector<uint8_t> st;
  if (!in.structure.empty()) st = zlib_deflate(in.structure, block_zlib_level(in.structure.size(), effort == Effort::fast));
  b.u8(static_cast<uint8_t>(codec));
  if (h_.version >= 2) {
    b.varint(st.size());
    b.varint(in.structure.size());
    b.varint(unknown);
  } else {
    b.u8(0);
    b.u16(0);
    b.u32(static_cast<uint32_t>(st.size()));
    b.u32(static_cast<uint32_t>(in.structure.size()));
    b.u32(static_cast<uint32_t>(unknown));
  }
  b.raw(st.data(), st.size());
  if (codec == SampleCodec::predictive && h_.version >= 2 && !compact_predictive_payload(h_, unknown, chosen))
    return {Error::bound_violated, "predictive payload header disagrees with the file header (a bug)"};
  const std::vector<uint8_t>& payload = codec == SampleCodec::raw ? raw : chosen;
  b.raw(payload.data(), payload.size());
  out.block = std::move(b.bytes());
  out.retained = unknown;
  out.predictive_mode = pmode;
  out.codec = codec;
  out.interpolation = interpolation;
  out.sse = err.sse();
  out.max_abs = err.max_abs();
  return Status::ok();
}

Status PageCoder::decode(const NodeBox& root, const PageLeaves& leaves, const SampleBlock& sb,
                         Volume& grid, PageScratch* scratch) const {
  const int k = g_.rank();
  const OwnedRange pr = page_grid_range(g_, root);
  std::array<uint64_t, kMaxDims> gd{};
  for (int j = 0; j < k; ++j) gd[j] = pr.hi[j] - pr.lo[j];
  // Every sample is written below: by a leaf model (known) or by the sample codec.
  MDT_RETURN_IF_ERROR(reshape_volume(grid, h_.type, std::span<const uint64_t>(gd.data(), static_cast<std::size_t>(k))));
  PageScratch local;
  PageScratch& sc = scratch ? *scratch : local;
  std::vector<uint8_t>& known = sc.known;
  const uint64_t unknown = apply_leaves(root, leaves, grid, known);
  if (unknown != sb.retained)
    return {Error::corrupt_data, "page declares " + std::to_string(sb.retained) + " retained samples, structure implies " +
                                     std::to_string(unknown)};
  if (sb.codec != SampleCodec::scaled) return decode_samples(h_, sb.codec, sb.payload, grid, known, unknown, sc, gd);
  // The scaled codec (format-spec §7.6): integers through an integer codec, then T(k * scale / divisor).
  if (h_.version < 2) return {Error::corrupt_data, "scaled sample codec in a version 1 file"};
  if (!is_float(h_.type)) return {Error::corrupt_data, "scaled sample codec in a file of integer samples"};
  if (unknown == 0) return {Error::corrupt_data, "scaled sample codec in a page with no retained sample"};
  const std::optional<ScaledHead> head = read_scaled_head(sb.payload);
  if (!head) return {Error::truncated, "scaled page payload is shorter than its 18-byte head"};
  const ScaledStep& st = head->step;
  const uint8_t inner_codec = head->inner_codec;
  if (!scaled_inner_type_ok(head->inner_type))
    return {Error::corrupt_data, "scaled page: inner type " + std::to_string(head->inner_type) +
                                     " is not an integer type of 8 to 32 bits"};
  if (!(std::isfinite(st.scale) && st.scale > 0)) return {Error::corrupt_data, "scaled page: the scale is not a positive finite number"};
  if (!(std::isfinite(st.divisor) && st.divisor > 0))
    return {Error::corrupt_data, "scaled page: the divisor is not a positive finite number"};
  const auto ic = static_cast<SampleCodec>(inner_codec);
  if (inner_codec > kSampleCodecMax || ic == SampleCodec::rank || ic == SampleCodec::scaled)
    return {Error::corrupt_data, "scaled page: inner codec " + std::to_string(inner_codec) + " is not an integer codec"};
  Header hi = h_;
  hi.type = st.inner;
  hi.eps = 0;
  Volume& ig = sc.scaled;
  MDT_RETURN_IF_ERROR(reshape_volume(ig, hi.type, std::span<const uint64_t>(gd.data(), static_cast<std::size_t>(k))));
  scaled_to_integers(h_.type, grid, st, ig, &known);
  MDT_RETURN_IF_ERROR(decode_samples(hi, ic, sb.payload.subspan(kScaledHeadBytes), ig, known, unknown, sc, gd));
  return scaled_from_integers(ig, st, known, grid);
}

// One codec's samples into `grid`, a page grid of hh.type with `known` already filled.
Status PageCoder::decode_samples(const Header& hh, SampleCodec codec, std::span<const uint8_t> payload_in, Volume& grid,
                                 const std::vector<uint8_t>& known, uint64_t unknown, PageScratch& sc,
                                 const std::array<uint64_t, kMaxDims>& gd) const {
  const int k = g_.rank();
  const std::size_t ss = sample_size(hh.type);
  const std::size_t raw_size = unknown * ss;
  std::vector<uint8_t>& raw = sc.raw;
  switch (codec) {
    case SampleCodec::raw: {
      if (payload_in.size() != raw_size)
        return {Error::corrupt_data, "raw page payload has " + std::to_string(payload_in.size()) + " bytes, expected " +
                                         std::to_string(raw_size)};
      restore_raw(grid, known, payload_in, ss);
      return Status::ok();
    }
    case SampleCodec::zlib:
      MDT_RETURN_IF_ERROR(zlib_inflate(payload_in, raw_size, raw));
      restore_raw(grid, known, raw, ss);
      return Status::ok();
    case SampleCodec::zstd:
      MDT_RETURN_IF_ERROR(zstd_decompress(payload_in, raw_size, raw));
      restore_raw(grid, known, raw, ss);
      return Status::ok();
    case SampleCodec::lzma:
      MDT_RETURN_IF_ERROR(lzma_decompress(payload_in, raw_size, raw));
      restore_raw(grid, known, raw, ss);
      return Status::ok();
    case SampleCodec::rank:
      MDT_RETURN_IF_ERROR(rank_decode(hh.type, payload_in, unknown, raw));
      restore_raw(grid, known, raw, ss);
      return Status::ok();
    case SampleCodec::context: {
      const std::array<uint64_t, kMaxDims> gd64 = gd;
      return context_decode(hh.type, std::span<const uint64_t>(gd64.data(), static_cast<std::size_t>(k)), payload_in,
                            grid.data(), known.data(), unknown);
    }
    case SampleCodec::scaled:
      break;  // not inside itself (decode handles it)
    case SampleCodec::predictive: {
#ifdef MDT_HAVE_PREDICTIVE
      std::array<uint32_t, kMaxDims> d32{};
      for (int j = 0; j < k; ++j) d32[j] = static_cast<uint32_t>(gd[j]);
      std::span<const uint8_t> payload = payload_in;
      if (hh.version >= 2) {
        MDT_RETURN_IF_ERROR(expand_predictive_payload(hh, unknown, payload_in, sc.payload));
        payload = sc.payload;
      }
      return predictive_decode(hh.type, std::span<const uint32_t>(d32.data(), static_cast<std::size_t>(k)), payload,
                               grid.data(), known.data(), &sc.state, unknown);
#else
      return {Error::unsupported, "predictive sample codec is not built in"};
#endif
    }
  }
  return {Error::corrupt_data, "unknown sample codec"};
}

}  // namespace mdt::detail
