// Encoder: prune the BON tree (paper §5), lay it out coarse to fine, code each page's
// retained samples, and assemble the file (format-spec/mdt-format.md).
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <cstdio>
#include <deque>
#include <limits>
#include <memory>
#include <type_traits>

#include "internal/format.hpp"
#include "internal/grid.hpp"
#include "internal/out_of_memory.hpp"
#include "internal/page.hpp"
#include "internal/threads.hpp"
#include "internal/tree_builder.hpp"
#include "mdt/codec.hpp"
#include "mdt/io.hpp"

#if __has_include("internal/predictive.hpp")
#include "internal/predictive.hpp"
#define MDT_HAVE_PREDICTIVE 1
#endif

namespace mdt {

using namespace detail;

EncodeOptions EncodeOptions::lossless(Model m) {
  EncodeOptions o;
  o.model = m;
  return o;
}
EncodeOptions EncodeOptions::max_error(double e, Model m) {
  EncodeOptions o;
  o.model = m;
  o.error = e;
  return o;
}
EncodeOptions EncodeOptions::rms_error(double e, Model m) {
  EncodeOptions o;
  o.model = m;
  o.error = e;
  o.norm_q = 2;
  return o;
}

const char* sample_codec_name(SampleCodec c) noexcept {
  switch (c) {
    case SampleCodec::raw: return "raw";
    case SampleCodec::zlib: return "zlib";
    case SampleCodec::zstd: return "zstd";
    case SampleCodec::predictive: return "predictive";
    case SampleCodec::lzma: return "lzma";
    case SampleCodec::context: return "context";
    case SampleCodec::rank: return "rank";
    case SampleCodec::scaled: return "scaled";
  }
  return "unknown";
}

const char* effort_name(Effort e) noexcept {
  switch (e) {
    case Effort::fast: return "fast";
    case Effort::balanced: return "balanced";
    case Effort::best: return "best";
  }
  return "unknown";
}
const char* entropy_name(Entropy e) noexcept {
  switch (e) {
    case Entropy::auto_select: return "auto";
    case Entropy::range: return "range";
    case Entropy::streams: return "streams";
  }
  return "unknown";
}

namespace {

enum : uint8_t { kHidden = 0, kInterior = 1, kLeaf = 2 };

Status validate(const Volume& v, const EncodeOptions& o) {
  if (v.rank() < 1) return {Error::invalid_argument, "the volume is empty"};
  if (v.frame()) MDT_RETURN_IF_ERROR(check_space_frame(*v.frame(), v.rank()));
  MDT_RETURN_IF_ERROR(check_metadata(v.metadata()));
  MDT_RETURN_IF_ERROR(check_axis_info(v.axes(), v.rank()));
  MDT_RETURN_IF_ERROR(check_sample_info(v.sample_info()));
  // The header's spacing must be positive and finite (format-spec §5): Volume::set_spacing
  // takes no other.
  if (!(o.error >= 0) || !std::isfinite(o.error))
    return {Error::invalid_argument, "error threshold must be finite and >= 0"};
  if (!(o.norm_q >= 1)) return {Error::invalid_argument, "norm exponent q must be >= 1 or inf"};
  if (o.cluster != 27 && o.cluster != 125)
    return {Error::invalid_argument, "cluster must be 27 or 125"};
  if (o.cluster == 125 && o.model != Model::cell_linear)
    return {Error::invalid_argument, "cluster 125 applies to the cell-linear model only (the voxel models have no clusters)"};
  // The record height is capped at the page height (and both at the root height).
  if (o.record_height < 0 || o.record_height > 30)
    return {Error::invalid_argument, "record height must be 0..30 (0 = automatic), not " + std::to_string(o.record_height)};
  if (o.page_height < 0 || o.page_height > 30)
    return {Error::invalid_argument, "page height must be 0..30 (0 = automatic), not " + std::to_string(o.page_height)};
  if (!(o.page_budget >= 0 && o.page_budget <= 10))
    return {Error::invalid_argument, "page budget must be 0..10 (a fraction of the file size)"};
  if (o.max_depth < -1) return {Error::invalid_argument, "max depth must be >= 0 or -1"};
  if (o.effort != Effort::fast && o.effort != Effort::balanced && o.effort != Effort::best)
    return {Error::invalid_argument, "unknown encoder effort"};
  if (o.entropy != Entropy::auto_select && o.entropy != Entropy::range && o.entropy != Entropy::streams)
    return {Error::invalid_argument, "unknown entropy back end"};
  if (o.lzma_preset < -1 || o.lzma_preset > 9)
    return {Error::invalid_argument, "LZMA preset must be -1..9, not " + std::to_string(o.lzma_preset)};
  if (o.format_version < 1 || o.format_version > kFormatVersion)
    return {Error::invalid_argument, "format version must be 1.." + std::to_string(kFormatVersion) + ", not " + std::to_string(o.format_version)};
  if (o.zstd_level < 1 || o.zstd_level > 22)
    return {Error::invalid_argument, "zstd level must be 1..22, not " + std::to_string(o.zstd_level)};
  if (o.zlib_level < 0 || o.zlib_level > 9)
    return {Error::invalid_argument, "zlib level must be 0..9, not " + std::to_string(o.zlib_level)};
  if (o.codec != CodecChoice::auto_select && o.codec != CodecChoice::plain && o.codec != CodecChoice::predictive &&
      o.codec != CodecChoice::context)
    return {Error::invalid_argument, "unknown sample codec choice"};
  // Version 1 headers cannot say that the bound holds only inside the region or above the
  // depth (flag 4): such a file would claim its bound everywhere (lossless neghip restricted to
  // a corner decoded with errors of 248).
  if (o.format_version < 2 && (o.region || o.max_depth >= 0))
    return {Error::invalid_argument, "a region or maximum depth needs format version 2, whose header records that the bound is limited"};
  if (o.region) MDT_RETURN_IF_ERROR(check_region(*o.region, v.dims()));
  return Status::ok();
}

// Axes with more than one sample (at least 1): a 1 x N volume is a 1-D signal, N x N x 1 an
// image, for the automatic record height (a 1 x 65537 walk was 3.1x the 1-D file).
int effective_rank(const Volume& v) {
  int r = 0;
  for (int j = 0; j < v.rank(); ++j) r += v.dim(j) > 1;
  return std::max(r, 1);
}

// Volumes up to this many samples get the page-height search of Encoder::layout_auto.
constexpr uint64_t kPageSearchSamples = uint64_t{1} << 21;

// The automatic page height (EncodeOptions::page_height = 0): pages of about 2^18 samples.
// From floor(18/k) (64^3 in 3-D), P is raised while a page would hold fewer than 2^17 samples
// of this volume, counted over its extents; at most root height - 1 (2 pages or more), at
// least the record height. So 4-D gets 32^4 pages, not 16^4 (blobs4d 64^3 x 16 at 1 % RMS:
// 0.72x the bytes, 0.57x at fast; a time step of it still reads every page either way), and a thin axis (a
// slab of a few slices, a short series) does not shrink every page (a 1024x1024x6 u16 slab at
// 0.01 sigma: 0.62x the bytes of 64x64x6 pages; bench BM_Codec_ThinVolume).
int auto_page_height(const BonGeometry& g, int record_height) {
  const int k = g.rank(), root = g.root_height();
  int P = std::max({1, std::min(18 / k, root - 1), std::min(record_height, root)});
  constexpr double kHalfTarget = 17;  // log2 of half the samples of a page
  auto page_samples_log2 = [&](int p) {
    double bits = 0;
    for (int j = 0; j < k; ++j)
      bits += std::min(static_cast<double>(p),
                       std::log2(static_cast<double>(std::max<uint32_t>(1, g.sample_dims()[static_cast<std::size_t>(j)]))));
    return bits;
  };
  while (P < root - 1 && page_samples_log2(P) < kHalfTarget) ++P;
  return P;
}

// EncodeOptions::progress over a share [lo, hi] of the whole encode, never decreasing.
struct ProgressShare {
  const std::function<void(double)>* fn = nullptr;
  double* last = nullptr;  // the largest share reported so far (one per encode() call)
  double lo = 0, hi = 1;
  void at(double f) const {
    if (!fn || !*fn) return;
    const double x = std::min(1.0, lo + (hi - lo) * std::clamp(f, 0.0, 1.0));
    if (x <= *last) return;
    *last = x;
    (*fn)(x);
  }
  ProgressShare part(double a, double b) const { return {fn, last, lo + (hi - lo) * a, lo + (hi - lo) * b}; }
  // The j-th of an open-ended series of runs (j = 0, 1, ...): half of what the earlier left.
  ProgressShare run(int j) const { return part(1 - std::ldexp(1.0, -j), 1 - std::ldexp(1.0, -j - 1)); }
};

// Shares of one encode: the tree build, the pruning, then the pages.
constexpr double kProgressBuilt = 0.2, kProgressPruned = 0.25;

struct Encoder {
  const Volume& v;
  const EncodeOptions& o;
  ProgressShare progress;
  ProgressShare page_progress;  // the share the pages of the current layout fill
  BonTree tree;
  Header h;
  int k = 0, ncoef = 1;
  double eps = 0;
  Strides vstrides{};
  std::array<uint64_t, kMaxDims> zero{};
  LeafEvaluator eval{};
  std::vector<uint8_t> state;
  EncodeReport rep;
  // EncodeOptions::record_height, 0 (automatic) taken as default_record_height(rank).
  const int record_height;
  // EncodeOptions::region and max_depth where they limit anything (set in run()).
  bool limit_region = false;
  int limit_depth = -1;
  // The effort pages are coded with: EncodeOptions::effort, except that best's page-height
  // search lays its candidates out at balanced (see layout_auto).
  Effort effort;

  Encoder(const Volume& vol, const EncodeOptions& opt, ProgressShare pr)
      : v(vol), o(opt), progress(pr), page_progress(pr.part(kProgressPruned, 1)),
        record_height(opt.record_height == 0 ? default_record_height(effective_rank(vol)) : opt.record_height),
        effort(opt.effort) {}

  double weight(const TreeNode& n) const {
    return o.importance ? static_cast<double>(n.importance) / 255.0 : 1.0;
  }

  void quantized(std::size_t i, double* out) const {
    auto c = tree.coefficients(i);
    for (int m = 0; m < ncoef; ++m) out[m] = quantize_coefficient(h.coef_type, c[static_cast<std::size_t>(m)]);
  }

  bool outside_region(const NodeBox& b) const {
    if (!limit_region) return false;
    const OwnedRange r = owned_samples(tree.geometry(), b);
    for (std::size_t j = 0; j < o.region->lo.size(); ++j)
      if (r.hi[j] <= o.region->lo[j] || r.lo[j] >= o.region->hi[j]) return true;
    return false;
  }

  // Would node i, as a leaf, reconstruct its owned samples within the bound?
  bool decoded_ok(std::size_t i, const NodeBox& b, double w) const {
    const bool linf = std::isinf(o.norm_q), l2 = o.norm_q == 2;
    const double bound = w > 0 ? eps / w : std::numeric_limits<double>::infinity();
    if (std::isinf(bound)) return true;
    // Other finite q: the Lq error over the owned samples, as sum (|d| / bound)^q <= count, so
    // that neither tiny nor huge errors leave double's range (bound > 0 here: a zero bound
    // admits no error, which the L-infinity test says exactly). Every q was tested as
    // L-infinity, so --norm 1 made the same file as --norm inf.
    const bool lq = !linf && !l2 && bound > 0;
    const bool each = !l2 && !lq;  // every sample within the bound (L-infinity, or a zero bound)
    const double q = o.norm_q;
    auto lq_term = [&](double d) { const double r = std::fabs(d) / bound; return q == 1 ? r : std::pow(r, q); };
    double a[256];
    // Lossless floats: what the decoder makes of the leaf must be every sample bit for bit. A
    // value test passes -0 against +0 either way: a +0 model over -0 samples, and a model of -0
    // over +0 samples (f32 [1e-45, 0, 0, 0, 0]: the zeros' node mean came out a tiny negative,
    // -0 in f32; hunt 16).
    if (bound == 0 && is_float(v.type())) {
      quantized(i, a);
      const OwnedRange r = owned_samples(tree.geometry(), b);
      return dispatch_type(v.type(), [&]<class T>() -> bool {
        if constexpr (std::is_floating_point_v<T>) {
          const T* src = v.as<T>();
          bool same = true;
          for_each_row(r, k, zero, vstrides, [&](const std::array<uint64_t, kMaxDims>& c0, uint64_t off, uint64_t n) {
            std::array<uint64_t, kMaxDims> c = c0;
            for (uint64_t x = 0; same && x < n; ++x) {
              c[0] = c0[0] + x;
              const T y = static_cast<T>(eval(a, b, c));
              same = std::memcmp(&y, src + off + x, sizeof(T)) == 0;
            }
          });
          return same;
        } else {
          return false;
        }
      });
    }
    if (ncoef == 1 && std::isinf(o.norm_q)) {
      // Sufficient without a scan: |decoded - x| <= |decoded - mean| + max |mean - x|. The
      // stored error is a float (relative rounding < 2^-24): the margin covers it, except
      // where the float error is subnormal or zero for a float volume (samples below float's
      // range: f64 values of 1e-310 around 0 give an error of 0), and at a zero bound, where
      // only the samples themselves can say (a lossless leaf over 0 and 1e-310 decodes 0).
      const double mean = tree.coefficients(i)[0];
      const double cval = quantize_coefficient(v.type(), quantize_coefficient(h.coef_type, mean));
      const double e = static_cast<double>(tree.node(i).error);
      const bool float_rounding_ok = !is_float(v.type()) || (bound > 0 && e >= 1e-30);
      if (float_rounding_ok && (e + std::fabs(cval - mean)) * (1 + 1e-6) <= bound) return true;
    }
    quantized(i, a);
    const OwnedRange r = owned_samples(tree.geometry(), b);
    return dispatch_type(v.type(), [&]<class T>() -> bool {
      const T* src = v.as<T>();
      double sse = 0, count = 0;
      bool ok = true;
      if (ncoef == 1) {
        const double cval = quantize_coefficient(v.type(), a[0]);
        double lo = std::numeric_limits<double>::infinity(), hi = -lo;
        for_each_row(r, k, zero, vstrides, [&](const std::array<uint64_t, kMaxDims>&, uint64_t off, uint64_t n) {
          const T* p = src + off;
          if (each) {
            T mn = p[0], mx = p[0];
            for (uint64_t x = 1; x < n; ++x) { mn = std::min(mn, p[x]); mx = std::max(mx, p[x]); }
            lo = std::min(lo, static_cast<double>(mn));
            hi = std::max(hi, static_cast<double>(mx));
          } else if (l2) {
            for (uint64_t x = 0; x < n; ++x) { const double d = cval - static_cast<double>(p[x]); sse += d * d; }
            count += static_cast<double>(n);
          } else {
            for (uint64_t x = 0; x < n; ++x) sse += lq_term(cval - static_cast<double>(p[x]));
            count += static_cast<double>(n);
          }
        });
        if (each) return cval - lo <= bound && hi - cval <= bound;
        return l2 ? sse <= bound * bound * count : sse <= count;
      }
      for_each_row(r, k, zero, vstrides, [&](const std::array<uint64_t, kMaxDims>& c0, uint64_t off, uint64_t n) {
        if (!ok) return;
        std::array<uint64_t, kMaxDims> c = c0;
        for (uint64_t x = 0; x < n; ++x) {
          c[0] = c0[0] + x;
          const double d = eval(a, b, c) - static_cast<double>(src[off + x]);
          if (each) {
            if (!(std::fabs(d) <= bound)) { ok = false; return; }
          } else {
            sse += l2 ? d * d : lq_term(d);
          }
        }
        count += static_cast<double>(n);
      });
      if (l2) ok = sse <= bound * bound * count;
      else if (lq) ok = sse <= count;
      return ok;
    });
  }

  // Adds the error of what a decoder reconstructs from leaf i (above the pages) to `err`.
  void leaf_error(std::size_t i, const NodeBox& b, ErrorSum& err) const {
    double a[256];
    quantized(i, a);
    const OwnedRange r = owned_samples(tree.geometry(), b);
    dispatch_type(v.type(), [&]<class T>() {
      const T* src = v.as<T>();
      std::vector<T> row;
      for_each_row(r, k, zero, vstrides, [&](const std::array<uint64_t, kMaxDims>& c0, uint64_t off, uint64_t n) {
        if (ncoef == 1) {
          err.add_constant(static_cast<T>(eval(a, b, c0)), src + off, n);
          return;
        }
        row.resize(n);
        std::array<uint64_t, kMaxDims> c = c0;
        for (uint64_t x = 0; x < n; ++x) {
          c[0] = c0[0] + x;
          row[x] = static_cast<T>(eval(a, b, c));
        }
        err.add(row.data(), src + off, n);
      });
    });
  }

  // Leaves at height 1 of the voxel-linear model only pay when coefficients are smaller
  // than the samples they replace.
  bool leaf_pays(const NodeBox& b, int height) const {
    if (height > 1 && o.model != Model::voxel_linear) return true;
    const uint64_t samples = tree.geometry().sample_count(b);
    return static_cast<uint64_t>(ncoef) * sample_size(h.coef_type) < samples * sample_size(v.type());
  }

  // Leaf or interior for every node the pruned tree keeps (state), with the report's leaf
  // count and largest leaf error. Decisions depend on the node alone, so disjoint subtrees
  // are decided side by side (EncodeOptions::threads) with the same result.
  void prune() {
    state.assign(tree.node_count(), kHidden);
    const int c = h.prune_height;
    struct Acc { uint64_t leaves = 0; double max_err = 0; };
    // Leaf or interior (state and acc); returns true for a leaf.
    auto decide = [&](std::size_t i, const NodeBox& b, int depth, Acc& acc) {
      const TreeNode& n = tree.node(i);
      bool leaf = false;
      // Nodes below the prune height have no leaf bit in the format (header Prune_Height):
      // they never become leaves, whatever the depth or region.
      if (n.height >= c) {
        if (limit_depth >= 0 && depth >= limit_depth) leaf = true;
        else if (outside_region(b)) leaf = true;
        else {
          const double w = weight(n);
          const double e = static_cast<double>(n.error) * w;
          leaf = e <= eps * (1 + 1e-12) && leaf_pays(b, n.height) && decoded_ok(i, b, w);
        }
      }
      if (leaf) {
        state[i] = kLeaf;
        acc.leaves++;
        acc.max_err = std::max(acc.max_err, static_cast<double>(n.error));
        return true;
      }
      state[i] = kInterior;
      return false;
    };
    // Preorder. Height-1 nodes (most of the tree) are decided from their parent, and get a
    // box only when they pass the error test (without region or depth limits, the test every
    // leaf needs first). Nodes at depth `defer_depth` go to `deferred` undecided.
    const BonGeometry& geo = tree.geometry();
    const bool cheap_h1 = !limit_region && limit_depth < 0;
    struct Todo { std::size_t index; NodeBox box; int depth; };
    auto walk = [&](std::vector<Todo>& stack, Acc& acc, int defer_depth, std::vector<Todo>* deferred) {
      while (!stack.empty()) {
        const Todo it = stack.back();
        stack.pop_back();
        if (it.depth == defer_depth) {
          deferred->push_back(it);
          continue;
        }
        if (decide(it.index, it.box, it.depth, acc)) continue;
        const TreeNode& n = tree.node(it.index);
        if (n.height <= 1) continue;
        const int nc = BonGeometry::child_count(n.branch);
        if (n.height == 2 && cheap_h1) {
          for (int cc = 0; cc < nc; ++cc) {
            const std::size_t ci = n.first_child + static_cast<std::size_t>(cc);
            const TreeNode& cn = tree.node(ci);
            if (1 < c || !(static_cast<double>(cn.error) * weight(cn) <= eps * (1 + 1e-12))) {
              state[ci] = kInterior;
              continue;
            }
            decide(ci, geo.child(it.box, 2, n.branch, static_cast<unsigned>(cc)), it.depth + 1, acc);
          }
          continue;
        }
        for (int cc = nc - 1; cc >= 0; --cc)
          stack.push_back({n.first_child + static_cast<std::size_t>(cc),
                           geo.child(it.box, n.height, n.branch, static_cast<unsigned>(cc)), it.depth + 1});
      }
    };
    // Subtrees at the tree builder's split depth are decided side by side.
    const unsigned threads = worker_threads(o.threads);
    const int defer_depth = split_depth(geo.units(), k, geo.root_height(), tree.node_count(), threads);
    std::vector<Todo> stack, deferred;
    stack.push_back({0, geo.root_box(), 0});
    Acc total;
    walk(stack, total, defer_depth, &deferred);
    if (!deferred.empty()) {
      const unsigned n = static_cast<unsigned>(std::min<std::size_t>(threads, deferred.size()));
      std::vector<Acc> accs(n);
      std::atomic<std::size_t> taken{0};
      run_on_threads(n, [&](unsigned t) {
        std::vector<Todo> st;
        for (std::size_t i; (i = taken.fetch_add(1)) < deferred.size();) {
          st.push_back(deferred[i]);
          walk(st, accs[t], -1, nullptr);
        }
      });
      for (const Acc& a : accs) {
        total.leaves += a.leaves;
        total.max_err = std::max(total.max_err, a.max_err);
      }
    }
    rep.leaves += total.leaves;
    rep.max_nodal_error = std::max(rep.max_nodal_error, total.max_err);
  }

  uint64_t kept_nodes() const {
    uint64_t n = 0;
    for (uint8_t s : state) n += s != kHidden;
    return n;
  }

  // Node budget (spec §9): the smallest bound, found by bisection on a log scale, whose
  // pruned tree keeps at most max_nodes nodes. The file then records that bound.
  Status fit_budget() {
    double lo = std::max(eps, h.sigma * 1e-9), hi = 0;
    for (std::size_t i = 0; i < tree.node_count(); ++i) hi = std::max(hi, static_cast<double>(tree.node(i).error));
    hi = std::max(hi * 2 + (h.max - h.min), lo * 2);
    auto try_eps = [&](double e) {
      eps = e;
      rep.leaves = 0;
      rep.max_nodal_error = 0;
      prune();
      return kept_nodes() <= o.max_nodes;
    };
    if (!try_eps(hi)) return {Error::invalid_argument, "node budget " + std::to_string(o.max_nodes) + " is below the smallest tree"};
    for (int it = 0; it < 40 && hi / lo > 1.0001; ++it) {
      const double mid = std::sqrt(lo * hi);
      if (try_eps(mid)) hi = mid; else lo = mid;
    }
    try_eps(hi);
    return Status::ok();
  }

  Record make_record(std::size_t i) const {
    Record r;
    const TreeNode& n = tree.node(i);
    r.branch = n.branch;
    r.importance = n.importance;
    r.error = n.error;
    r.flags = state[i] == kLeaf ? kRecordLeaf : 0;
    auto c = tree.coefficients(i);
    r.coef.resize(static_cast<std::size_t>(ncoef));
    for (int m = 0; m < ncoef; ++m) r.coef[static_cast<std::size_t>(m)] = c[static_cast<std::size_t>(m)];
    return r;
  }

  struct Item {
    std::size_t index;
    NodeBox box;
  };

  // Calls f(child) for each child of `it`, in child order (no allocation: pages visit
  // every node).
  template <class F>
  void for_children(const Item& it, F&& f) const {
    const TreeNode& n = tree.node(it.index);
    const int nc = BonGeometry::child_count(n.branch);
    for (int cc = 0; cc < nc; ++cc)
      f(Item{n.first_child + static_cast<std::size_t>(cc),
             tree.geometry().child(it.box, n.height, n.branch, static_cast<unsigned>(cc))});
  }
  template <class C>
  void push_children(const Item& it, C& out) const {
    for_children(it, [&](const Item& c) { out.push_back(c); });
  }

  // Leaves reproduce their samples exactly: pruned by the bound alone, and the bound (L-infinity
  // after rounding to integers) admits no error.
  bool leaves_exact = false;

  Status run(EncodeResult& out) {
    k = v.rank();
    const VolumeStats st = compute_stats(v);
    MDT_RETURN_IF_ERROR(check_finite(v));
    // Coefficients and nodal errors are float32 (spec §4, §6.1): f64 samples beyond its range
    // cannot be modelled (their variance may not even be finite in double).
    const double magnitude = std::max(std::fabs(st.min), std::fabs(st.max));
    if (v.type() == SampleType::f64 && magnitude > static_cast<double>(std::numeric_limits<float>::max())) {
      char buf[160];
      std::snprintf(buf, sizeof buf, "sample magnitude %.6g exceeds %.6g, the float32 range of the stored coefficients and nodal errors; rescale the volume",
                    magnitude, static_cast<double>(std::numeric_limits<float>::max()));
      return {Error::unsupported, buf};
    }
    eps = o.error * st.stddev;
    if (!std::isfinite(eps)) return {Error::invalid_argument, "error x sigma overflows"};
    // L2 errors come from sums of squares in binary64 (the divide-and-conquer of §4.3, not
    // scaled as the other Lq norms are): below its normal range (with 53 bits to spare) they
    // lose their precision, then vanish, and a node's error reads as 0 (f64 noise of sigma
    // 1e-170 under L2 at 0.05 sigma pruned to its mean: RMS 1.0 sigma).
    if (eps > 0 && o.norm_q == 2 && eps * eps < 0x1p-969) {
      char buf[256];
      std::snprintf(buf, sizeof buf, "the bound %.6g (error x sigma) is below %.3g, the least the L2 norm takes: its errors are sums of squares in double, kept 53 bits clear of underflow; rescale the volume or use another norm",
                    eps, std::sqrt(0x1p-969));
      return {Error::unsupported, buf};
    }
    TreeOptions to;
    to.model = o.model;
    to.inner_product = o.inner_product;
    to.norm_q = o.norm_q;
    to.importance = o.importance ? &*o.importance : nullptr;
    to.threads = o.threads;
    const bool centred = o.centred_tree && o.format_version >= 2;  // version 1: the paper's tree
    if (centred) to.pads = BonGeometry::centred_pads(v.dims(), model_convention(o.model));
    auto built = BonTree::build(v, to);
    if (!built) return built.status();
    tree = std::move(built.value());
    ncoef = tree.coefficients_per_node();
    progress.at(kProgressBuilt);

    const BonGeometry& g = tree.geometry();
    h.rank = k;
    h.type = v.type();
    h.model = o.model;
    h.convention = model_convention(o.model);
    h.inner_product = o.model == Model::cell_linear ? InnerProduct::integral : o.inner_product;
    h.coef_type = coefficient_type(o.model, v.type());
    // A float32 coefficient beyond its range (a linear model's slope over samples spanning
    // more than FLT_MAX: +-FLT_MAX side by side) would be clamped when stored, and the node's
    // error, computed from the unclamped fit, would not bound the stored model: every sample of
    // a coarser decode 0.35 sigma off. Refused as documented (codec.hpp, encode). A mean lies
    // within [Min, Max], checked above: only the linear models need the pass over every node.
    if (h.coef_type == SampleType::f32 && ncoef > 1)
      for (std::size_t i = 0; i < tree.node_count(); ++i)
        for (double c : tree.coefficients(i))
          if (!(std::fabs(c) <= static_cast<double>(std::numeric_limits<float>::max())))
            return {Error::unsupported,
                    "a model coefficient exceeds the float32 range it is stored in (samples spanning more than "
                    "3.4e38); rescale the volume"};
    h.root_height = g.root_height();
    int P = o.page_height;
    if (P == 0) P = auto_page_height(g, record_height);
    h.page_height = std::min(P, h.root_height);
    h.record_height = std::min(record_height, h.page_height);
    h.prune_height = (o.model == Model::cell_linear && o.cluster == 125) ? 2 : 1;
    h.flags = (o.importance ? kHeaderFlagImportance : 0) | (centred ? kHeaderFlagCentred : 0);
    // Limits that act: a region short of the volume on some axis, a depth some node that may
    // be a leaf (height >= prune height) reaches. (A whole-volume region or --max-depth 100
    // limited nothing, yet flagged the file and turned unpruned pages off.)
    if (o.region)
      for (std::size_t j = 0; j < o.region->lo.size(); ++j)
        limit_region = limit_region || o.region->lo[j] > 0 || o.region->hi[j] < v.dim(static_cast<int>(j));
    if (o.max_depth >= 0 && o.max_depth <= h.root_height - h.prune_height) limit_depth = o.max_depth;
    // A region or depth limit makes leaves that may miss the bound: the file says so (version 2).
    if (o.format_version >= 2 && (limit_region || limit_depth >= 0)) h.flags |= kHeaderFlagLimited;
    h.version = o.format_version;
    for (int j = 0; j < k; ++j) {
      h.dims[static_cast<std::size_t>(j)] = v.dim(j);
      h.spacing[static_cast<std::size_t>(j)] = v.spacing()[static_cast<std::size_t>(j)];
    }
    h.norm_q = o.norm_q;
    h.error = o.error;
    h.eps = eps;
    h.sigma = st.stddev;
    h.min = st.min;
    h.max = st.max;
    h.mean = st.mean;

    vstrides = make_strides(v.dims().data(), k);
    eval.conv = h.convention;
    eval.k = k;
    eval.ncoef = ncoef;
    eval.out_type = v.type();
    for (int j = 0; j < k; ++j) eval.flat[static_cast<std::size_t>(j)] = v.dim(j) == 1;

    const double eps_requested = eps;
    prune();
    if (o.max_nodes > 0 && kept_nodes() > o.max_nodes) MDT_RETURN_IF_ERROR(fit_budget());
    progress.at(kProgressPruned);
    h.eps = eps;
    // The threshold as requested (0.1, not 0.1 * sigma / sigma = 0.10000000000000002), unless
    // the node budget raised the bound.
    h.error = eps == eps_requested || !(h.sigma > 0) ? o.error : eps / h.sigma;
    leaves_exact = !o.importance && !limit_region && limit_depth < 0 &&
                   (eps == 0 || (!is_float(v.type()) && eps < 1 && o.norm_q != 2));
    // A layout changes the report and the node states (unpruned pages): the finer layouts of
    // the page budget start from these, as layout_auto's do.
    const EncodeReport rep0 = rep;
    const std::vector<uint8_t> state0 = o.page_height == 0 && o.page_budget > 0 ? state : std::vector<uint8_t>{};
    if (o.page_height == 0 && v.sample_count() <= kPageSearchSamples && h.page_height < h.root_height)
      MDT_RETURN_IF_ERROR(layout_auto(out));
    else
      MDT_RETURN_IF_ERROR(layout(out));
    if (o.page_height == 0 && o.page_budget > 0) return layout_finer(out, rep0, state0);
    return Status::ok();
  }

  // EncodeOptions::page_budget: from the automatic layout in `out`, lays the file out one page
  // height finer at a time while the file stays within the budget, and keeps the finest that
  // does (file and report). Sizes grow as pages shrink, so the first height over the budget
  // ends the search; pages stay at least 2 high (4^3 in 3-D).
  Status layout_finer(EncodeResult& out, const EncodeReport& base, const std::vector<uint8_t>& state0) {
    const double limit = (1.0 + o.page_budget) * static_cast<double>(out.bytes.size());
    Header best_h = h;
    EncodeReport best_rep = rep;
    std::vector<uint8_t> best_state = state;
    for (int P = h.page_height - 1; P >= 2; --P) {
      h.page_height = P;
      h.record_height = std::min(record_height, P);
      rep = base;
      state = state0;
      EncodeResult r;
      MDT_RETURN_IF_ERROR(layout(r));
      if (static_cast<double>(r.bytes.size()) > limit) break;
      out = std::move(r);
      best_h = h;
      best_rep = rep;
      best_state = state;
    }
    h = best_h;
    rep = best_rep;
    state = std::move(best_state);
    return Status::ok();
  }

  // Automatic page height on small volumes: page independence may cost far more than the
  // 15 % we allow (a mirror-symmetric field whose repeats lie in different pages). Lay the
  // file out as one page, then take the finest page height, from the default up, whose file
  // is within 15 % of that. Where that is the default, one step finer is also laid out: it is
  // taken when it too stays within the 15 % and the default gives fewer than 8 pages (then a
  // region decode reads most of the file whatever the region: a 1/8 region of a 64x64x93
  // volume in two 64^3 pages reads 74 %; headsq_quarter gets 12 pages instead of 2, 2-9 %
  // larger, and the 1/8 region reads about 19 %), or when it is no larger (Marschner-Lobb
  // 96^3 at 0.01 sigma: 27 pages of 32^3, 1.8 % smaller than 8 of 64^3).
  // The report and node states are those of the layout kept.
  // best searches the heights at balanced, then codes the layout it chose at best: its
  // candidates are compared as balanced's are, so best is balanced's layout coded harder
  // (best's own search could settle on finer pages that balanced's rejects, a larger file:
  // neghip voxel-linear at 0.1 sigma was 14,630 bytes in 40 pages at best, 13,199 in 8 at
  // balanced), and the search costs balanced's time.
  Status layout_auto(EncodeResult& out) {
    if (o.effort != Effort::best) return layout_search(out);
    const EncodeReport base = rep;
    const std::vector<uint8_t> state0 = state;
    const ProgressShare pages = page_progress;
    effort = Effort::balanced;
    page_progress = pages.part(0, 0.5);
    const Status searched = layout_search(out);
    effort = Effort::best;
    MDT_RETURN_IF_ERROR(searched);
    rep = base;
    state = state0;
    page_progress = pages.part(0.5, 1);
    return layout(out);
  }

  Status layout_search(EncodeResult& out) {
    const EncodeReport base = rep;
    // A layout changes node states (unpruned pages): each starts afresh.
    const std::vector<uint8_t> state0 = state;
    const int first = h.page_height, root = h.root_height;
    const ProgressShare pages = page_progress;
    int runs = 0;
    auto run_at = [&](int P, EncodeResult& r, bool records_above_pages = false) {
      page_progress = pages.run(runs++);
      h.page_height = P;
      h.record_height = records_above_pages ? P : std::min(record_height, P);
      rep = base;
      state = state0;
      return layout(r);
    };
    EncodeResult one;
    MDT_RETURN_IF_ERROR(run_at(root, one));
    // Pages never make a file larger than its input when one page does not (a 33x31 f32
    // noise field: 4,036 bytes as one page, 4,387 in 6 pages, for an input of 4,092).
    const double one_size = static_cast<double>(one.bytes.size()), native = static_cast<double>(v.byte_size());
    const double limit = std::min(1.15 * one_size, std::max(one_size, native));
    for (int P = first; P < root; ++P) {
      MDT_RETURN_IF_ERROR(run_at(P, out));
      // An automatic record height also tries these pages with records only above them
      // (H = P) before coarser pages: in-page records cost more in eight small pages than in
      // one (bolt lossless: 25,787 bytes in 8 pages with H = 4, 24,582 with H = P = 6, 21,849
      // as one page), and finer pages keep region decodes small.
      bool above = false;
      if (static_cast<double>(out.bytes.size()) > limit && o.record_height == 0 && h.record_height < P) {
        EncodeResult r;
        MDT_RETURN_IF_ERROR(run_at(P, r, true));
        if (static_cast<double>(r.bytes.size()) <= limit) {
          out = std::move(r);
          above = true;
        }
      }
      if (static_cast<double>(out.bytes.size()) > limit) continue;
      if (P != first || P - 1 < 1) return Status::ok();
      const bool few = rep.pages < kFewPages;
      const Header kept_h = h;
      EncodeReport kept_rep = rep;
      std::vector<uint8_t> kept_state = state;
      EncodeResult finer;
      MDT_RETURN_IF_ERROR(run_at(P - 1, finer, above));
      auto take = [&](const EncodeResult& f) {
        return static_cast<double>(f.bytes.size()) <= limit && (few || f.bytes.size() <= out.bytes.size());
      };
      if (take(finer)) {
        out = std::move(finer);
        return Status::ok();
      }
      // The finer step too may fit with records only above its pages (headsq_quarter at
      // 0.3 sigma: 16 pages within the budget instead of 2, whose 1/8 region read 51-62 %).
      if (!above && o.record_height == 0 && h.record_height < P - 1) {
        MDT_RETURN_IF_ERROR(run_at(P - 1, finer, true));
        if (take(finer)) {
          out = std::move(finer);
          return Status::ok();
        }
      }
      h = kept_h;
      rep = std::move(kept_rep);
      state = std::move(kept_state);
      return Status::ok();
    }
    return run_at(root, out);
  }
  static constexpr uint64_t kFewPages = 8;

  // Share of the samples a page owns that equal their x neighbour (within its rows).
  double repeat_share(const NodeBox& box) const {
    const OwnedRange r = owned_samples(tree.geometry(), box);
    if (r.empty() || r.hi[0] - r.lo[0] < 2) return 0;
    uint64_t same = 0, pairs = 0;
    dispatch_type(v.type(), [&]<class T>() {
      const T* p = v.as<T>();
      for_each_row(r, k, zero, vstrides, [&](const std::array<uint64_t, kMaxDims>&, uint64_t off, uint64_t n) {
        for (uint64_t i = 1; i < n; ++i) same += p[off + i] == p[off + i - 1];
        pairs += n - 1;
      });
    });
    return pairs ? static_cast<double>(same) / static_cast<double>(pairs) : 0;
  }
  static constexpr double kFastContextRepeats = 0.95;

  // One page encoder's buffers and coder: one per thread, reused from page to page.
  struct PageWork {
    PageCoder coder;
    PageInput in;  // its leaf lists hold up to a leaf per 8 samples
    std::vector<Item> frontier, level, next;
    std::vector<uint8_t> child_bits;
    PageWork(const BonGeometry& g, const Header& hh, const Volume& vol, const LeafEvaluator& ev)
        : coder(g, hh, vol, ev) {}
  };

  struct PageBuilt {
    std::vector<uint8_t> rec_stored;
    uint32_t rec_count = 0, rec_raw = 0;
    PageOutput po;
    uint64_t implicit_nodes = 0;
    std::size_t bytes() const { return rec_stored.size() + po.block.size(); }
  };

  // One page: its record block (heights H..P-1), implicit structure and sample block, from
  // the current node states.
  Status build_page(const Item& pr, PageWork& w, PageBuilt& out) {
    const int P = h.page_height, H = h.record_height;
    PageInput& in = w.in;
    in.leaves.box.clear();
    in.leaves.coef.clear();
    in.structure.clear();
    in.root_box = pr.box;
    in.leaves.ncoef = static_cast<std::size_t>(ncoef);
    // Records block (heights H..P-1) and the implicit structure (heights below H).
    ByteWriter recs;
    uint32_t rec_count = 0;
    std::vector<Item>& frontier = w.frontier;  // first implicit level
    frontier.clear();
    std::deque<Item> rq;
    std::vector<Item> kids;
    push_children(pr, kids);
    if (P > H) {
      for (auto& c : kids) rq.push_back(c);
      uint64_t renq = kids.size();
      while (!rq.empty()) {
        Item it = rq.front();
        rq.pop_front();
        Record r = make_record(it.index);
        const TreeNode& n = tree.node(it.index);
        if (state[it.index] == kLeaf) {
          quantized(it.index, in.leaves.add(it.box));
        } else if (n.height > H) {
          r.first_child = static_cast<uint32_t>(renq);
          push_children(it, rq);
          renq += static_cast<uint64_t>(BonGeometry::child_count(n.branch));
        } else if (n.height > 1) {
          push_children(it, frontier);
        }
        write_record(recs, h, r);
        rec_count++;
      }
    } else if (tree.node(pr.index).height > 1) {
      frontier = kids;
    }
    // Implicit part: BFS by level; one bit per node of height >= prune height.
    std::vector<uint8_t> bits;
    uint64_t nbits = 0;
    ByteWriter models;
    std::vector<Item>& level = w.level;
    std::vector<Item>& next = w.next;
    auto put_bit = [&](bool leaf) {
      if (nbits % 8 == 0) bits.push_back(0);
      if (leaf) bits.back() = static_cast<uint8_t>(bits.back() | (1u << (nbits % 8)));
      nbits++;
    };
    auto put_leaf = [&](const Item& it) {
      double* q = in.leaves.add(it.box);
      quantized(it.index, q);
      write_coefficients(models, h, q);  // already quantized: written as they are
    };
    level.assign(frontier.begin(), frontier.end());
    while (!level.empty()) {
      next.clear();
      if (tree.node(level.front().index).height == 2) {
        // The last two levels at once (height-1 nodes have no children): their bits follow
        // this level's and their models this level's leaves', as in a plain BFS, but only
        // the leaves among them get a box.
        std::vector<uint8_t>& child_leaf = w.child_bits;
        child_leaf.clear();
        for (const Item& it : level) {
          const bool is_leaf = state[it.index] == kLeaf;
          put_bit(is_leaf);
          out.implicit_nodes++;
          if (is_leaf) {
            put_leaf(it);
            continue;
          }
          const TreeNode& n = tree.node(it.index);
          const int nc = BonGeometry::child_count(n.branch);
          for (int cc = 0; cc < nc; ++cc) {
            const std::size_t ci = n.first_child + static_cast<std::size_t>(cc);
            const bool leaf = state[ci] == kLeaf;
            child_leaf.push_back(leaf);
            if (leaf) next.push_back(Item{ci, tree.geometry().child(it.box, 2, n.branch, static_cast<unsigned>(cc))});
          }
          out.implicit_nodes += static_cast<uint64_t>(nc);
        }
        if (h.prune_height == 1)
          for (uint8_t leaf : child_leaf) put_bit(leaf != 0);
        for (const Item& it : next) put_leaf(it);
        break;
      }
      for (const Item& it : level) {
        const TreeNode& n = tree.node(it.index);
        const bool is_leaf = state[it.index] == kLeaf;
        if (n.height >= h.prune_height) put_bit(is_leaf);
        if (is_leaf) put_leaf(it);
        else if (n.height > 1) push_children(it, next);
        out.implicit_nodes++;
      }
      std::swap(level, next);
    }
    in.structure.assign(bits.begin(), bits.end());
    in.structure.insert(in.structure.end(), models.bytes().begin(), models.bytes().end());
    in.eps = eps;
    in.leaves_exact = leaves_exact;
    PageOutput po;
    MDT_RETURN_IF_ERROR(w.coder.encode(in, po));
    out.rec_count = rec_count;
    out.rec_raw = static_cast<uint32_t>(recs.size());
    if (rec_count > 0) out.rec_stored = zlib_deflate(recs.bytes(), block_zlib_level(recs.bytes().size(), effort == Effort::fast));
    out.po = std::move(po);
    return Status::ok();
  }

  // Makes every node below page root `pr` interior (no leaves: all samples to the sample
  // codec). Returns how many leaves it removed; `saved` (optional) gets the previous states.
  uint64_t unprune(const Item& pr, std::vector<std::pair<std::size_t, uint8_t>>* saved) {
    uint64_t leaves = 0;
    std::vector<Item> stack;
    if (tree.node(pr.index).height > 1) push_children(pr, stack);  // height-1 nodes have none
    while (!stack.empty()) {
      const Item it = stack.back();
      stack.pop_back();
      if (saved) saved->emplace_back(it.index, state[it.index]);
      leaves += state[it.index] == kLeaf;
      state[it.index] = kInterior;
      if (tree.node(it.index).height > 1) push_children(it, stack);
    }
    return leaves;
  }

  Status layout(EncodeResult& out) {
    const int P = h.page_height;
    // ---- top records: BFS over kept nodes with height >= P ----
    ByteWriter top;
    ErrorSum err;  // of the decoded volume: leaves above the pages, then every page
    std::vector<Item> page_roots;
    std::deque<Item> q;
    q.push_back({0, tree.geometry().root_box()});
    uint64_t enqueued = 1, top_count = 0;
    while (!q.empty()) {
      Item it = q.front();
      q.pop_front();
      Record r = make_record(it.index);
      const TreeNode& n = tree.node(it.index);
      if (state[it.index] == kInterior) {
        if (n.height > P) {
          r.first_child = static_cast<uint32_t>(enqueued);
          push_children(it, q);
          enqueued += static_cast<uint64_t>(BonGeometry::child_count(n.branch));
        } else {
          r.first_child = static_cast<uint32_t>(page_roots.size());
          page_roots.push_back(it);
        }
      } else {
        leaf_error(it.index, it.box, err);
      }
      write_record(top, h, r);
      top_count++;
    }
    if (enqueued > std::numeric_limits<uint32_t>::max()) return {Error::invalid_argument, "too many nodes"};
    // A default Reader opens at most DecodeLimits::max_pages pages: a file with more is one it
    // refuses, so the encode stops here, before coding them (--page-height 1 on 151 M samples
    // coded 19 M pages for over 10 minutes).
    if (const uint64_t most = DecodeLimits{}.max_pages; page_roots.size() > most)
      return {Error::invalid_argument, "pages of height " + std::to_string(h.page_height) + " make " +
                                           std::to_string(page_roots.size()) + " pages, above the " +
                                           std::to_string(most) + " a default reader opens; choose a larger page height"};
    // Version 2 stores the top records as one zlib stream (format-spec §6.1).
    if (h.version >= 2) {
      std::vector<uint8_t> z = zlib_deflate(top.bytes(), 9);
      top.bytes() = std::move(z);
    }
    rep.record_nodes += top_count;
    rep.record_bytes += top.size();

    // ---- pages ----
    ByteWriter index, data;
    // A node budget the whole tree fits in limits nothing: unpruned pages cannot break it.
    const bool node_budget = o.max_nodes > 0 && tree.node_count() > o.max_nodes;
    const bool unprune_ok = !limit_region && limit_depth < 0 && !o.importance && !node_budget && o.try_unpruned_pages;
    // fast skips the second encode for the mean model; a k-linear leaf costs 2^k coefficients,
    // so there pruned pages alone were up to 25x balanced's file (headsq_quarter cell-linear
    // at 1 sigma) and grew as the bound loosened.
    const bool try_unpruned = unprune_ok && (effort != Effort::fast || h.model != Model::voxel_mean);
    // fast, float samples: one encode, of the unpruned page (the interpolating predictor wins
    // on smooth float fields, where leaves of constants cost the most; measured on the
    // generated and shared float volumes).
    const bool only_unpruned = unprune_ok && effort == Effort::fast && is_float(h.type);
    auto new_work = [&] {
      auto w = std::make_unique<PageWork>(tree.geometry(), h, v, eval);
      PageCoder& c = w->coder;
      c.choice = o.codec;
      c.zstd_level = o.zstd_level;
      c.lzma_preset = o.lzma_preset;
      c.zlib_level = o.zlib_level;
      c.prefer_zstd = o.prefer_zstd;
      c.effort = effort;
      c.entropy = o.entropy;
      return w;
    };
    // Candidate B of a page: see encode_page.
    auto try_unpruned_page = [&](const Item& pr, PageWork& w, PageBuilt& pb, uint64_t& removed) -> Status {
      PageCoder& coder = w.coder;
      // Candidate B: the page without leaves below its root, every sample left to the
      // sample codec. Interpolating predictors do better on smooth fields than a leaf's
      // constant, and leaf bits and models cost bytes: keep whichever page is smaller.
      std::vector<std::pair<std::size_t, uint8_t>> saved;
      const uint64_t leaves_in_page = unprune(pr, &saved);
      // A pruned page with no retained samples (every sample from leaves) has no codec or
      // predictor to repeat: its unpruned candidate searches like a first encode.
      if (leaves_in_page > 0) {
        PageBuilt pu;
        const bool all_leaves = pb.po.retained == 0;
        if (!all_leaves) coder.only = pb.po.codec;
        if (effort != Effort::best && !all_leaves) {
          coder.interp_hint = pb.po.interpolation;
          coder.entropy_hint = pb.po.predictive_mode;
        }
        const Status built = build_page(pr, w, pu);
        coder.only.reset();
        coder.interp_hint = 0;
        coder.entropy_hint = 0;
        MDT_RETURN_IF_ERROR(built);
        if (pu.bytes() < pb.bytes()) {
          pb = std::move(pu);
          removed += leaves_in_page;
          return Status::ok();
        }
      }
      for (const auto& [i, st] : saved) state[i] = st;
      return Status::ok();
    };
    // One page, from the node states below its root (which only it changes): the pruned
    // encode and, where allowed, the unpruned candidate (B) and the exact context candidate
    // (C). `removed`: the leaves it dropped.
    auto encode_page = [&](const Item& pr, PageWork& w, PageBuilt& pb, uint64_t& removed) -> Status {
      PageCoder& coder = w.coder;
      if (only_unpruned) removed += unprune(pr, nullptr);
      MDT_RETURN_IF_ERROR(build_page(pr, w, pb));
      // fast tries the unpruned page only where the context codec won: on label maps its
      // raster pass codes uniform regions for almost nothing, cheaper than their leaves, and
      // it is fast enough to run twice.
      const bool context_retry = unprune_ok && effort == Effort::fast && pb.po.codec == SampleCodec::context;
      if (try_unpruned || context_retry) MDT_RETURN_IF_ERROR(try_unpruned_page(pr, w, pb, removed));
      // Candidate C, lossy integer pages (a bound of 1 or more): the page as a lossless file
      // codes it, every sample exact in the context codec. Exact samples meet any bound, and on a
      // label map that is smaller than any lossy coding: frogtissue_crop was 57,232 bytes
      // lossless but 122,378 at 0.3 sigma, where the predictor's bins of 3 labels cost more
      // than the context codec's "equal to which neighbour".
      // fast tries it only on label-map-like pages, whose samples mostly repeat their x
      // neighbour (where the context codec can win): on the embryo scan (84 % repeats) it
      // never won, and made fast's 0.1 sigma encode 1.5x slower.
      if (unprune_ok && !is_float(h.type) && !(eps < 1) && o.codec == CodecChoice::auto_select &&
          pb.po.codec != SampleCodec::context &&
          (effort != Effort::fast || repeat_share(pr.box) >= kFastContextRepeats)) {
        std::vector<std::pair<std::size_t, uint8_t>> saved;
        const uint64_t leaves_in_page = unprune(pr, &saved);
        PageBuilt pc;
        coder.only = SampleCodec::context;
        const Status built = build_page(pr, w, pc);
        coder.only.reset();
        MDT_RETURN_IF_ERROR(built);
        if (pc.po.codec == SampleCodec::context && pc.bytes() < pb.bytes()) {
          pb = std::move(pc);
          removed += leaves_in_page;
          return Status::ok();
        }
        // The exact page in LZMA2, as a lossless file codes the volumes where LZ matches
        // win (bolt at 0.02 sigma: 25,963 bytes in 8 lossy pages, 24,879 lossless).
        if (o.lzma_preset >= 0 && effort != Effort::fast) {
          coder.only = SampleCodec::lzma;
          coder.lzma_beat = pb.bytes();
          const Status lz = build_page(pr, w, pc);
          coder.only.reset();
          coder.lzma_beat = 0;
          MDT_RETURN_IF_ERROR(lz);
          if (pc.po.codec == SampleCodec::lzma && pc.bytes() < pb.bytes()) {
            pb = std::move(pc);
            removed += leaves_in_page;
            return Status::ok();
          }
        }
        for (const auto& [i, st] : saved) state[i] = st;
      }
      return Status::ok();
    };
    // Pages are independent: with threads, each worker takes the next page not yet taken.
    // The file is the same for every thread count (each page's bytes depend on it alone, and
    // they are assembled in page order below).
    const std::size_t npages = page_roots.size();
    std::vector<PageBuilt> built(npages);
    std::vector<uint64_t> removed(npages, 0);
    const unsigned nthreads = static_cast<unsigned>(std::min<std::size_t>(worker_threads(o.threads), npages));
    const double per_page = npages > 0 ? 1.0 / static_cast<double>(npages) : 1.0;
    if (nthreads <= 1) {
      auto w = new_work();
      for (std::size_t i = 0; i < npages; ++i) {
        MDT_RETURN_IF_ERROR(encode_page(page_roots[i], *w, built[i], removed[i]));
        page_progress.at(static_cast<double>(i + 1) * per_page);
      }
    } else {
      std::vector<Status> status(npages);
      std::atomic<std::size_t> next{0}, finished{0};
      std::atomic<bool> stop{false};
      run_on_threads(nthreads, [&](unsigned t) {
        auto w = new_work();
        for (std::size_t i; !stop.load(std::memory_order_relaxed) && (i = next.fetch_add(1)) < npages;) {
          status[i] = encode_page(page_roots[i], *w, built[i], removed[i]);
          if (!status[i]) stop = true;
          const std::size_t done = finished.fetch_add(1) + 1;
          if (t == 0) page_progress.at(static_cast<double>(done) * per_page);  // the calling thread only
        }
      });
      // Pages are taken in order, so every page before the first failure has been coded:
      // the error reported is the one a single thread would report.
      for (const Status& st : status) MDT_RETURN_IF_ERROR(st);
    }
    for (std::size_t pi = 0; pi < npages; ++pi) {
      PageBuilt& pb = built[pi];
      rep.leaves -= removed[pi];
      const uint32_t rec_count = pb.rec_count;
      const std::vector<uint8_t>& rec_stored = pb.rec_stored;
      const PageOutput& po = pb.po;
      rep.nodes += pb.implicit_nodes;
      err.merge(po.sse, po.max_abs);

      PageIndexEntry e;
      e.offset = data.size();
      e.record_count = rec_count;
      e.records_stored = static_cast<uint32_t>(rec_stored.size());
      e.records_raw = pb.rec_raw;
      e.records_crc = rec_count > 0 ? crc32(rec_stored) : 0;
      e.samples_stored = static_cast<uint32_t>(po.block.size());
      e.samples_crc = crc32(po.block);
      data.raw(rec_stored.data(), rec_stored.size());
      data.raw(po.block.data(), po.block.size());
      if (h.version >= 2) {  // compact entry (format-spec §6.2): offsets and raw sizes implied
        index.varint(e.records_stored);
        index.varint(e.samples_stored);
        index.varint(e.record_count);
        if (e.records_stored > 0) index.u32(e.records_crc);
        index.u32(e.samples_crc);
      } else {
        index.u64(e.offset);
        index.u32(e.records_stored);
        index.u32(e.records_raw);
        index.u32(e.samples_stored);
        index.u32(e.record_count);
        index.u32(e.records_crc);
        index.u32(e.samples_crc);
      }
      rep.record_nodes += rec_count;
      rep.record_bytes += rec_stored.size();
      rep.retained_samples += po.retained;
      rep.pages_by_codec[static_cast<std::size_t>(po.codec)]++;
      pb = PageBuilt{};  // its bytes are in `data` now
    }
    rep.nodes += rep.record_nodes;
    rep.pages = page_roots.size();
    rep.page_height = h.page_height;

    // ---- assemble: header | section table | top | page index | page data | optional ----
    h.top_nodes = top_count;
    h.pages = page_roots.size();
    std::vector<uint8_t> imp_text;
    if (o.importance) {
      std::string s;
      for (const auto& p : o.importance->points()) {
        char buf[96];
        std::snprintf(buf, sizeof buf, "%.17g %.17g\n", p.value, p.importance);
        s += buf;
      }
      imp_text.assign(s.begin(), s.end());
    }
    const std::vector<uint8_t> frame = v.frame() ? write_space_frame(*v.frame()) : std::vector<uint8_t>{};
    const std::vector<uint8_t> meta = v.metadata().empty() ? std::vector<uint8_t>{} : write_metadata(v.metadata());
    const std::vector<uint8_t> axes = v.axes().empty() ? std::vector<uint8_t>{} : write_axes(v.axes());
    const std::vector<uint8_t> sinfo = v.sample_info().empty() ? std::vector<uint8_t>{} : write_sample_info(v.sample_info());
    std::vector<SectionEntry> secs;
    const uint32_t nsec = 3 + (imp_text.empty() ? 0 : 1) + (frame.empty() ? 0 : 1) + (meta.empty() ? 0 : 1) +
                          (axes.empty() ? 0 : 1) + (sinfo.empty() ? 0 : 1);
    h.section_count = nsec;
    h.section_table_offset = kHeaderSize;
    uint64_t off = kHeaderSize + nsec * kSectionEntrySize + 4;
    auto add = [&](uint32_t type, uint32_t flags, const std::vector<uint8_t>& b, bool with_crc) {
      secs.push_back({type, flags, off, b.size(), with_crc ? crc32(b) : 0u});
      off += b.size();
    };
    add(kSectionTopNodes, 0, top.bytes(), true);
    add(kSectionPageIndex, 0, index.bytes(), true);
    add(kSectionPageData, 0, data.bytes(), false);  // covered by per-page checksums
    if (!imp_text.empty()) add(kSectionImportance, kSectionFlagOptional, imp_text, true);
    if (!frame.empty()) add(kSectionSpaceFrame, kSectionFlagOptional, frame, true);
    if (!meta.empty()) add(kSectionMetadata, kSectionFlagOptional, meta, true);
    if (!axes.empty()) add(kSectionAxes, kSectionFlagOptional, axes, true);
    if (!sinfo.empty()) add(kSectionSampleInfo, kSectionFlagOptional, sinfo, true);

    ByteWriter f;
    write_header(f, h);
    const std::size_t table_start = f.size();
    for (const auto& s : secs) {
      f.u32(s.type);
      f.u32(s.flags);
      f.u64(s.offset);
      f.u64(s.size);
      f.u32(s.crc);
      f.u32(0);
    }
    f.u32(crc32(std::span<const uint8_t>(f.bytes().data() + table_start, nsec * kSectionEntrySize)));
    f.raw(top.bytes().data(), top.size());
    f.raw(index.bytes().data(), index.size());
    f.raw(data.bytes().data(), data.size());
    f.raw(imp_text.data(), imp_text.size());
    f.raw(frame.data(), frame.size());
    f.raw(meta.data(), meta.size());
    f.raw(axes.data(), axes.size());
    f.raw(sinfo.data(), sinfo.size());

    // ---- achieved ----
    rep.input_bytes = v.byte_size();
    rep.output_bytes = f.size();
    rep.ratio = rep.output_bytes ? static_cast<double>(rep.input_bytes) / static_cast<double>(rep.output_bytes) : 0;
    rep.sigma = h.sigma;
    rep.eps = eps;
    rep.error = eps == o.error * h.sigma ? o.error : h.error;  // the option itself unless a budget raised it
    const uint64_t n = v.sample_count();
    rep.rmse = n ? static_cast<double>(std::sqrt(err.sse() / static_cast<long double>(n))) : 0;
    rep.max_abs_error = err.max_abs();
    out.bytes = std::move(f.bytes());
    out.report = rep;
    return Status::ok();
  }
};

}  // namespace

namespace {
// True if every sample's importance byte is 255 (weight 1): the function is above 254/255
// over the data's whole range, so weighting would change no node's error.
bool weighs_nothing(const ImportanceFunction& f, const Volume& v) {
  const VolumeStats st = compute_stats(v);
  double lowest = std::min(f(st.min), f(st.max));
  for (const auto& p : f.points())
    if (p.value > st.min && p.value < st.max) lowest = std::min(lowest, p.importance);
  return ImportanceFunction::to_byte(lowest) == 255;
}

Result<EncodeResult> encode_unguarded(const Volume& v, const EncodeOptions& given) {
  MDT_RETURN_IF_ERROR(validate(v, given));
  // No file is smaller than its header and a section table of the three required sections
  // (format-spec §5, §6): a budget below that is refused at once, not after two encodes (a
  // 512^3 volume took 2 minutes to say --max-bytes 1 was too small).
  constexpr uint64_t kLeastFile = kHeaderSize + 3 * kSectionEntrySize + 4;
  if (given.max_bytes > 0 && given.max_bytes < kLeastFile)
    return Status(Error::invalid_argument, "byte budget " + std::to_string(given.max_bytes) + " is below " +
                                               std::to_string(kLeastFile) +
                                               " bytes, the least any .mdt file takes (its header and section table)");
  // An importance function of 1 over the data's range asks for no pruning: the file is
  // encoded unweighted (FileInfo::importance_weighted says so), with unpruned pages, which
  // weighting turns off (a constant-1 function made files up to 14.6x larger).
  EncodeOptions adjusted;
  const bool drop = given.importance && weighs_nothing(*given.importance, v);
  // An error of -0 is 0: the header and the report say 0, not -0.
  const bool negative_zero = given.error == 0 && std::signbit(given.error);
  if (drop || negative_zero) {
    adjusted = given;
    if (drop) adjusted.importance.reset();
    if (negative_zero) adjusted.error = 0.0;
  }
  const EncodeOptions& opt = drop || negative_zero ? adjusted : given;
  double reported = 0;
  const ProgressShare whole{&opt.progress, &reported, 0, 1};
  int runs = 0;
  auto once = [&](const EncodeOptions& o, EncodeResult& r) {
    // A byte budget runs an open-ended series of encodes; otherwise one takes the whole.
    Encoder e(v, o, opt.max_bytes == 0 ? whole : whole.run(runs++));
    return e.run(r);
  };
  auto finished = [&](EncodeResult&& r) -> Result<EncodeResult> {
    whole.at(1);
    return std::move(r);
  };
  EncodeResult r;
  MDT_RETURN_IF_ERROR(once(opt, r));
  if (opt.max_bytes == 0 || r.bytes.size() <= opt.max_bytes) return finished(std::move(r));
  // Byte budget: bisection on the relative threshold over whole encodes.
  const double sigma = r.report.sigma;
  if (!(sigma > 0))  // constant: every bound gives this file
    return Status(Error::invalid_argument, "byte budget " + std::to_string(opt.max_bytes) + " is below the smallest file (" +
                                               std::to_string(r.bytes.size()) + " bytes; the volume is constant)");
  EncodeOptions o = opt;
  double lo = std::max(opt.error, 1e-6), hi = std::max(lo * 2, (compute_stats(v).max - compute_stats(v).min) / sigma);
  o.error = hi;
  EncodeResult best;
  MDT_RETURN_IF_ERROR(once(o, best));
  if (best.bytes.size() > opt.max_bytes)
    return Status(Error::invalid_argument, "byte budget " + std::to_string(opt.max_bytes) + " is below the smallest file (" +
                                               std::to_string(best.bytes.size()) + " bytes)");
  for (int it = 0; it < 16 && hi / lo > 1.01; ++it) {
    o.error = std::sqrt(lo * hi);
    EncodeResult t;
    MDT_RETURN_IF_ERROR(once(o, t));
    if (t.bytes.size() <= opt.max_bytes) { hi = o.error; best = std::move(t); } else { lo = o.error; }
  }
  return finished(std::move(best));
}
}  // namespace

Result<EncodeResult> encode(const Volume& v, const EncodeOptions& opt) {
  return out_of_memory_is_an_error("encoding", [&] { return encode_unguarded(v, opt); });
}

Result<EncodeReport> encode_to_file(const Volume& v, const EncodeOptions& opt, const std::string& path) {
  auto r = encode(v, opt);
  if (!r) return r.status();
  MDT_RETURN_IF_ERROR(write_file_atomic(path, r->bytes));
  return r->report;
}

}  // namespace mdt
