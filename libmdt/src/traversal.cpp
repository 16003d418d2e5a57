// Selective traversal (paper §5) on top of the reader's walker.
#include "mdt/traversal.hpp"

#include <cmath>

#include "internal/out_of_memory.hpp"
#include "internal/reader_impl.hpp"
#include "internal/threads.hpp"

namespace mdt {

using namespace detail;

namespace {

struct Setup {
  int k = 0;
  std::array<int, 3> axes{};
  std::array<bool, 3> axis_present{};
  std::array<uint64_t, kMaxDims> lo{}, hi{};
  std::array<bool, kMaxDims> fixed{};
  std::array<uint64_t, kMaxDims> fixed_value{};
};

Status make_setup(const Reader::Impl& m, const TraversalOptions& o, Setup& s) {
  auto finite_non_negative = [](double x) { return x >= 0 && std::isfinite(x); };
  for (double c : o.view_dir)
    if (!std::isfinite(c)) return {Error::invalid_argument, "view direction must be finite (zero: index order)"};
  if (!finite_non_negative(o.error)) return {Error::invalid_argument, "error threshold must be finite and >= 0"};
  if (!finite_non_negative(o.coverage_pixels))
    return {Error::invalid_argument, "coverage pixels must be finite and >= 0 (0: off)"};
  if (o.coverage_pixels > 0 && !o.projected_pixels)
    return {Error::invalid_argument, "coverage pixels need projected_pixels (the projected area of a box)"};
  if (!finite_non_negative(o.time_budget_ms))
    return {Error::invalid_argument, "time budget must be finite and >= 0 ms (0: none)"};
  if (!finite_non_negative(o.cost_per_node_ms))
    return {Error::invalid_argument, "cost per node must be finite and >= 0 ms (0: unknown)"};
  if (o.max_depth < -1) return {Error::invalid_argument, "max depth must be >= 0 or -1"};
  s.k = m.h.rank;
  for (int j = 0; j < kMaxDims; ++j) { s.lo[j] = 0; s.hi[j] = j < s.k ? m.h.dims[j] : 1; }
  if (o.region) {
    MDT_RETURN_IF_ERROR(check_region(*o.region, std::span<const uint64_t>(m.h.dims.data(), static_cast<std::size_t>(s.k))));
    for (std::size_t j = 0; j < o.region->lo.size(); ++j) {
      s.lo[j] = o.region->lo[j];
      s.hi[j] = o.region->hi[j];
    }
  }
  // Imaged axes are axes of the file, each once, or flat ones (k..k+2), drawn one unit thick: a
  // file of fewer than 3 axes images its missing ones so, and a slice of a cell-model file
  // images its sliced axis so while fixing it at the slice (the cells' plane, not a slab).
  const int imageable = s.k + 3;
  std::array<bool, kMaxDims + 3> listed{};
  std::array<bool, kMaxDims> imaged{};
  for (int a = 0; a < 3; ++a) {
    const int ax = o.imaged_axes[a];
    if (ax < 0 || ax >= imageable)
      return {Error::invalid_argument, "imaged axis " + std::to_string(ax) + " is out of range 0.." + std::to_string(imageable - 1)};
    if (listed[ax]) return {Error::invalid_argument, "imaged axis " + std::to_string(ax) + " is listed twice"};
    listed[ax] = true;
    s.axes[a] = ax;
    s.axis_present[a] = ax < s.k;
    if (ax < s.k) imaged[ax] = true;
  }
  for (auto [axis, value] : o.fixed) {
    if (axis < 0 || axis >= s.k || value >= m.h.dims[axis])
      return {Error::invalid_argument, "fixed axis " + std::to_string(axis) + "=" + std::to_string(value) + " is outside the volume"};
    if (imaged[axis]) return {Error::invalid_argument, "axis " + std::to_string(axis) + " is both imaged and fixed"};
    if (s.fixed[axis])
      return {Error::invalid_argument, "axis " + std::to_string(axis) + " is fixed twice (at " +
                                           std::to_string(s.fixed_value[axis]) + " and " + std::to_string(value) + ")"};
    if (value < s.lo[axis] || value >= s.hi[axis])  // the region's range on that axis
      return {Error::invalid_argument, "fixed index " + std::to_string(value) + " is outside the region range " +
                                           std::to_string(s.lo[axis]) + ":" + std::to_string(s.hi[axis]) + " of axis " +
                                           std::to_string(axis)};
    s.fixed[axis] = true;
    s.fixed_value[axis] = value;
  }
  // Axes neither imaged nor fixed: at their first index (in the region).
  for (int j = 0; j < s.k; ++j)
    if (!imaged[j] && !s.fixed[j]) { s.fixed[j] = true; s.fixed_value[j] = s.lo[j]; }
  for (int j = 0; j < s.k; ++j)
    if (s.fixed[j]) { s.lo[j] = s.fixed_value[j]; s.hi[j] = s.fixed_value[j] + 1; }
  return Status::ok();
}

}  // namespace

namespace {
Result<TraversalStats> traverse_unguarded(Reader& reader, const TraversalOptions& o,
                                          const std::function<void(const DrawNode&)>& draw) {
  Reader::Impl& m = *reader.impl();
  Setup s;
  MDT_RETURN_IF_ERROR(make_setup(m, o, s));
  if (!o.keep_page_cache) m.drop_cache();
  // The cache budget, for this call: pages cached by earlier calls join its order (in page
  // order, older than any this call walks) and the cache is trimmed to it at once.
  struct BudgetReset {
    Reader::Impl& m;
    ~BudgetReset() { m.cache_budget = 0; }
  } budget_reset{m};
  m.cache_budget = o.keep_page_cache ? o.page_cache_bytes : 0;
  ++m.frame_id;
  if (m.cache_budget > 0) {
    for (auto& [p, ps] : m.cache)
      if (ps->lru_stamp == 0) m.touch_page(p, false);
    m.trim_cache();
  }
  const DecodeStats before = m.stats;
  TraversalStats ts;
  const double bound = o.error * m.h.sigma;
  const bool cell = m.h.convention == Convention::cell;

  auto draw_box = [&](const NodeView& v, std::array<double, 3>& lo, std::array<double, 3>& hi) {
    for (int a = 0; a < 3; ++a) {
      if (!s.axis_present[a]) { lo[a] = 0; hi[a] = 1; continue; }
      const int j = s.axes[a];
      lo[a] = v.box.lo[j];
      hi[a] = v.box.hi[j];
      if (cell && m.h.dims[j] == 1) { lo[a] = 0; hi[a] = 1; }
    }
  };

  // The walker's callbacks outlive this call (the walker is returned, then run): they take
  // the parameters by value and the counter by address, never references to this frame.
  // A counting pass stops walking once it has counted more than `limit` nodes (the budget's
  // count; the deeper level then does not fit whatever the rest holds).
  // held_back (counting passes, optional): counts the nodes the depth limit stopped that the
  // other criteria would have refined (none: a deeper limit draws the same nodes).
  // TraversalOptions::progress: the share of the walked samples (region and slice) whose nodes
  // the drawing pass has finished, drawn or skipped; owned sample ranges tile the volume, so
  // it reaches 1 with the last node. Called when the whole percentage grows.
  double progress_total = 1, progress_done = 0;
  int progress_shown = -1;
  for (int j = 0; j < s.k; ++j) progress_total *= static_cast<double>(s.hi[j] - s.lo[j]);
  auto advance = [&](const NodeView& v) {
    // The node's owned samples in the walked range, as decide clips them.
    const OwnedRange r = owned_samples(m.geom, v.box);
    double n = 1;
    for (int j = 0; j < s.k; ++j) {
      const uint64_t lo = std::max(r.lo[j], s.lo[j]), hi = std::min(r.hi[j], s.hi[j]);
      n *= hi > lo ? static_cast<double>(hi - lo) : 0.0;
    }
    progress_done += n;
    const int pct = static_cast<int>(std::min(99.0, 100.0 * progress_done / progress_total));
    if (pct > progress_shown) {
      progress_shown = pct;
      o.progress(pct / 100.0);
    }
  };
  auto make_walker = [&](int max_depth, bool count_only, uint64_t& drawn_ref, uint64_t limit = UINT64_MAX,
                         uint64_t* held_back = nullptr) {
    uint64_t* const counter = &drawn_ref;
    Walker w{m, {}, {}, {}, true};
    for (int a = 0; a < 3; ++a)
      if (s.axis_present[a]) w.flip[s.axes[a]] = o.view_dir[a] > 0;
    w.decide = [&, max_depth, count_only, counter, limit, held_back](const NodeView& v) -> int {
      if (count_only && *counter > limit) return 0;
      OwnedRange r = owned_samples(m.geom, v.box);
      for (int j = 0; j < s.k; ++j) { r.lo[j] = std::max(r.lo[j], s.lo[j]); r.hi[j] = std::min(r.hi[j], s.hi[j]); }
      if (r.empty()) return 0;
      if (!count_only) ts.nodes_visited++;
      std::array<double, 3> lo{}, hi{};
      draw_box(v, lo, hi);
      if (o.visible && !o.visible(lo, hi)) return 0;
      if (v.sample_level || v.file_leaf || v.exact_model) return 1;
      const bool at_limit = max_depth >= 0 && v.depth >= max_depth;
      if (at_limit && held_back == nullptr) return 1;
      double e = m.cut_error(v, bound, false);
      if (o.use_importance) e *= v.importance / 255.0;
      if (o.coverage_pixels > 0 && o.projected_pixels) {
        const double px = o.projected_pixels(lo, hi);
        if (px < o.coverage_pixels) e *= std::max(0.0, px) / o.coverage_pixels;
      }
      const bool refine = !(e <= bound);
      if (at_limit) {
        if (refine) ++*held_back;
        return 1;
      }
      return refine ? 2 : 1;
    };
    w.emit = [&, counter, count_only](const NodeView& v) {
      ++*counter;
      if (count_only) return;
      DrawNode d;
      draw_box(v, d.lo, d.hi);
      d.height = v.height;
      d.depth = v.depth;
      d.error = v.error;
      d.importance = v.importance;
      if (v.sample_level && v.page) {
        const PageState& ps = *v.page;
        std::array<uint64_t, kMaxDims> gd{};
        for (int j = 0; j < s.k; ++j) gd[j] = ps.grid_range.hi[j] - ps.grid_range.lo[j];
        const Strides gs = make_strides(gd.data(), s.k);
        auto at = [&](unsigned corner) {
          uint64_t off = 0;
          for (int j = 0; j < s.k; ++j) {
            uint64_t c = s.fixed[j] ? s.fixed_value[j] : v.box.lo[j];
            if (cell && !s.fixed[j] && m.h.dims[j] > 1) {
              for (int a = 0; a < 3; ++a)
                if (s.axis_present[a] && s.axes[a] == j && (corner >> a) & 1u) c = v.box.hi[j];
            }
            off += (c - ps.grid_range.lo[j]) * gs[j];
          }
          return ps.grid.get(off);
        };
        if (!cell) {
          d.constant = true;
          d.corner.fill(at(0));
        } else {
          for (unsigned c = 0; c < 8; ++c) d.corner[c] = at(c);
        }
      } else if (m.h.model == Model::voxel_mean) {
        d.constant = true;
        d.corner.fill(v.coef[0]);
      } else {
        const NodeBox& b = v.box;
        for (unsigned c = 0; c < 8; ++c) {
          double x[kMaxDims] = {};
          for (int j = 0; j < s.k; ++j) {
            if (m.h.dims[j] == 1) { x[j] = 0; continue; }
            const double centre = 0.5 * (static_cast<double>(b.lo[j]) + static_cast<double>(b.hi[j]));
            if (s.fixed[j]) {
              x[j] = centred(m.h.convention, b, j, s.fixed_value[j], false);
              continue;
            }
            double pos = b.lo[j];
            for (int a = 0; a < 3; ++a)
              if (s.axis_present[a] && s.axes[a] == j && (c >> a) & 1u) pos = b.hi[j];
            x[j] = pos - centre;
          }
          d.corner[c] = eval_klinear(v.coef, s.k, x);
        }
      }
      draw(d);
    };
    if (!count_only && o.progress)
      w.decide = [inner = std::move(w.decide), &advance](const NodeView& v) -> int {
        const int verdict = inner(v);
        if (verdict != 2) advance(v);  // drawn or skipped: its samples are done
        return verdict;
      };
    return w;
  };
  auto run_pass = [&](int max_depth, bool count_only, uint64_t& drawn, uint64_t limit = UINT64_MAX,
                      uint64_t* held_back = nullptr) -> Status {
    return make_walker(max_depth, count_only, drawn, limit, held_back).run();
  };

  int max_depth = o.max_depth;
  if (o.time_budget_ms > 0 && o.cost_per_node_ms > 0) {
    int chosen = 0;
    // The most nodes that fit; a pass that counts more stops there (it cost as much as the
    // whole next level: up to 8x the nodes of the level drawn).
    const double fit = std::floor(o.time_budget_ms / o.cost_per_node_ms);
    const uint64_t limit = fit >= 1e18 ? UINT64_MAX : static_cast<uint64_t>(fit);
    for (int d = 0; d <= m.h.root_height + 1; ++d) {
      if (max_depth >= 0 && d > max_depth) break;
      uint64_t n = 0, held_back = 0;
      MDT_RETURN_IF_ERROR(run_pass(d, true, n, limit, &held_back));
      if (static_cast<double>(n) * o.cost_per_node_ms > o.time_budget_ms && d > 0) break;
      chosen = d;
      // A depth that held no node back draws what every deeper one does: it is the depth used
      // (it was reported as root height + 1, below every node). Not "as many nodes as the
      // depth before": in a region one node a level can be drawn at every depth, each finer.
      if (held_back == 0) break;
    }
    max_depth = chosen;
  }
  // A limit below the deepest nodes (the samples, at the root height) limits nothing: the
  // deepest depth is reported, not the request (a request of 9 on a tree 8 deep said 9).
  ts.max_depth_used = max_depth >= 0 ? std::min(max_depth, m.h.root_height) : max_depth;
  uint64_t drawn = 0;
  struct PlanReset {
    Reader::Impl& m;
    ~PlanReset() { m.clear_plan(); }
  } plan_reset{m};
  if (const unsigned nthreads = worker_threads(o.threads); nthreads > 1) {
    uint64_t counted = 0;
    m.plan_by_dry_run(make_walker(max_depth, true, counted), nthreads);
  }
  // The frame itself drops each page once its subtree is drawn (a depth-first walk never
  // returns to it), unless the caller keeps the cache: a one-off frame then holds one page's
  // samples and rebuilt tree at a time, not every page's (embryo 256^3, lossless: 290 MB of
  // which Mesa 107 MB, pages the rest).
  Walker frame = make_walker(max_depth, false, drawn);
  frame.release_pages = !o.keep_page_cache;
  MDT_RETURN_IF_ERROR(frame.run());
  if (o.progress) o.progress(1.0);
  ts.nodes_drawn = drawn;
  ts.bytes_read = m.stats.bytes_read - before.bytes_read;
  ts.pages_decoded = m.stats.pages_decoded - before.pages_decoded;
  return ts;
}
}  // namespace

Result<TraversalStats> traverse(Reader& reader, const TraversalOptions& o,
                                const std::function<void(const DrawNode&)>& draw) {
  if (!reader.is_open()) return Status(Error::invalid_argument, "the reader has no open file");
  if (!draw) return Status(Error::invalid_argument, "the draw callback is empty");
  auto r = out_of_memory_is_an_error("traversing", [&] { return traverse_unguarded(reader, o, draw); });
  if (!r && r.code() == Error::limit_exceeded) reader.impl()->drop_cache();
  return r;
}

}  // namespace mdt
