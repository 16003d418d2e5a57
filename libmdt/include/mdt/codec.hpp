// Encoding volumes to .mdt and decoding them back (format: format-spec/mdt-format.md).
//
// Encoding = pruning the BON tree by a user criterion (§5 of the paper): a node becomes a
// leaf, and the samples below it are dropped, when its nodal error (times its importance,
// when importance weighting is on) is <= error x sigma AND the values a decoder reconstructs
// from its stored model meet the bound on every sample it owns (L-infinity) or in the mean
// (L2). Outputs: bytes in memory or a file written atomically.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "mdt/error.hpp"
#include "mdt/version.hpp"
#include "mdt/importance.hpp"
#include "mdt/tree.hpp"
#include "mdt/volume.hpp"

namespace mdt {

// A k-D box of sample indices, half-open [lo, hi) per axis. Axes beyond the box's rank are
// unrestricted (an empty Region is the whole volume). lo and hi have one entry per axis.
struct Region {
  std::vector<uint64_t> lo, hi;
  // Parses "x0:x1,y0:y1,..." (half-open sample ranges); parse_error names the bad part.
  static Result<Region> parse(std::string_view text, int rank);
  // The same, and every range must lie inside the extents (invalid_argument names the axis).
  static Result<Region> parse(std::string_view text, std::span<const uint64_t> dims);
};

// The check every function taking a Region makes (encode, Reader::decode, traverse): ok() or
// invalid_argument naming the first problem: lo and hi differ in length, the region has more
// axes than `dims`, or an axis' range is empty or inverted (lo >= hi) or exceeds its extent.
Status check_region(const Region& r, std::span<const uint64_t> dims);

// How retained samples of a page are coded (per page; recorded in the page). scaled: float
// samples that are all whole multiples of one step, coded exactly as those integers by one of
// the integer codecs (format version 2 files).
enum class SampleCodec : uint8_t { raw = 0, zlib = 1, zstd = 2, predictive = 3, lzma = 4, context = 5, rank = 6, scaled = 7 };
// auto_select: the smallest of every codec that applies (per page). plain: zstd or zlib,
// LZMA2 on exact pages, and the rank codec on float pages of few distinct values (it stores
// them exactly, so lossy pages may use it too); not the scaled codec (auto_select only). predictive: the predictive codec only. context: the context codec
// (exact integer pages of at most 256 distinct retained values: label maps, segmentations)
// on every page it can code, the automatic choice on the others.
enum class CodecChoice : uint8_t { auto_select = 0, plain = 1, predictive = 2, context = 3 };
const char* sample_codec_name(SampleCodec c) noexcept;

// How hard the encoder searches for a smaller file. Never changes what a decoder accepts,
// the error bound, or the tree: only which per-page codec settings are tried.
//   best     every page tries both interpolating predictors, plain zstd, LZMA2 (exact pages,
//            and a lossy integer page's exact candidate where a zstd -1 probe allows)
//            and, when pruning allows, a second encode without leaves. The automatic page
//            height is searched at balanced and the layout chosen coded at best: best has
//            balanced's pages, each coded at least as hard.
//   balanced (default) as best, but the unpruned second encode reuses the first one's
//            predictor, lossy pages try plain zstd only when a zstd -1 probe comes within
//            25 % of the predictive size, and lossless floats skip the zstd -19 stored
//            fallback (LZMA2 covers it); a symbol-stream predictive page is kept unless the
//            range coder's is more than 3 % smaller (faster decodes); LZMA2 runs at the
//            asked preset only where a preset 1 probe is within 15 % of the page's best so
//            far. Sizes within 1.5 % of best on every shared volume (0.3 % on embryo),
//            encodes up to 2x faster.
//   fast     one predictor chosen by a cost estimate on a subsample, one encode per page
//            (float samples: of the unpruned page, integers: of the pruned one), no LZMA2,
//            plain zstd at level 1 only when it beats the predictor, the context codec only
//            where at most 1 retained sample in 16 is a new value (its slow decode case). Encodes several times
//            faster; files up to 1.5x larger on smooth integer data at large bounds and
//            on lossless floats that LZMA2 compresses well (mirror symmetry; hydrogen's
//            rank-coded page through zstd: 1.52x).
// Effort also picks the predictive entropy back end unless EncodeOptions::entropy says (below).
// bench/bench_speed.cpp measures each (bench/results/speed_library.md).
enum class Effort : uint8_t { fast = 0, balanced = 1, best = 2 };
const char* effort_name(Effort e) noexcept;

// Entropy back end of the predictive sample codec (format-spec/predictive-codec.md). Never
// changes the bound or what a decoder accepts; trades file size against decode speed.
//   auto     by effort: best and balanced code each predictive page both ways and keep the
//            smaller (balanced: the streams unless 3 % larger); fast uses symbol streams on pages of at least 2^16 unknown samples
//            (and also tries the range coder where the streams spend under 1.5 bits per
//            sample), the range coder on smaller pages.
//   range    payload mode 1, the adaptive binary range coder: smallest, slowest to decode.
//   streams  payload mode 3, 48 static symbol streams under rANS-Nx16: two to three times
//            faster to decode, within a few percent on large noisy pages, up to 1.5x larger
//            on very compressible ones. For the fastest decodes also set lzma_preset = -1
//            (LZMA2 pages decode at a few tens of MB/s). Like fast, it keeps the context
//            codec only where at most one retained sample in 16 is a new value (label maps;
//            on noisy scans it decodes at about half the predictor's speed).
enum class Entropy : uint8_t { auto_select = 0, range = 1, streams = 2 };
const char* entropy_name(Entropy e) noexcept;

// The record height of EncodeOptions::record_height = 0 for 3 or more axes. 4 by measurement:
// on the shared volumes H = 3 files are 3-14 % larger (bench BM_Codec_RecordHeight).
inline constexpr int kDefaultRecordHeight = 4;
// The record height of EncodeOptions::record_height = 0 for a volume of `rank` axes of more
// than one sample (a 1 x N volume counts as 1-D): a record
// per 2^(rank H) samples, which at H = 4 is a record per 16 samples of a 1-D signal and per
// 256 of a 2-D image. So 16 for 1-D, 8 for 2-D, kDefaultRecordHeight above, by measurement: a
// Marschner-Lobb signal of 200,000 samples (synth --size 200000,1,1) at 0.1 sigma is 6,387
// bytes at H = 4, 747 at 16; a 256^2 slice of embryo lossless 17,418 at 4, 14,916 at 8.
constexpr int default_record_height(int rank) noexcept {
  return rank == 1 ? 16 : rank == 2 ? 8 : kDefaultRecordHeight;
}

// Every field has a documented range; encode() refuses a value outside it with
// invalid_argument naming the field (and the range, for the numeric ones).
struct EncodeOptions {
  Model model = Model::voxel_mean;
  InnerProduct inner_product = InnerProduct::grid_sum;
  // Error threshold, relative to the data's population standard deviation sigma:
  // the absolute bound is eps = error * sigma. 0 = lossless (bit-exact decode), unless
  // `importance` weights the errors: nodes of importance 0 are then leaves at any threshold.
  double error = 0.0;
  // Norm of the bound, q >= 1: infinity (every decoded sample within eps), or a finite q: the
  // Lq error, (mean of |decoded - input|^q)^(1/q), over every leaf's owned samples is at most
  // eps, hence over the volume too (2: RMSE). Retained samples are coded within eps each.
  double norm_q = std::numeric_limits<double>::infinity();
  // Weight nodal errors by node importance. A function of 1 over the data's whole range
  // weighs nothing: the file is encoded unweighted (FileInfo::importance_weighted false).
  std::optional<ImportanceFunction> importance;
  std::optional<Region> region;                  // outside: nodes become leaves at once (check_region)
  int max_depth = -1;                            // nodes at this depth become leaves (-1: none; >= -1)
  // Node budget (0: none): if the pruned tree keeps more nodes, the bound is raised (by
  // bisection) to the smallest that fits; the file records and the report returns that bound.
  uint64_t max_nodes = 0;
  // Byte budget (0: none): if the file is larger, the error threshold is raised (bisection
  // over whole encodes, at most 16) to the smallest tried that fits; the report says which.
  uint64_t max_bytes = 0;
  int cluster = 27;  // cell model: 27 (height 1) or 125 (height 2); 125 with another model is refused
  CodecChoice codec = CodecChoice::auto_select;
  // H: full node records for heights >= H (1 = every node, the paper), capped at the page
  // height. 0 = automatic: default_record_height(rank), except where the automatic page search
  // (below) would reject a page height with records inside its pages: it then also tries those
  // pages with records only above them (H = P) before coarser pages.
  int record_height = 0;
  // P >= H: pages are subtrees rooted at height P. 0 = automatic: pages of about 2^18
  // samples (64^3 in 3-D, measured as the best size / random-access trade on our volumes):
  // from floor(18/k), P is raised while a page would hold fewer than 2^17 of the volume's
  // samples (32^4 in 4-D; more for thin axes: a slab of a few slices, a short series), and
  // is at most root height - 1 (2 pages or more).
  // On volumes of at most 2^21 samples the encoder also lays the file out as one page and
  // raises P from that default until the file is within 15 % of the one-page size: page
  // independence never costs more than 15 % there (a mirror-symmetric field can lose 4x).
  int page_height = 0;
  // The size / random-access trade of the automatic page height (page_height = 0): when > 0,
  // the encoder also lays the file out with finer pages, one height at a time, and keeps the
  // finest whose file is at most (1 + page_budget) times the automatic choice's (0.1: up to
  // 10 % larger files). Finer pages let a region decode read less: 32^3 instead of 64^3 pages
  // take the mean 1/8-region read of a 300x300x120 u8 volume from 33 % to 23 % for 7 % more
  // bytes (bench/corner_reads.py). Each height tried costs about one more encode. 0..10.
  double page_budget = 0;
  // The .mdt format version written: kFormatVersion (2: compact page index entries, compressed
  // top records, compact sample block and predictive payload headers; about 50 bytes less per
  // page), or 1 for readers that predate version 2. The tree and samples they hold are the
  // same (the encoder's per-page choices compare sizes, so they can differ where two
  // candidates are within those bytes of each other); the error bound holds in both.
  uint16_t format_version = kFormatVersion;
  // Centre the BON tree on the volume (header flag 2, format version 2; format-spec §3.1):
  // every axis' lattice is shifted so that its first split falls at its half, so each 1/8
  // region [0, n/2) or [n/2, n) per axis is made of whole subtrees, and so of whole pages,
  // whatever the extents. false: the paper's tree, whose splits fall at powers of two from
  // the origin, so that a half a little past one (66 = 64 + 2) touches the pages on both
  // sides. Format version 1 files always hold the paper's tree (the option is ignored).
  bool centred_tree = true;
  int zlib_level = 6;      // plain codec back end levels: zlib 0..9, zstd 1..22 (the predictive
  int zstd_level = 9;      // codec's zstd sections use the same level)
  bool prefer_zstd = true; // plain codec: zstd (true) or zlib (false) back end
  // Lossless pages also try LZMA2 (sample codec 4) at this preset, 0-9 (-1 = never). It wins
  // on piecewise-constant and symmetric volumes; it costs encode time, never decode accuracy.
  int lzma_preset = 9;
  // Each page is also encoded without leaves below its root (every sample to the sample
  // codec) and the smaller version is kept: the predictors beat a leaf's constant model on
  // smooth data. Off, or with region / importance / depth / node-budget pruning, the pruned
  // tree is stored as pruned. Costs a second encode of every page.
  bool try_unpruned_pages = true;
  Effort effort = Effort::balanced;
  Entropy entropy = Entropy::auto_select;
  // Worker threads for the tree build, the pruning and the page encodes (trees of 2^16 nodes
  // or more are split into subtrees): 1 = the calling thread only, 0 = one per hardware
  // thread. The file is the same for every count.
  unsigned threads = 1;
  // Progress (optional): called on the calling thread with the share of the encode done so
  // far, 0 < f <= 1, never decreasing: after the tree build, the pruning and each page it
  // codes, and 1 at the end of a successful encode. A byte budget (max_bytes) or the page
  // search of small volumes runs several encodes: each takes a share of what is left. It must
  // not call into the same encode.
  std::function<void(double)> progress;
  // Named presets (zfp style).
  static EncodeOptions lossless(Model m = Model::voxel_mean);
  static EncodeOptions max_error(double relative_error, Model m = Model::voxel_mean);
  static EncodeOptions rms_error(double relative_error, Model m = Model::voxel_mean);
};

// What the encoder achieved (zfp style: setters report what they achieved).
struct EncodeReport {
  uint64_t input_bytes = 0;      // native sample bytes
  uint64_t output_bytes = 0;     // whole file
  double ratio = 0;              // input_bytes / output_bytes
  uint64_t nodes = 0;            // nodes kept in the pruned tree (records + implicit)
  uint64_t leaves = 0;
  uint64_t record_nodes = 0;     // nodes with full records (height >= H)
  uint64_t retained_samples = 0; // samples stored (not represented by a leaf model)
  uint64_t pages = 0;
  int page_height = 0;           // the page height laid out (the automatic choice, if asked)
  std::array<uint64_t, 8> pages_by_codec{};  // indexed by SampleCodec
  uint64_t record_bytes = 0;     // bytes of node records (top + page record blocks, stored)
  double max_nodal_error = 0;    // over leaves, in data units
  double rmse = 0;               // of the decoded volume against the input
  double max_abs_error = 0;
  double sigma = 0;
  double eps = 0;                // absolute bound used = error * sigma
  // The threshold used, relative to sigma (the file header's Error_Threshold): the requested
  // EncodeOptions::error, or higher where max_nodes or max_bytes raised it.
  double error = 0;
};

struct EncodeResult {
  std::vector<uint8_t> bytes;
  EncodeReport report;
};

// Encodes a volume. Errors: invalid_argument (options, naming the bad one: an option out of its
// documented range, a region check_region refuses), non_finite_sample, and unsupported where a
// node's coefficients or nodal error would exceed the float range they are stored in (f32,
// format-spec errata E1), even for a lossless file: f64 samples beyond about 3.4e38, a linear
// model's slope over samples spanning more than that, and an error over samples spanning more
// (f32 data at both limits side by side). The mean model codes any finite f32 data whose
// range Max - Min is within the float range (a mean lies within [Min, Max], its error within
// Max - Min): data within +-1.7e38 always.
Result<EncodeResult> encode(const Volume& v, const EncodeOptions& opt);
// Encodes and writes `path` atomically (a temporary file beside it, renamed over it): a failed
// write leaves whatever `path` held before. Errors: those of encode, then io_open (the
// directory cannot be written), io_write, no_space (the device is full).
Result<EncodeReport> encode_to_file(const Volume& v, const EncodeOptions& opt, const std::string& path);

// Decode limits (checked before any allocation). Defaults suit volumes up to 16 Gi samples,
// the most a Volume holds by default (VolumeLimits): what a default encode writes, a default
// Reader reads. A file's size does not bound its volume (a constant volume compresses to a
// few hundred bytes: a 374-byte file describes 2048^3 u8 samples, and decode() then
// allocates and fills 8 GiB), so a service decoding untrusted files sets max_samples to what
// it is willing to hold, or decodes regions (DecodeOptions::region) of a bounded size.
struct DecodeLimits {
  uint64_t max_samples = uint64_t{1} << 34;  // 16 Gi samples: a file claiming more is refused
  uint64_t max_extent = uint64_t{1} << 31;
  uint64_t max_nodes = uint64_t{1} << 32;
  uint64_t max_pages = uint64_t{1} << 24;
  uint64_t max_section_bytes = uint64_t{1} << 36;
  uint64_t max_page_bytes = uint64_t{1} << 30;  // a page's stored or inflated size
  // false skips every CRC-32 comparison, so damaged bytes reach the parsers and decoders
  // behind them (as ZSTD_d_forceIgnoreChecksum and libspng's CRC actions do). For fuzzing and
  // salvage only: every other check still runs, but damage may then decode to wrong data.
  bool verify_checksums = true;
};

// Header fields of a file (format-spec §Header).
struct FileInfo {
  uint16_t format_version = 0;
  bool centred_tree = false;  // EncodeOptions::centred_tree
  int rank = 0;
  std::vector<uint64_t> dims;
  std::vector<double> spacing;
  SampleType type = SampleType::u8;
  Model model = Model::voxel_mean;
  InnerProduct inner_product = InnerProduct::grid_sum;
  double norm_q = 2;
  double error = 0;       // relative threshold used
  double eps = 0;         // absolute bound = error * sigma
  double sigma = 0, min = 0, max = 0, mean = 0;
  bool importance_weighted = false;
  // The encoder kept detail only in a region or above a depth (EncodeOptions::region,
  // max_depth): the bound holds there, not outside (header flag 4; version 1 files cannot say).
  bool bound_limited = false;
  int cluster = 27;
  int root_height = 0, record_height = 0, page_height = 0;
  uint64_t top_nodes = 0;
  uint64_t pages = 0;
  uint64_t file_bytes = 0;
  uint64_t input_bytes = 0;  // native bytes of the volume
  // Bytes of the file in no section, the header or the section table (between them or after
  // the last section): none in a file this library writes; check_file reports them.
  uint64_t uncovered_bytes = 0;
  std::optional<SpaceFrame> frame;  // placement in physical space, when the file has one
  std::vector<std::pair<std::string, std::string>> metadata;  // key/value metadata, in order
  std::vector<AxisInfo> axes;  // per-axis descriptions, empty when the file has none
  SampleInfo sample_info;      // what the samples are, empty when the file says nothing
};

// Whether axis j of the file is spatial: it has a space direction (a file with a frame), else
// its kind is "space", "domain" or not given (a file with axis descriptions), else it is one of
// the first three (a file that says nothing: axes 0-2 space, 3 time, by position).
bool axis_is_spatial(const FileInfo& info, int axis) noexcept;
// The axis a name means in the file, for options such as --slice: a number ("3") is that axis;
// x, y and z are the first, second and third spatial axes (axis_is_spatial) and t the axis of
// kind "time", or axis 3 in a file without axis descriptions. invalid_argument naming what
// the file has when there is no such axis (a list-first DWI or Slicer sequence has no t).
Result<int> axis_named(const FileInfo& info, std::string_view name);

struct PageStats {
  uint64_t index = 0;
  SampleCodec codec = SampleCodec::raw;
  uint64_t record_bytes = 0, sample_bytes = 0, retained_samples = 0;
  // Predictive pages: the payload mode (1 range coder, 2 stored exactly, 3 symbol streams under
  // rANS; format-spec/predictive-codec.md), else 0.
  int predictive_mode = 0;
  // Predictive pages coded in the multi-axis order (payload version 3, predictive-codec.md §5.2).
  bool predictive_multi_axis = false;
  // Scaled pages (format-spec/mdt-format.md §7.6): the integers' type and codec, and their
  // step: a sample is (k * scaled_scale) / scaled_divisor, rounded to the float type.
  SampleType scaled_type = SampleType::u8;
  SampleCodec scaled_codec = SampleCodec::raw;
  double scaled_scale = 0, scaled_divisor = 0;
  // Signed_Zero: the page holds -0, stored as the integer -1 (the negative side's k less 1).
  bool scaled_signed_zero = false;
};

struct DecodeOptions {
  // Coarser threshold (relative to sigma): nodes whose model is within error * sigma of the
  // original samples are evaluated from it instead of descending. < 0: the file's own
  // threshold. The cut keeps the file's guarantee at the coarser bound (L-infinity: every
  // sample within it; L2, voxel models: the RMS), although the page trees below the record
  // height are rebuilt from decoded samples (their errors count the file's own bound on top)
  // and models are rounded to the sample type (format-spec/mdt-format.md §8, §9). Files
  // pruned with importance weights compare the weighted error, and get no such bound.
  // NaN and infinities are invalid_argument.
  double error = -1;
  std::optional<Region> region;  // decode only this box (output has the box's extents; check_region)
  int max_depth = -1;            // nodes at this depth are evaluated from their model (-1: none; >= -1)
  // 3-D slice of higher-dimensional data: fixed coordinates of some axes (axis, index);
  // the output drops those axes. Each axis at most once, at an index inside the volume and
  // inside the region's range on that axis (invalid_argument otherwise). The output keeps the
  // file's descriptions of the other axes; a file with neither axis descriptions nor a space
  // frame numbers its axes by position (0-2 space, 3 time), and a slice that drops one of axes
  // 0-2 but keeps axis 3 or beyond gets kinds saying so ("space", "time", then "list"), so a
  // z slice of a series stays a time series (a NIfTI output: x x y x 1 x t).
  std::vector<std::pair<int, uint64_t>> fixed;
  // Threads for the page decodes: 1 = the calling thread only, 0 = one per hardware thread.
  // The samples, the counters and the first error are the same for every count. A decode
  // coarser than the file's bound (error, max_depth) first lists the pages it will decode by a
  // pass over the stored records.
  unsigned threads = 1;
  // Progress (optional): called on the calling thread with the share of the output's samples
  // written so far, 0 < f <= 1, rising (every 1/256 of them at most), and 1 at the end of a
  // successful decode. It must not call into the same Reader.
  std::function<void(double)> progress;
};

struct DecodeStats {
  uint64_t bytes_read = 0;     // file bytes fetched (header, tables, pages touched)
  uint64_t pages_decoded = 0;
  uint64_t nodes_visited = 0;
};

// An open .mdt file. One Reader serves one thread at a time (it caches decoded pages and
// reuses page buffers between calls); open one Reader per thread to run decodes in parallel.
// One decode can also spread its pages over threads of its own (DecodeOptions::threads).
//
// A Reader has an open file when open() or open_memory() made it (or it was moved from one
// that had). A default-constructed or moved-from Reader has none (is_open() is false), for a
// holder that opens one later: decode() and traverse() on it fail with invalid_argument ("the
// reader has no open file"), info() is an empty FileInfo (rank 0), stats() zero and
// page_stats() empty. Move-assigning an open Reader to it makes it usable.
class Reader {
 public:
  Reader();
  ~Reader();
  Reader(Reader&&) noexcept;
  Reader& operator=(Reader&&) noexcept;
  bool is_open() const noexcept { return impl_ != nullptr; }

  // Opens a file read-only (pread). Reads and verifies the header, section table, top node
  // records and page index; pages are read only when needed. Errors: io_open, io_read;
  // truncated, bad_magic, unsupported_version, reserved_bits, checksum_mismatch, bad_link,
  // size_overflow, corrupt_data for a damaged or foreign file (format-spec §1 defines them);
  // unsupported (a required section this library does not know); limit_exceeded (limits).
  static Result<Reader> open(const std::string& path, const DecodeLimits& limits = {});
  // Same over caller-owned memory, which must outlive the Reader.
  static Result<Reader> open_memory(std::span<const uint8_t> bytes, const DecodeLimits& limits = {});

  const FileInfo& info() const noexcept;
  // Errors: invalid_argument for options outside their documented ranges (naming the option)
  // or a Reader without a file; limit_exceeded, and the corruption codes of a damaged page.
  Result<Volume> decode(const DecodeOptions& opt = {});
  // Counters since open (cumulative across calls).
  DecodeStats stats() const noexcept;
  void reset_stats() noexcept;
  // Per-page codec and sizes (reads nothing beyond the page index).
  std::vector<PageStats> page_stats() const;
  // Bytes the decoded pages kept between traversals hold (TraversalOptions::keep_page_cache,
  // page_cache_bytes): their samples, rebuilt trees and records. 0 without a file.
  uint64_t cached_bytes() const;

  // The library's own access (traversal.cpp); Impl is declared only in its sources, so this is
  // not an interface for callers.
  struct Impl;
  Impl* impl() noexcept { return impl_; }

 private:
  // The bodies of open, open_memory and decode, which turn a refused allocation into
  // limit_exceeded around them.
  static Result<Reader> open_unguarded(const std::string& path, const DecodeLimits& limits);
  static Result<Reader> open_memory_unguarded(std::span<const uint8_t> bytes, const DecodeLimits& limits);
  Result<Volume> decode_unguarded(const DecodeOptions& opt);
  Impl* impl_ = nullptr;
};

// Full verification shared by `mdtcodec check` and the fuzzers: header, every checksum,
// every link, every page decoded, declared counts re-checked, and no byte outside the header,
// the section table and the sections (corrupt_data: bytes appended to a file, say, which a
// reader ignores). ok() or the first problem, with the error codes of Reader::open and
// Reader::decode.
Status check_file(const std::string& path, const DecodeLimits& limits = {});
Status check_memory(std::span<const uint8_t> bytes, const DecodeLimits& limits = {});

}  // namespace mdt
