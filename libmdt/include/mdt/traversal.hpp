// Selective traversal (paper §5) over an open .mdt file: decides node by node whether to
// draw a node as one object or descend, and hands the drawn nodes to a callback in
// back-to-front order. Reads only the pages of nodes it visits; below the record height it
// rebuilds models and errors from the decoded page by the same divide-and-conquer.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <optional>
#include <vector>

#include "mdt/codec.hpp"

namespace mdt {

// One drawn region, in the three imaged dimensions, in sample-index coordinates:
// voxel models: the box [lo, hi] spans voxel edges (sample p occupies [p, p+1]);
// cell model: the box spans sample positions (cell between samples p and p+1 is [p, p+1]).
struct DrawNode {
  std::array<double, 3> lo{}, hi{};
  // Model values at the 8 box corners, corner c = (bit0: x hi, bit1: y hi, bit2: z hi), in
  // double: every sample value exactly, and a model's value without rounding to float, so
  // f64 data of any magnitude (1e-300 as well as 1e+300) reaches the transfer function.
  std::array<double, 8> corner{};
  bool constant = false;  // mean model: every corner equals corner[0]
  int height = 0;         // 0 = a single voxel (mean) or cell (cell model)
  int depth = 0;
  double error = 0;       // nodal error in data units (0 for sample-level items)
  uint8_t importance = 255;
};

// traverse() refuses a numeric option that is NaN, infinite or negative (max_depth: below -1;
// view_dir: any component not finite), coverage weighting without projected_pixels, and an
// empty draw callback, with invalid_argument naming it.
struct TraversalOptions {
  // 1. Model error threshold, relative to sigma: draw a node when its (weighted) nodal
  //    error <= error * sigma. 0 = descend until a node with no error. Nodes rebuilt from a
  //    lossy page's decoded samples count their error against those plus the part of the
  //    file's bound that error * sigma covers (format-spec/mdt-format.md §8), so above the
  //    file's threshold a drawn node's model is within error * sigma of the original, as the
  //    nodal errors measure it: of the model before its coefficients were stored. The stored
  //    model adds its rounding on top (§8's `m`, which Reader::decode counts and traversal
  //    does not): up to 0.5 for a mean stored at an integer sample type, a float rounding
  //    otherwise. DrawNode::error is that nodal error.
  double error = 0;
  // 2. Importance weighting: nodal error is multiplied by importance/255 first.
  bool use_importance = false;
  // 3. Pixel coverage weighting: nodes projecting to fewer than `coverage_pixels` pixels get
  //    their error scaled by (pixels / coverage_pixels). 0 = off. Needs projected_pixels; an
  //    area it gives below 0 counts as 0 pixels, a NaN one as unweighted.
  double coverage_pixels = 0;
  // 4. Region restrict: only nodes intersecting this box of sample indices are visited. It
  //    must lie inside the file (check_region: invalid_argument otherwise).
  std::optional<Region> region;
  // 5. Dimension restrict: the three imaged axes and the fixed index of every other axis.
  //    Imaged axes are distinct axes 0..rank + 2: those from rank on are flat, drawn one unit
  //    thick (a file of fewer than 3 axes images its missing ones so; a slice of a cell-model
  //    file fixes the sliced axis and images a flat one in its place, to draw the plane of
  //    samples rather than a slab of cells). Each fixed axis appears once, is not imaged, and
  //    its index lies inside the volume and inside the region's range on that axis; an axis
  //    neither imaged nor fixed is fixed at its first index in the region (0 without one).
  //    invalid_argument names the axis otherwise.
  std::array<int, 3> imaged_axes{0, 1, 2};
  std::vector<std::pair<int, uint64_t>> fixed;
  // 6. Tree depth that traversal never exceeds (-1: none).
  int max_depth = -1;
  // 7. Allowed time in ms (0: none): the deepest max_depth whose estimated cost
  //    (nodes drawn x cost_per_node_ms) fits is chosen by a counting pass first.
  double time_budget_ms = 0;
  double cost_per_node_ms = 0;  // calibrated by the caller (e.g. mdtrender), 0 = unknown
  // 8. Clipping: nodes for which visible(lo, hi) is false are skipped (null = all visible).
  std::function<bool(const std::array<double, 3>&, const std::array<double, 3>&)> visible;
  // Projected area in pixels of a box, for coverage weighting (null = off).
  std::function<double(const std::array<double, 3>&, const std::array<double, 3>&)> projected_pixels;
  // Back-to-front order: direction from the eye into the scene, in imaged-axis coordinates.
  // Zero vector = plain index order.
  std::array<double, 3> view_dir{0, 0, 0};
  // Keep the reader's decoded pages from earlier calls (and add this call's to them).
  // false (default): the page cache is dropped first, and each page again once the walk has
  // left it, so bytes_read / pages_decoded count everything this frame needs, memory holds
  // one page's samples and rebuilt tree at a time, and nothing stays cached after the call.
  // true: pages decoded by previous traversals are reused (a warm frame of an interactive
  // viewer) and this call's are kept; bytes_read / pages_decoded then count only pages not
  // cached yet, and the cache keeps every page decoded so far until a call with
  // keep_page_cache = false. (A viewer passes true from its first frame on.)
  bool keep_page_cache = false;
  // With keep_page_cache: the most bytes the cached pages (their samples, rebuilt trees and
  // records) may hold, 0 = no limit. Each time the walk leaves a page, pages are dropped until
  // the cache fits: first those drawn in neither this call nor the previous one (the view
  // moved away), least recently drawn first; then the most recently drawn, so that a working
  // set over the budget keeps a fixed part of itself and a warm frame decodes again only the
  // rest (counted in bytes_read and pages_decoded). With time_budget_ms, each counting pass
  // that reaches the pages decodes that rest again too. The page being walked, and with
  // threads the at most 4 x threads pages decoded ahead, are held over the budget.
  // Reader::cached_bytes() gives what the cache holds (Reader::decode leaves it as it is).
  // A viewer of volumes larger than its memory sets this.
  uint64_t page_cache_bytes = 0;
  // Threads for the page decodes (as DecodeOptions::threads: 1 = the calling thread only,
  // 0 = one per hardware thread). A first pass over the stored records lists the pages whose
  // samples the traversal needs; they are then decoded side by side. The drawn nodes, their
  // order and the counters are the same for every count; `visible` and `projected_pixels`
  // are called twice per node they judge (once by the listing pass), from the calling thread.
  unsigned threads = 1;
  // Progress (optional), on the calling thread: the share of the walked samples (the region's,
  // at the fixed indices) whose nodes the drawing pass has finished, drawn or skipped, as a
  // whole percentage when it grows (0 <= f < 1), then 1 once the walk is done. For a progress
  // line of a long frame; counting passes (time_budget_ms) and the listing pass of `threads`
  // report nothing.
  std::function<void(double)> progress;
};

struct TraversalStats {
  uint64_t nodes_visited = 0;
  uint64_t nodes_drawn = 0;
  uint64_t bytes_read = 0;   // file bytes fetched during this traversal
  uint64_t pages_decoded = 0;
  int max_depth_used = -1;   // the depth limit applied: max_depth (at most the root height, the samples' depth), or the one time_budget_ms chose (the shallowest drawing its nodes)
};

// Visits the file's tree; calls draw(node) for each drawn node, back to front. Errors:
// invalid_argument for options outside their documented ranges (naming the option) or a
// Reader without a file; limit_exceeded, and the corruption codes of a damaged page.
Result<TraversalStats> traverse(Reader& reader, const TraversalOptions& opt,
                                const std::function<void(const DrawNode&)>& draw);

}  // namespace mdt
