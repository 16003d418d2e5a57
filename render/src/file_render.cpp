#include "mdtrender/file_render.hpp"

#include <algorithm>
#include <cstdio>
#include <chrono>
#include <cmath>
#include <ctime>
#include <limits>
#include <map>

#include "mdt/tree.hpp"
#include "mdtrender/grid_source.hpp"
#include "mdtrender/image_difference.hpp"

namespace mdtrender {
namespace {

double now_ms() {
  using namespace std::chrono;
  return duration<double, std::milli>(steady_clock::now().time_since_epoch()).count();
}

// Process CPU time (every thread, so llvmpipe's rasterizer threads count too).
double cpu_now_ms() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) * 1e-6;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

double spacing_of(const mdt::FileInfo& info, int axis) {
  const auto a = static_cast<std::size_t>(axis);
  return a < info.spacing.size() && info.spacing[a] > 0 ? info.spacing[a] : 1.0;
}

}  // namespace

mdt::Status apply_slices(const mdt::FileInfo& info, const std::vector<std::pair<int, uint64_t>>& slices,
                         mdt::TraversalOptions& t) {
  std::vector<bool> sliced(static_cast<std::size_t>(info.rank), false);
  for (const auto& [axis, index] : slices) {
    if (axis < 0 || axis >= info.rank) {
      return {mdt::Error::invalid_argument, "slice axis " + std::to_string(axis) + " outside 0.." +
                                                std::to_string(info.rank - 1)};
    }
    if (index >= info.dims[static_cast<std::size_t>(axis)]) {
      return {mdt::Error::invalid_argument, "slice index " + std::to_string(index) + " beyond extent " +
                                                std::to_string(info.dims[static_cast<std::size_t>(axis)]) +
                                                " of axis " + std::to_string(axis)};
    }
    if (sliced[static_cast<std::size_t>(axis)]) {
      return {mdt::Error::invalid_argument, "axis " + std::to_string(axis) + " sliced twice"};
    }
    const auto a = static_cast<std::size_t>(axis);
    if (t.region && a < t.region->lo.size() && (index < t.region->lo[a] || index >= t.region->hi[a])) {
      return {mdt::Error::invalid_argument, "slice index " + std::to_string(index) + " is outside the region range " +
                                                std::to_string(t.region->lo[a]) + ":" + std::to_string(t.region->hi[a]) +
                                                " of axis " + std::to_string(axis)};
    }
    sliced[static_cast<std::size_t>(axis)] = true;
  }
  // The first three unsliced spatial axes (mdt::axis_is_spatial), then other unsliced axes: a
  // list-first file (a Slicer sequence, a DWI) images its x, y, z and fixes the list axis (it
  // imaged the list axis, x and y, with z fixed).
  std::vector<int> imaged;
  for (const bool spatial : {true, false})
    for (int a = 0; a < info.rank && imaged.size() < 3; ++a)
      if (!sliced[static_cast<std::size_t>(a)] && mdt::axis_is_spatial(info, a) == spatial &&
          std::find(imaged.begin(), imaged.end(), a) == imaged.end())
        imaged.push_back(a);
  std::sort(imaged.begin(), imaged.end());
  t.fixed.clear();
  std::vector<std::pair<int, uint64_t>> slabs;  // sliced axes kept imaged as one-sample slabs
  for (const auto& s : slices) {
    if (imaged.size() < 3) {
      imaged.push_back(s.first);
      slabs.push_back(s);
    } else {
      t.fixed.push_back(s);
    }
  }
  // Fewer than 3 axes in the file: the missing imaged axes are flat (extent 1).
  for (int a = info.rank; imaged.size() < 3; ++a) imaged.push_back(a);
  // Axes beyond the third unsliced one that nobody fixed: fix them at their first index in the
  // region (0 without one: a 4-D region of t 5:9 drew t = 0, outside it, as a black image).
  for (int a = 0; a < info.rank; ++a) {
    const bool used = std::find(imaged.begin(), imaged.end(), a) != imaged.end() ||
                      std::any_of(t.fixed.begin(), t.fixed.end(), [&](auto& f) { return f.first == a; });
    const auto ua = static_cast<std::size_t>(a);
    if (!used) t.fixed.push_back({a, t.region && ua < t.region->lo.size() ? t.region->lo[ua] : 0});
  }
  std::sort(imaged.begin(), imaged.end());
  // Cell model: a one-sample slab [K, K+1) is the slab of cells between planes K and K+1 (and
  // past the last plane, none: an empty image), not plane K. The sliced axis is fixed at K
  // instead, which evaluates the cells there, and a flat axis (past the file's, drawn one unit
  // thick) is imaged in its place, as a 2-D cell file's third axis is.
  if (model_convention(info.model) == mdt::Convention::cell) {
    for (const auto& [axis, index] : slabs) {
      int flat = info.rank;
      while (std::find(imaged.begin(), imaged.end(), flat) != imaged.end()) ++flat;
      *std::find(imaged.begin(), imaged.end(), axis) = flat;
      t.fixed.push_back({axis, index});
    }
    slabs.clear();
  }
  std::sort(t.fixed.begin(), t.fixed.end());
  t.imaged_axes = {imaged[0], imaged[1], imaged[2]};
  if (!slabs.empty()) {
    mdt::Region r = t.region.value_or(mdt::Region{});
    if (r.lo.size() < static_cast<std::size_t>(info.rank)) {
      for (std::size_t a = r.lo.size(); a < static_cast<std::size_t>(info.rank); ++a) {
        r.lo.push_back(0);
        r.hi.push_back(info.dims[a]);
      }
    }
    for (const auto& [axis, index] : slabs) {
      const auto a = static_cast<std::size_t>(axis);
      r.lo[a] = std::max(r.lo[a], index);
      r.hi[a] = std::min(r.hi[a], index + 1);
    }
    t.region = r;
  }
  return mdt::Status::ok();
}

namespace {

// The region's extent on imaged axis m in index coordinates (voxel models: samples [r0, r1)
// span [r0, r1]; cell model: sample positions r0 .. r1 - 1, at least one cell thick); false
// when t has no region or the region does not reach that axis.
bool region_extent(const mdt::FileInfo& info, const mdt::TraversalOptions& t, int m, double& r0, double& r1) {
  if (!t.region) return false;
  const auto a = static_cast<std::size_t>(t.imaged_axes[static_cast<std::size_t>(m)]);
  if (a >= t.region->lo.size() || a >= info.dims.size()) return false;
  r0 = static_cast<double>(t.region->lo[a]);
  r1 = static_cast<double>(t.region->hi[a]);
  if (model_convention(info.model) == mdt::Convention::cell) {
    r1 = std::max(r1 - 1, r0 + 1);
    // A region of the last sample alone: the last cell, not a box past the domain (which drew
    // an empty image).
    const double end = static_cast<double>(info.dims[a]) - 1;
    if (r1 > end && end >= 1) {
      r1 = end;
      r0 = std::min(r0, end - 1);
    }
  }
  return true;
}

// The camera fitting the imaged domain (index coordinates, spacing of the imaged axes), or
// with `fit` the region's box within it (region_extent).
mdt::Result<Camera> fitted_camera(const mdt::FileInfo& info, const mdt::TraversalOptions& t,
                                  const ViewSpec& view, bool fit) {
  std::array<uint64_t, 3> dims{};
  Vec3 sp{};
  for (int m = 0; m < 3; ++m) {
    const int a = t.imaged_axes[static_cast<std::size_t>(m)];
    if (a < 0) return {mdt::Error::invalid_argument, "imaged axis out of range"};
    // An imaged axis beyond the file's rank is flat: one sample, drawn as [0, 1].
    dims[static_cast<std::size_t>(m)] = a < info.rank ? info.dims[static_cast<std::size_t>(a)] : 1;
    sp[m] = a < info.rank ? spacing_of(info, a) : 1.0;
  }
  Vec3 lo, hi;
  model_domain(info.model, dims, lo, hi);
  for (int m = 0; m < 3; ++m) {
    if (!(hi[m] > lo[m])) hi[m] = lo[m] + 1;  // a cell model with extent 1 on an axis
  }
  // OpenGL draws in float32: a world extent (index extent x spacing) outside [1e-30, 1e30]
  // would underflow or lose its precision there (spacings of 1e-40 drew a black image, 5e-324
  // a view direction of infinities). Any positive spacing is legal in the file; the renderer
  // says what it cannot draw.
  for (int m = 0; m < 3; ++m) {
    const int a = t.imaged_axes[static_cast<std::size_t>(m)];
    const double e = (hi[m] - lo[m]) * sp[m];
    if (a < info.rank && !(e >= 1e-30 && e <= 1e30)) {
      char msg[200];
      std::snprintf(msg, sizeof msg,
                    "axis %d spans %g in world units (its spacing %g): the renderer draws extents of 1e-30 to 1e30 "
                    "(float32); rescale the spacings",
                    a, e, sp[m]);
      return {mdt::Error::unsupported, msg};
    }
  }
  for (int m = 0; fit && m < 3; ++m) {
    double r0 = 0, r1 = 0;
    if (!region_extent(info, t, m, r0, r1)) continue;
    lo[m] = std::max(lo[m], r0);
    hi[m] = std::min(hi[m], r1);
    if (!(hi[m] > lo[m])) hi[m] = lo[m] + 1;
  }
  return Camera::orthographic(view, lo, hi, sp);
}

}  // namespace

mdt::Result<Camera> camera_for_file(const mdt::FileInfo& info, const mdt::TraversalOptions& t,
                                    const ViewSpec& view) {
  return fitted_camera(info, t, view, false);
}

mdt::Result<Camera> camera_for_file(const mdt::FileInfo& info, const RenderOptions& opt) {
  return fitted_camera(info, opt.traversal, opt.view, opt.fit_to_region);
}

TransferFunction default_tf_for_file(const mdt::FileInfo& info, const mdt::TraversalOptions& t) {
  // The extent the opacity is scaled to: the imaged diagonal (the same for any region, so a
  // region looks as it does in the whole), but at most 4x the thinnest drawn extent. A 2-D
  // image, a slice or a thin slab is then drawn nearly opaque instead of nearly black (a
  // 256^2 image, 1 unit thick against a diagonal of 362, reached 4 % opacity at its maximum).
  double diag2 = 0, thinnest = std::numeric_limits<double>::infinity();
  for (int m = 0; m < 3; ++m) {
    const int a = t.imaged_axes[static_cast<std::size_t>(m)];
    if (a < 0 || a >= info.rank) {  // a missing axis: drawn 1 unit thick
      thinnest = std::min(thinnest, 1.0);
      continue;
    }
    const auto ua = static_cast<std::size_t>(a);
    const double sp = spacing_of(info, a);
    const double e = static_cast<double>(info.dims[ua]) * sp;
    diag2 += e * e;
    const bool in_region = t.region && ua < t.region->lo.size() && t.region->hi[ua] > t.region->lo[ua];
    thinnest = std::min(thinnest, in_region ? static_cast<double>(t.region->hi[ua] - t.region->lo[ua]) * sp : e);
  }
  return TransferFunction::default_for(info.min, info.max, std::min(std::sqrt(diag2), 4 * thinnest));
}

mdt::Result<RenderResult> render_file(Renderer& renderer, mdt::Reader& reader, const RenderOptions& opt) {
  RenderResult r;
  if (auto st = render_file(renderer, reader, opt, r); !st) return st;
  return r;
}

mdt::Status render_file(Renderer& renderer, mdt::Reader& reader, const RenderOptions& opt,
                        RenderResult& r) {
  const mdt::FileInfo& info = reader.info();
  auto cam = camera_for_file(info, opt);
  if (!cam) return cam.status();
  const Camera& c = *cam;
  const TransferFunction tf = opt.tf ? *opt.tf : default_tf_for_file(info, opt.traversal);
  mdt::TraversalOptions t = opt.traversal;
  t.view_dir = c.view_dir_index();
  t.visible = [&c](const std::array<double, 3>& lo, const std::array<double, 3>& hi) {
    return c.visible(lo, hi);
  };
  t.projected_pixels = [&c](const std::array<double, 3>& lo, const std::array<double, 3>& hi) {
    return c.projected_pixels(lo, hi);
  };
  // Clip box in imaged-axis index coordinates (region_extent; unbounded on axes the region
  // does not reach).
  const bool clip = opt.clip_to_region && t.region;
  Vec3 clo{}, chi{};
  for (int m = 0; clip && m < 3; ++m) {
    if (!region_extent(info, t, m, clo[m], chi[m])) {
      clo[m] = -1e300;
      chi[m] = 1e300;
    }
  }
  auto draw = [&](const mdt::DrawNode& n) {
    if (!clip) return renderer.draw(n);
    mdt::DrawNode d = n;
    bool changed = false;
    for (int m = 0; m < 3; ++m) {
      d.lo[m] = std::max(n.lo[m], clo[m]);
      d.hi[m] = std::min(n.hi[m], chi[m]);
      if (!(d.hi[m] > d.lo[m])) return;
      changed = changed || d.lo[m] != n.lo[m] || d.hi[m] != n.hi[m];
    }
    if (changed && !n.constant) {
      for (int corner = 0; corner < 8; ++corner) {
        double u[3];
        for (int m = 0; m < 3; ++m) {
          const double p = (corner >> m) & 1 ? d.hi[m] : d.lo[m];
          u[m] = (p - n.lo[m]) / (n.hi[m] - n.lo[m]);
        }
        double acc = 0;
        for (int k = 0; k < 8; ++k) {
          double w = 1;
          for (int m = 0; m < 3; ++m) w *= (k >> m) & 1 ? u[m] : 1 - u[m];
          acc += w * n.corner[static_cast<std::size_t>(k)];
        }
        d.corner[static_cast<std::size_t>(corner)] = acc;
      }
    }
    renderer.draw(d);
  };
  const double t0 = now_ms(), c0 = cpu_now_ms();
  if (auto st = renderer.begin_frame(c, tf); !st) return st;
  auto ts = mdt::traverse(reader, t, draw);
  auto img = renderer.end_frame(r.image);  // always end the frame, even when traversal failed
  if (!ts) return ts.status();
  if (!img) return img;
  r.stats = {};
  r.stats.render_ms = now_ms() - t0;
  r.stats.cpu_ms = cpu_now_ms() - c0;
  r.stats.nodes_visited = ts->nodes_visited;
  r.stats.nodes_drawn = ts->nodes_drawn;
  r.stats.bytes_read = ts->bytes_read;
  r.stats.pages_decoded = ts->pages_decoded;
  r.stats.max_depth_used = ts->max_depth_used;
  r.stats.file_bytes = info.file_bytes;
  r.stats.frame = renderer.stats();
  return mdt::Status::ok();
}

mdt::Result<std::vector<SweepLevel>> sweep(Renderer& renderer, mdt::Reader& reader, const RenderOptions& opt,
                                           const SweepOptions& sw) {
  RenderOptions o = opt;
  o.traversal.error = 0;
  o.traversal.time_budget_ms = 0;
  o.traversal.keep_page_cache = false;
  RenderResult frame;  // reused by every frame: no per-frame image allocation
  // Progress: frames done over the most the sweep can draw (the standard frame, the scan, the
  // bisections, the fill-rate frames, then each level's cold, warm-up and timed frames);
  // cached probes draw nothing, so the share may jump, and it ends at 1.
  std::vector<double> scan;  // the doubling scan's thresholds, 2^-10 .. max_error
  for (double e = std::ldexp(1.0, -10); e <= sw.max_error * (1 + 1e-12); e *= 2) scan.push_back(e);
  // --max-error itself is the last threshold tried, power of two or not (0.1: the scan ended
  // at 0.0625 and every level stopped there).
  if (sw.max_error > 0 && (scan.empty() || scan.back() < sw.max_error * (1 - 1e-12))) scan.push_back(sw.max_error);
  const double total_frames = 1.0 + static_cast<double>(scan.size()) + 4.0 * sw.bisection_steps + 12.0 + 5.0 * (2 + std::max(1, sw.frames));
  double frames_done = 0, reported = 0;
  auto frame_done = [&](double n = 1) {
    frames_done += n;
    if (!sw.progress) return;
    const double f = std::min(1.0, frames_done / total_frames);
    if (f > reported) {
      reported = f;
      sw.progress(f);
    }
  };
  if (auto st = render_file(renderer, reader, o, frame); !st) return st;  // cold (keeps no page)
  frame_done();
  const Image8 std8 = to_rgb8(frame.image);

  // Probes and timed frames reuse the decoded pages (keep_page_cache): after the first probe
  // decodes them, the threshold search and the warm frames cost traversal + drawing only.
  o.traversal.keep_page_cache = true;
  struct Probe { int level; double rme2, mae; };
  std::map<double, Probe> probes;
  mdt::Status failure = mdt::Status::ok();
  auto probe = [&](double e) -> Probe {
    if (auto it = probes.find(e); it != probes.end()) return it->second;
    RenderOptions p = o;
    p.traversal.error = e;
    if (auto st = render_file(renderer, reader, p, frame); !st) {
      failure = st;
      return {99, 0, 0};
    }
    frame_done();
    auto d = image_difference(std8, to_rgb8(frame.image));
    Probe pr = d ? Probe{d->level, d->rme2, d->mae} : Probe{99, 0, 0};
    probes[e] = pr;
    return pr;
  };

  // Doubling scan 2^-10 .. max_error, then per level a bisection (geometric midpoints) between
  // the largest scanned threshold that passes and the next scanned one, which fails: the
  // largest threshold found whose image meets both the level's rme2 and mae bounds.
  for (double e : scan) {
    probe(e);
    if (!failure) return failure;
  }

  std::vector<std::pair<int, double>> chosen{{0, 0.0}};
  for (int level = 1; level <= 4; ++level) {
    int best = -1;
    for (int i = 0; i < static_cast<int>(scan.size()); ++i) {
      if (probe(scan[static_cast<std::size_t>(i)]).level <= level) best = i;
    }
    double lo = best >= 0 ? scan[static_cast<std::size_t>(best)] : 0.0;
    if (best + 1 < static_cast<int>(scan.size())) {
      double hi = scan[static_cast<std::size_t>(best + 1)];
      for (int s = 0; s < sw.bisection_steps; ++s) {
        const double mid = lo > 0 ? std::sqrt(lo * hi) : 0.5 * hi;
        if (probe(mid).level <= level) lo = mid; else hi = mid;
        if (!failure) return failure;
      }
    }
    // A higher level never takes a smaller threshold than a lower one (its bounds are looser).
    if (lo < chosen.back().second) lo = chosen.back().second;
    chosen.push_back({level, lo});
  }

  // The renderer's cheapest fragments: frames of 64 layers of a box as large as the domain
  // (big triangles, whole tiles covered) against empty frames, medians of 5 after a warm-up.
  double fixed_ms = 0, fragment_ns = 0;
  {
    auto cam = camera_for_file(reader.info(), o);
    if (!cam) return cam.status();
    auto flat = TransferFunction::from_points({{0, {1, 1, 1, 0.01f}}, {1, {1, 1, 1, 0.01f}}});
    if (!flat) return flat.status();
    mdt::DrawNode big;
    const auto& ax = o.traversal.imaged_axes;
    for (int m = 0; m < 3; ++m) {
      const int a = ax[static_cast<std::size_t>(m)];
      big.lo[m] = 0;
      big.hi[m] = a >= 0 && a < reader.info().rank ? static_cast<double>(reader.info().dims[static_cast<std::size_t>(a)]) : 1.0;
    }
    big.corner.fill(0.5f);
    big.constant = true;
    FloatImage img;
    auto time_frame = [&](int layers, uint64_t& fragments) -> mdt::Result<double> {
      const double t0 = now_ms();
      if (auto st = renderer.begin_frame(*cam, *flat); !st) return st;
      for (int i = 0; i < layers; ++i) renderer.draw(big);
      if (auto st = renderer.end_frame(img); !st) return st;
      fragments = renderer.stats().fragments;
      return now_ms() - t0;
    };
    std::vector<double> empty, full;
    uint64_t frags = 0, none = 0;
    for (int f = 0; f < 6; ++f) {
      auto e = time_frame(0, none);
      if (!e) return e.status();
      auto b = time_frame(64, frags);
      if (!b) return b.status();
      frame_done(2);
      if (f == 0) continue;
      empty.push_back(*e);
      full.push_back(*b);
    }
    fixed_ms = median(empty);
    if (frags > 0) fragment_ns = std::max(0.0, median(full) - fixed_ms) * 1e6 / static_cast<double>(frags);
  }

  std::vector<SweepLevel> out;
  double standard_ms = 0, standard_cpu = 0;
  for (const auto& [level, e] : chosen) {
    RenderOptions p = o;
    p.traversal.error = e;
    SweepLevel l;
    l.level = level;
    l.error = e;
    // Cold frame: the page cache dropped, so bytes_read is what this level reads of the file.
    p.traversal.keep_page_cache = false;
    if (auto st = render_file(renderer, reader, p, frame); !st) return st;
    frame_done();
    l.bytes_read = frame.stats.bytes_read;
    l.pages_decoded = frame.stats.pages_decoded;
    l.cold_ms = frame.stats.render_ms;
    l.cold_cpu_ms = frame.stats.cpu_ms;
    // Warm frames: one untimed, then the timed ones.
    p.traversal.keep_page_cache = true;
    std::vector<double> ms, cpu;
    for (int f = 0; f < 1 + std::max(1, sw.frames); ++f) {
      if (auto st = render_file(renderer, reader, p, frame); !st) return st;
      frame_done();
      if (f == 0) continue;
      ms.push_back(frame.stats.render_ms);
      cpu.push_back(frame.stats.cpu_ms);
    }
    l.render_ms = median(ms);
    l.cpu_ms = median(cpu);
    if (level == 0) {
      standard_ms = l.render_ms;
      standard_cpu = l.cpu_ms;
    }
    l.speedup = l.render_ms > 0 ? standard_ms / l.render_ms : 1;
    l.cpu_speedup = l.cpu_ms > 0 ? standard_cpu / l.cpu_ms : 1;
    auto d = image_difference(std8, to_rgb8(frame.image));
    if (!d) return d.status();
    l.rme2 = d->rme2;
    l.mae = d->mae;
    l.achieved_level = d->level;
    l.nodes_visited = frame.stats.nodes_visited;
    l.nodes_drawn = frame.stats.nodes_drawn;
    l.triangles = frame.stats.frame.triangles;
    l.fragments = frame.stats.frame.fragments;
    l.frame_fixed_ms = fixed_ms;
    l.fragment_ns = fragment_ns;
    l.fill_floor_ms = fixed_ms + fragment_ns * 1e-6 * static_cast<double>(l.fragments);
    out.push_back(l);
  }
  // Memory: drop the pages the sweep kept.
  {
    mdt::TraversalOptions t;
    t.max_depth = 0;
    (void)mdt::traverse(reader, t, [](const mdt::DrawNode&) {});
  }
  if (sw.progress && reported < 1) sw.progress(1.0);
  return out;
}

}  // namespace mdtrender
