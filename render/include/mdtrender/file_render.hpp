// Rendering an .mdt file: camera from the header, selective traversal (paper §5) with the
// renderer's clipping and coverage callbacks, and the Table 3 error-level sweep (§8.2).
#pragma once

#include <functional>
#include <optional>
#include <vector>

#include "mdt/codec.hpp"
#include "mdt/traversal.hpp"
#include "mdtrender/camera.hpp"
#include "mdtrender/renderer.hpp"
#include "mdtrender/transfer_function.hpp"

namespace mdtrender {

struct RenderOptions {
  ViewSpec view;
  std::optional<TransferFunction> tf;  // empty: TransferFunction::default_for(file range)
  // Error threshold, importance, coverage, region, fixed axes, max depth and time budget.
  // render_file fills in view_dir, visible and projected_pixels (it overwrites them).
  mdt::TraversalOptions traversal;
  // Traversal visits whole nodes that intersect traversal.region; clip their boxes to the
  // region before drawing (exact: a constant or k-linear model restricted to a sub-box is
  // the same model with re-evaluated corners).
  bool clip_to_region = true;
  // Fit the camera to traversal.region's box (its imaged axes) instead of the whole domain,
  // so that the region fills the image (`mdtrender --fit region`); no region: the domain.
  bool fit_to_region = false;
};

struct RenderStats {
  double render_ms = 0;    // traversal + vertex building + GL, until the pixels are ready
  double cpu_ms = 0;       // the same span in process CPU time (all threads, llvmpipe's too):
                           // steadier than render_ms on a loaded machine
  uint64_t nodes_visited = 0, nodes_drawn = 0, bytes_read = 0, pages_decoded = 0;
  uint64_t file_bytes = 0;
  int max_depth_used = -1;
  FrameStats frame;
};

struct RenderResult {
  FloatImage image;
  RenderStats stats;
};

// Slice handling for `--slice`: turns (axis, index) pairs into the traversal's imaged axes
// and fixed list. Imaged axes are the first three spatial axes that are not fixed
// (mdt::axis_is_spatial), then the first other ones not fixed; when fewer than
// three remain (e.g. a slice of a 3-D file) the lowest sliced axes stay imaged and are
// restricted to a one-sample slab through `region` instead.
// Files of rank < 3 get flat extra axes (extent 1). Errors: invalid_argument (axis out of
// range, index beyond the extent, an axis sliced twice, an index outside t.region's range
// on its axis).
mdt::Status apply_slices(const mdt::FileInfo& info,
                         const std::vector<std::pair<int, uint64_t>>& slices,
                         mdt::TraversalOptions& traversal);

// The camera that fits the file's imaged domain (spacing included).
mdt::Result<Camera> camera_for_file(const mdt::FileInfo& info, const mdt::TraversalOptions& t,
                                    const ViewSpec& view);
// The camera render_file and sweep use: opt.view fitted to the domain, or to the region's
// box with opt.fit_to_region (then a focus must lie inside that box).
mdt::Result<Camera> camera_for_file(const mdt::FileInfo& info, const RenderOptions& opt);
TransferFunction default_tf_for_file(const mdt::FileInfo& info, const mdt::TraversalOptions& t);

// One frame. Errors: those of mdt::traverse (e.g. corrupt data), camera errors.
mdt::Result<RenderResult> render_file(Renderer& renderer, mdt::Reader& reader,
                                      const RenderOptions& opt);
// The same into `out`, reusing out.image's storage (for repeated frames).
mdt::Status render_file(Renderer& renderer, mdt::Reader& reader, const RenderOptions& opt,
                        RenderResult& out);

// Table 3 for one file and view.
struct SweepLevel {
  int level = 0;      // 0 = the standard image (error 0, all the way down)
  double error = 0;   // traversal threshold found (relative to sigma)
  int achieved_level = 0;  // error level of this threshold's image (<= level)
  // Warm frames (page cache kept from the cold frame): medians of SweepOptions::frames.
  double render_ms = 0, speedup = 1, rme2 = 0, mae = 0;
  double cpu_ms = 0, cpu_speedup = 1;  // process CPU time, and level 0's cpu_ms / cpu_ms
  double cold_ms = 0, cold_cpu_ms = 0; // the cold frame (empty page cache, bytes_read's frame)
  // The frame's work: nodes traversal visited and handed to the renderer, triangles sent and
  // fragments blended (FrameStats). A frame's cost grows with each of them, so level 0's
  // time over this level's can exceed none of their ratios by much (bench/results/table3.md).
  uint64_t nodes_visited = 0, nodes_drawn = 0;
  uint64_t triangles = 0, fragments = 0;
  // The least time this level's fill can take: an empty frame (clear and read-back) plus its
  // fragments at the cheapest cost per fragment this renderer reaches (full-frame layers of
  // large boxes, measured once per sweep: frame_fixed_ms, fragment_ns, equal in every level).
  // level 0's render_ms / fill_floor_ms bounds this level's speedup from above for any
  // drawing of its nodes that still rasterises their boxes.
  double fill_floor_ms = 0, frame_fixed_ms = 0, fragment_ns = 0;
  uint64_t bytes_read = 0, pages_decoded = 0;  // of the cold frame: what this level needs
};
struct SweepOptions {
  // Per level: one cold frame (page cache dropped: bytes_read), one warm-up frame, then
  // `frames` timed warm frames (TraversalOptions::keep_page_cache; median).
  int frames = 5;
  double max_error = 16;       // largest threshold tried (relative to sigma)
  int bisection_steps = 7;     // per level, after a doubling scan 2^-10 .. max_error
  // Called after each frame with the share of the sweep's frames done (0..1, never
  // decreasing; 1 once at the end): for a progress line. Empty: not called.
  std::function<void(double)> progress;
};
// Level 0 first, then levels 1..4: for each, the largest threshold (found by a doubling
// scan then bisection on a log scale) whose image is within that level (rme2 and mae
// bounds) of the standard image.
mdt::Result<std::vector<SweepLevel>> sweep(Renderer& renderer, mdt::Reader& reader,
                                           const RenderOptions& opt, const SweepOptions& sw);

}  // namespace mdtrender
