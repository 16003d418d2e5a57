// mdtrender: render .mdt files with the reference renderer, compare images (the paper's
// image error, §7) and make Table 3 (§8.2). A client of the public libmdt API only.
//
//   mdtrender IN.mdt -o OUT.png [options]     render one frame
//   mdtrender diff A.png B.png [--json]        rme2, mae, error level
//   mdtrender sweep IN.mdt [options] [--json]  error levels 0-4 with times and speedups
//
// Data goes to stdout, messages to stderr. Exit codes: 0 ok, 1 usage error (bad option or
// option value), 2 the operation failed (unreadable or corrupt input, write failure).
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <limits>
#include <new>
#include <optional>
#include <string>
#include <vector>

#include <unistd.h>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include "mdt/codec.hpp"
#include "mdt/io.hpp"
#include "mdt/traversal.hpp"
#include "mdt/version.hpp"
#include "mdtrender/file_render.hpp"
#include "mdtrender/gl_backend.hpp"
#include "mdtrender/image.hpp"
#include "mdtrender/image_difference.hpp"
#include "mdtrender/renderer.hpp"

namespace {

using json = nlohmann::ordered_json;
using namespace mdtrender;

constexpr int kUsage = 1;
constexpr int kFailed = 2;

struct UsageError {
  std::string what;
};

// One line on stderr whatever the message holds (a path with a line break, say): the library's
// rule (mdt::Status), line breaks as spaces and other control characters as \xHH.
int fail(const std::string& msg, int code = kFailed) {
  std::fprintf(stderr, "%s\n", mdt::Status(mdt::Error::invalid_argument, "mdtrender: " + msg).message().c_str());
  return code;
}

// "mdtrender: <file>: <error_name>: <message>", as mdtcodec, naming the file once.
int fail_on(const std::string& subject, const mdt::Status& st) {
  std::string msg = st.message();
  if (msg.size() > subject.size() + 2 && msg.compare(0, subject.size(), subject) == 0 &&
      msg.compare(subject.size(), 2, ": ") == 0)
    msg.erase(0, subject.size() + 2);
  return fail(subject + ": " + mdt::error_name(st.code()) + (msg.empty() ? "" : ": " + msg));
}

// A CLI11 parse error as one line, status 1 (app.exit prints its message and a second
// "Run with --help" line). An unknown option reaches CLI11 as an unexpected argument: it is
// named as an option.
int parse_failure(const CLI::ParseError& e, const CLI::App& app, int argc, char** argv) {
  std::string what = e.what();
  if (what.find("not expected") != std::string::npos)
    for (int i = 1; i < argc; ++i)
      if (std::strncmp(argv[i], "--", 2) == 0 && argv[i][2] != 0) {
        const std::string name = std::string(argv[i]).substr(0, std::string(argv[i]).find('='));
        if (app.get_option_no_throw(name) == nullptr) {
          what = "unknown option " + name;
          break;
        }
      }
  return fail(what + " (see --help)", kUsage);
}

// io_write when the output `path` (none if empty) cannot be written at all: it is not a
// regular file, or its directory is missing or not a directory.
mdt::Status output_problem(const std::string& path) {
  if (path.empty()) return {};
  std::error_code ec;
  const auto st = std::filesystem::status(path, ec);
  if (std::filesystem::exists(st) && !std::filesystem::is_regular_file(st))
    return {mdt::Error::io_write, "not a regular file"};
  std::filesystem::path dir = std::filesystem::path(path).parent_path();
  if (dir.empty()) dir = ".";
  if (!std::filesystem::is_directory(dir, ec))
    return {mdt::Error::io_write,
            std::filesystem::exists(dir, ec) ? dir.string() + " is not a directory" : "no such directory " + dir.string()};
  return {};
}

// Finite numbers >= 0 (> 0 with `positive`). CLI::NonNegativeNumber lets NaN through (no
// comparison with NaN fails) and spells out a range up to 1.8e308 for inf.
CLI::Validator finite_number(bool positive) {
  return CLI::Validator(
      [positive](std::string& v) -> std::string {
        double d = 0;
        if (!CLI::detail::lexical_cast(v, d) || !std::isfinite(d)) return "Value " + v + " is not a finite number";
        if (positive ? !(d > 0) : !(d >= 0)) return "Value " + v + (positive ? " must be > 0" : " must be >= 0");
        return {};
      },
      "");
}

// "W" or "WxH", within the back end's frame limits.
std::pair<int, int> parse_size(const std::string& s) {
  int w = 0, h = 0;
  char x = 0, extra = 0;
  const int n = std::sscanf(s.c_str(), "%d%c%d%c", &w, &x, &h, &extra);
  if (n == 1) h = w;
  else if (n != 3 || (x != 'x' && x != 'X')) throw UsageError{"--size: expected W or WxH, got \"" + s + "\""};
  // The back end's limits (OSMesa: 1..16384 a side, 2 GiB of float RGBA), as a usage error.
  if (mdt::Status st = check_osmesa_frame_size(w, h); !st) throw UsageError{"--size: " + st.message()};
  return {w, h};
}

// "AZ,EL" in degrees; elevation in [-90, 90].
std::pair<double, double> parse_view(const std::string& s) {
  double az = 0, el = 0;
  char comma = 0, extra = 0;
  if (std::sscanf(s.c_str(), "%lf%c%lf%c", &az, &comma, &el, &extra) != 3 || comma != ',') {
    throw UsageError{"--view: expected AZ,EL in degrees, got \"" + s + "\""};
  }
  if (!std::isfinite(az) || std::fabs(az) > 3600) throw UsageError{"--view: azimuth must be a finite number of degrees within [-3600, 3600]"};
  if (!(el >= -90 && el <= 90)) throw UsageError{"--view: elevation must be in [-90, 90]"};
  return {az, el};
}

// "X,Y,Z": the index point at the image centre; an empty entry (or a missing trailing
// one) keeps the domain centre on that axis.
std::array<std::optional<double>, 3> parse_focus(const std::string& s) {
  std::array<std::optional<double>, 3> f{};
  std::size_t at = 0;
  for (int m = 0; m <= 3; ++m) {
    const std::size_t comma = s.find(',', at);
    const std::string part = s.substr(at, comma == std::string::npos ? std::string::npos : comma - at);
    if (m == 3) throw UsageError{"--focus: expected at most 3 coordinates X,Y,Z, got \"" + s + "\""};
    if (!part.empty()) {
      char* end = nullptr;
      const double d = std::strtod(part.c_str(), &end);
      if (end == part.c_str() || *end != 0 || !std::isfinite(d)) {
        throw UsageError{"--focus: \"" + part + "\" is not a finite number"};
      }
      f[static_cast<std::size_t>(m)] = d;
    }
    if (comma == std::string::npos) break;
    at = comma + 1;
  }
  return f;
}

// "t=5", "z=10" or "3=5": the axis name (mdt::axis_named maps it once the file is open) and
// the index.
std::pair<std::string, uint64_t> parse_slice(const std::string& s) {
  const auto eq = s.find('=');
  if (eq == std::string::npos || eq == 0 || eq + 1 == s.size()) {
    throw UsageError{"--slice: expected DIM=VALUE, got \"" + s + "\""};
  }
  const std::string dim = s.substr(0, eq), val = s.substr(eq + 1);
  if (val.find_first_not_of("0123456789") != std::string::npos || val.size() > 18) {
    throw UsageError{"--slice: value must be a sample index, got \"" + val + "\""};
  }
  return {dim, std::stoull(val)};
}

// Options shared by render and sweep.
struct Common {
  std::string input;
  std::string size = "512";
  std::string view = "30,20";
  double zoom = 1;
  std::string focus;
  std::string fit = "volume";
  std::string tf_path;
  bool importance = false;
  double coverage = 0;
  std::string region;
  std::vector<std::string> slices;
  int max_depth = -1;
  bool json = false;
  bool quiet = false;
  std::string opacity = "per-fragment";
  unsigned threads = 1;

  void add_to(CLI::App& app) {
    app.add_option("input", input, "input .mdt file")->required();
    app.add_option("--size", size, "image size W or WxH (pixels, default 512)");
    app.add_option("--view", view, "view azimuth,elevation in degrees (default 30,20); at 0,0 the eye looks down -z with +x right and +y up, azimuth turns it about y towards +x, elevation raises it towards +y");
    app.add_option("--zoom", zoom,
                   "magnify the fitted view about the focus (0.01-1000, default 1); nodes off the image are clipped and their pages never decoded")
        ->check(finite_number(true))
        ->check(CLI::Range(ViewSpec::kMinZoom, ViewSpec::kMaxZoom));
    app.add_option("--focus", focus,
                   "index point X,Y,Z drawn at the image centre, in sample coordinates of the imaged axes (voxel models: sample i spans [i, i+1]); "
                   "an empty entry keeps the domain centre (default)");
    app.add_option("--fit", fit,
                   "what the view fits before the zoom: the whole volume (default) or the --region box, which then fills the image "
                   "(and bounds --focus)")
        ->check(CLI::IsMember({"volume", "region"}));
    app.add_option("--tf", tf_path, "transfer function file (lines: value r g b tau; tau = extinction per world unit)");
    app.add_flag("--importance", importance, "weight nodal errors by the stored importance");
    app.add_option("--coverage", coverage, "pixel coverage weighting: nodes smaller than P pixels count less")
        ->check(finite_number(false));
    app.add_option("--region", region, "region restrict x0:x1,y0:y1,z0:z1[,t0:t1...] (half-open sample ranges; axes left out: their whole extent)");
    app.add_option("--slice", slices, "fix a dimension: DIM=VALUE with DIM x, y, z, t or an index (repeatable)")
        ->allow_extra_args(false);  // one value per --slice: never the input after it
    app.add_option("--max-depth", max_depth, "tree depth traversal never exceeds (-1: none)")
        ->check(CLI::Range(-1, 64));
    app.add_option("--opacity", opacity, "per-fragment (default) or per-vertex (Gouraud, for comparison)")
        ->check(CLI::IsMember({"per-fragment", "per-vertex"}));
    app.add_option("-T,--threads", threads,
                   "threads for the page decodes (0 = one per hardware thread); the image is the same for any count")
        ->check(CLI::Range(0u, 256u));
    app.add_flag("--json", json, "print the result as JSON");
    app.add_flag("-q,--quiet", quiet, "no summary line");
  }
};

// "view": [azimuth, elevation], "zoom", "focus" (null where the centre is kept) and "fit".
void add_view_json(json& j, const RenderOptions& o) {
  const ViewSpec& v = o.view;
  j["view"] = {v.azimuth_deg, v.elevation_deg};
  j["fit"] = o.fit_to_region && o.traversal.region ? "region" : "volume";
  j["zoom"] = v.zoom;
  json f = json::array();
  for (const auto& x : v.focus) f.push_back(x ? json(*x) : json(nullptr));
  j["focus"] = f;
  json fixed = json::array();  // axes drawn at one index: [axis, index] (a 4-D file's time step)
  for (const auto& [axis, index] : o.traversal.fixed) fixed.push_back({axis, index});
  j["fixed"] = fixed;
}

struct Setup {
  mdt::Reader reader;
  RenderOptions opt;
};

// Opens the file and builds RenderOptions. Throws UsageError for bad option values; returns
// a failed Result for unreadable input.
mdt::Result<Setup> setup(const Common& c, std::string& subject) {
  subject = c.input;
  // "-" names no file and no stream, as in mdtcodec.
  if (c.input == "-") throw UsageError{"-: standard input and output are not supported: name a file"};
  auto [w, h] = parse_size(c.size);
  auto [az, el] = parse_view(c.view);
  std::vector<std::pair<std::string, uint64_t>> named_slices;
  for (const auto& s : c.slices) named_slices.push_back(parse_slice(s));
  const auto focus = c.focus.empty() ? std::array<std::optional<double>, 3>{} : parse_focus(c.focus);
  auto reader = mdt::Reader::open(c.input);
  if (!reader) return reader.status();
  Setup s{std::move(reader.value()), {}};
  s.opt.view = {w, h, az, el};
  s.opt.view.zoom = c.zoom;
  s.opt.view.focus = focus;
  if (!c.tf_path.empty()) {
    auto tf = TransferFunction::load(c.tf_path);
    subject = c.tf_path;
    if (!tf) return tf.status();
    subject = c.input;
    s.opt.tf = std::move(tf.value());
  }
  const mdt::FileInfo& info = s.reader.info();
  mdt::TraversalOptions& t = s.opt.traversal;
  if (c.fit == "region" && c.region.empty()) throw UsageError{"--fit region: give the region with --region"};
  t.use_importance = c.importance;
  // A file pruned without importance stores 255 in every node: the weights change nothing.
  if (c.importance && !info.importance_weighted && !c.quiet)
    std::fprintf(stderr, "mdtrender: note: the file stores no importance (it was compressed without --importance): "
                         "--importance changes nothing\n");
  t.coverage_pixels = c.coverage;
  t.max_depth = c.max_depth;
  t.threads = c.threads;
  if (!c.region.empty()) {
    auto r = mdt::Region::parse(c.region, info.dims);
    if (!r) throw UsageError{"--region: " + r.status().message()};
    t.region = std::move(r.value());
  }
  std::vector<std::pair<int, uint64_t>> slices;
  for (const auto& [dim, index] : named_slices) {
    const auto axis = mdt::axis_named(info, dim);
    if (!axis) throw UsageError{"--slice: " + dim + "=" + std::to_string(index) + ": " + axis.status().message()};
    slices.push_back({axis.value(), index});
  }
  if (auto st = apply_slices(info, slices, t); !st) throw UsageError{"--slice: " + st.message()};
  // Axes past the three imaged ones that no --slice fixed are drawn at index 0: say so (a 4-D
  // series otherwise silently showed its first time step).
  for (const auto& [axis, index] : t.fixed) {
    const bool asked = std::any_of(slices.begin(), slices.end(), [&](const auto& sl) { return sl.first == axis; });
    // An axis of extent 1 has no other index to draw: nothing to say.
    if (!asked && !c.quiet && info.dims[static_cast<std::size_t>(axis)] > 1) {
      const auto t_axis = mdt::axis_named(info, "t");
      const std::string name = t_axis && t_axis.value() == axis ? "t" : std::to_string(axis);
      std::fprintf(stderr, "mdtrender: note: axis %d drawn at index %llu of %llu; --slice %s=K draws another\n", axis,
                   static_cast<unsigned long long>(index),
                   static_cast<unsigned long long>(info.dims[static_cast<std::size_t>(axis)]), name.c_str());
    }
  }
  // A constant volume draws as one uniform value, which the default transfer function maps to
  // nothing: an empty image that is right, but said (it came without a word).
  if (info.min == info.max && !c.quiet)
    std::fprintf(stderr, "mdtrender: note: every sample is %.9g (a constant volume): the image shows no structure\n",
                 info.min);
  // The view's own checks (zoom range, a focus inside the imaged domain) are usage errors.
  s.opt.fit_to_region = c.fit == "region";
  if (auto cam = camera_for_file(info, s.opt); !cam) {
    // What the file holds (spacings beyond float32's range) is the file's failure (status 2,
    // named as every file error); the view's own checks are usage errors.
    if (cam.code() == mdt::Error::unsupported) return cam.status();
    throw UsageError{(c.focus.empty() ? "view: " : "--focus: ") + cam.status().message()};
  }
  return s;
}

int run_render(int argc, char** argv) {
  CLI::App app{"Render an .mdt file with the coherent-projection reference renderer.\n"
               "Subcommands: 'mdtrender diff A.png B.png', 'mdtrender sweep IN.mdt'.",
               "mdtrender"};
  app.set_version_flag("--version", std::string("mdtrender ") + mdt::version_string());
  Common c;
  c.add_to(app);
  std::string out_png, out_exr;
  double error = 0, budget = 0;
  int frames = 1;
  bool alpha = false;
  app.add_option("-o,--output", out_png, "output PNG (8-bit RGB over black)")->required();
  app.add_option("--exr", out_exr, "also write float RGBA (premultiplied) OpenEXR");
  app.add_flag("--alpha", alpha, "write RGBA PNG (straight alpha) instead of RGB over black");
  app.add_option("--error", error, "model error threshold, relative to the data's standard deviation")
      ->check(finite_number(false));
  app.add_option("--time-budget", budget,
                 "allowed time in ms: picks the deepest level that fits at a frame's fixed and per-node costs, "
                 "measured on calibration frames (traversal and drawing; a first frame's page decodes and "
                 "start-up come on top: --frames N times warm frames); 0 = no budget")
      ->check(finite_number(false));
  app.add_option("--frames", frames,
                 "N > 1: after the first (cold) frame, render N warm frames (decoded pages kept) and "
                 "report their median render_ms")
      ->check(CLI::Range(1, 10000));
  double cache_mb = 0;
  app.add_option("--cache-mb", cache_mb,
                 "with --frames or --time-budget: the decoded pages kept between frames hold at most this many MiB "
                 "(pages the view no longer draws dropped first, then the most recently drawn; a warm frame decodes "
                 "again what it needs of them); 0 = no limit")
      ->check(finite_number(false));
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    return parse_failure(e, app, argc, argv);
  }
  // MiB to bytes; any positive amount is a limit of at least one byte.
  const uint64_t cache_bytes = cache_mb <= 0 ? 0
                               : cache_mb * 1048576.0 >= 1.8e19 ? UINT64_MAX
                                                                : std::max<uint64_t>(1, static_cast<uint64_t>(cache_mb * 1048576.0));
  if (cache_bytes > 0 && frames <= 1 && !(budget > 0) && !c.quiet)
    std::fprintf(stderr, "mdtrender: note: --cache-mb limits the pages kept between frames: it has no effect "
                         "without --frames or --time-budget\n");
  try {
    // Outputs that are the input (or one another) are refused before anything is written.
    auto same = [](const std::string& x, const std::string& y) {
      std::error_code ec;
      if (std::filesystem::exists(x, ec) && std::filesystem::exists(y, ec))
        return std::filesystem::equivalent(x, y, ec) && !ec;  // also hard links
      const auto a = std::filesystem::weakly_canonical(x, ec);
      if (ec) return false;
      const auto b = std::filesystem::weakly_canonical(y, ec);
      return !ec && a == b;
    };
    for (const std::string* in : {&c.input, &c.tf_path}) {
      if (in->empty()) continue;
      if (same(out_png, *in)) throw UsageError{"--output: writing " + out_png + " would overwrite the input " + *in};
      if (!out_exr.empty() && same(out_exr, *in))
        throw UsageError{"--exr: writing " + out_exr + " would overwrite the input " + *in};
    }
    if (!out_exr.empty() && same(out_exr, out_png)) throw UsageError{"--exr: " + out_exr + " is also the PNG output"};
    for (const std::string* p : {&out_png, &out_exr})
      if (*p == "-") throw UsageError{"-: standard input and output are not supported: name a file"};
    // The output is a PNG whatever its name: a name saying otherwise (x.jpg) is refused.
    auto lower = [](std::string e) {
      for (auto& ch : e) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
      return e;
    };
    auto ext = [&](const std::string& p) { return lower(std::filesystem::path(p).extension().string()); };
    // ".png" alone is a hidden file without an extension: say the name is missing.
    auto bare = [&](const std::string& p, const char* e) { return lower(std::filesystem::path(p).filename().string()) == e; };
    if (bare(out_png, ".png"))
      throw UsageError{"--output: " + out_png + " is only an extension: give it a name before .png (out.png)"};
    if (bare(out_exr, ".exr"))
      throw UsageError{"--exr: " + out_exr + " is only an extension: give it a name before .exr (out.exr)"};
    if (ext(out_png) != ".png") throw UsageError{"--output: " + out_png + " must end in .png (the image is a PNG)"};
    if (!out_exr.empty() && ext(out_exr) != ".exr") throw UsageError{"--exr: " + out_exr + " must end in .exr"};
    // An output that cannot be written is said before the render (minutes at error 0 on a
    // large file), and again before writing (the directory may go meanwhile).
    for (const std::string* p : {&out_png, &out_exr})
      if (auto st = output_problem(*p); !st) return fail_on(*p, st);
    std::string subject;
    auto s = setup(c, subject);
    if (!s) return fail_on(subject, s.status());
    // What opening the file read (header, section table, top records, page index): part of
    // what the frame needs, counted as mdtcodec decompress counts it.
    const uint64_t open_bytes = s->reader.stats().bytes_read;
    s->opt.traversal.error = error;
    // Node records hold their models in float32 (format-spec §4): a depth-limited view of f64
    // data below its normal range draws coarse nodes with fewer digits, or as 0.
    {
      const mdt::FileInfo& info = s->reader.info();
      const double magnitude = std::max(std::fabs(info.min), std::fabs(info.max));
      if ((c.max_depth >= 0 || budget > 0) && !c.quiet && info.type == mdt::SampleType::f64 && magnitude > 0 &&
          magnitude < static_cast<double>(std::numeric_limits<float>::min()))
        std::fprintf(stderr,
                     "mdtrender: note: the samples (largest magnitude %.6g) are below float32's normal range, in "
                     "which node records store their models: this depth-limited view draws coarse nodes with fewer "
                     "digits, or as 0 below 1.4e-45; rescale the volume to keep them\n",
                     magnitude);
    }
    auto renderer = Renderer::create();
    if (!renderer) return fail(renderer.status().to_string());
    renderer->set_opacity_mode(c.opacity == "per-vertex" ? OpacityMode::per_vertex : OpacityMode::per_fragment);
    double calibration_ms_per_node = 0, calibration_fixed_ms = 0;
    if (budget > 0) {
      // Calibrate on this machine: a frame costs a fixed part (clearing, reading back the
      // image) plus a part per drawn node. Two warm frames at different depths (after a cold
      // one that decodes their pages) separate the two; a single frame's time over its few
      // nodes charged the fixed part to them, 3-30x the real cost per node, and picked far too
      // shallow a depth. The traversal then spends the budget less the fixed part on nodes.
      // Deeper nodes are smaller and cost less each, so the estimate errs on the safe side for
      // the levels below the calibrated ones (HeadMRVolume's finest level: 3.6x its real cost).
      // The calibration depths stay moderate whatever the volume's size: at most about 2^15
      // nodes (depth 5 with three imaged axes; root height - 2, as before, on smaller trees).
      // Two below the root of a 512^3 tree drew 2 million nodes per calibration frame, seven
      // of them, and kept every page they decoded: 19 s and 1.2 GB for a 500 ms budget.
      RenderOptions cal = s->opt;
      const mdt::FileInfo& fi = s->reader.info();
      int imaged = 0;
      for (int a : cal.traversal.imaged_axes) {
        if (a < 0 || a >= fi.rank) continue;
        const auto ua = static_cast<std::size_t>(a);
        const uint64_t extent = cal.traversal.region && ua < cal.traversal.region->lo.size()
                                    ? cal.traversal.region->hi[ua] - cal.traversal.region->lo[ua]
                                    : fi.dims[ua];
        imaged += extent > 1;
      }
      const int deep = std::max(1, std::min(fi.root_height - 2, 15 / std::max(1, imaged)));
      cal.traversal.max_depth = s->opt.traversal.max_depth >= 0 ? std::min(deep, s->opt.traversal.max_depth) : deep;
      // Untimed: decodes the pages the timed frames then reuse (keep_page_cache).
      cal.traversal.keep_page_cache = true;
      cal.traversal.page_cache_bytes = cache_bytes;
      auto r = render_file(*renderer, s->reader, cal);
      if (!r) return fail_on(c.input, r.status());
      auto time_at = [&](int depth, double& ms, double& nodes) -> mdt::Status {
        cal.traversal.max_depth = depth;
        std::vector<double> t;
        for (int i = 0; i < 3; ++i) {
          auto f = render_file(*renderer, s->reader, cal);
          if (!f) return f.status();
          t.push_back(f->stats.render_ms);
          nodes = static_cast<double>(f->stats.nodes_drawn);
        }
        std::sort(t.begin(), t.end());
        ms = t[1];
        return mdt::Status::ok();
      };
      double ms_deep = 0, n_deep = 0, ms_shallow = 0, n_shallow = 0;
      const int deep_depth = cal.traversal.max_depth;
      if (auto st = time_at(deep_depth, ms_deep, n_deep); !st) return fail_on(c.input, st);
      if (auto st = time_at(std::max(0, deep_depth - 1), ms_shallow, n_shallow); !st) return fail_on(c.input, st);
      if (n_deep > n_shallow && ms_deep > ms_shallow) {
        calibration_ms_per_node = (ms_deep - ms_shallow) / (n_deep - n_shallow);
        calibration_fixed_ms = std::max(0.0, ms_deep - calibration_ms_per_node * n_deep);
      } else {
        calibration_ms_per_node = ms_deep / std::max(1.0, n_deep);
      }
      // A budget below the fixed part draws depth 0 (what the traversal picks when nothing fits).
      s->opt.traversal.time_budget_ms = std::max(budget - calibration_fixed_ms, 1e-9);
      s->opt.traversal.cost_per_node_ms = std::max(calibration_ms_per_node, 1e-12);
    }
    // The first frame is cold (the page cache dropped first, whatever calibration decoded, and
    // each page once drawn); with --frames an untimed frame then decodes the pages again and
    // keeps them, so the timed frames after it time traversal and drawing only, as the sweep
    // does.
    s->opt.traversal.keep_page_cache = false;
    // A long frame (a 512^3 file at error 0 takes a minute) shows a progress line on a
    // terminal (not with -q), from its first second on, erased before anything else prints.
    const bool show = !c.quiet && ::isatty(STDERR_FILENO) == 1;
    bool shown = false;
    if (show) {
      const auto started = std::chrono::steady_clock::now();
      s->opt.traversal.progress = [&shown, started](double f) {
        if (std::chrono::steady_clock::now() - started < std::chrono::seconds(1)) return;
        shown = true;
        std::fprintf(stderr, "\rmdtrender: drawing %3ld %%", std::lround(f * 100));
        std::fflush(stderr);
      };
    }
    auto r = render_file(*renderer, s->reader, s->opt);
    s->opt.traversal.progress = nullptr;
    if (shown) {
      std::fputs("\r\033[K", stderr);
      std::fflush(stderr);
    }
    if (!r) return fail_on(c.input, r.status());
    const double cold_ms = r->stats.render_ms;
    r->stats.bytes_read += open_bytes;
    const uint64_t cold_bytes = r->stats.bytes_read, cold_pages = r->stats.pages_decoded;
    uint64_t warm_pages = 0;
    if (frames > 1) {
      // The image is the last frame's (identical: rendering is deterministic).
      std::vector<double> ms;
      RenderResult f;
      s->opt.traversal.keep_page_cache = true;
      s->opt.traversal.page_cache_bytes = cache_bytes;
      if (auto st = render_file(*renderer, s->reader, s->opt, f); !st) return fail_on(c.input, st);  // warm-up
      for (int i = 0; i < frames; ++i) {
        if (auto st = render_file(*renderer, s->reader, s->opt, f); !st) return fail_on(c.input, st);
        ms.push_back(f.stats.render_ms);
      }
      std::sort(ms.begin(), ms.end());
      f.stats.render_ms = ms.size() % 2 ? ms[ms.size() / 2] : 0.5 * (ms[ms.size() / 2 - 1] + ms[ms.size() / 2]);
      f.stats.bytes_read = cold_bytes;  // what the render needs of the file
      warm_pages = f.stats.pages_decoded;
      f.stats.pages_decoded = cold_pages;
      r->stats = f.stats;
      r->image = std::move(f.image);
    }
    // An empty image is written (it is the answer), but not silently (a constant volume has
    // had its note already).
    if (r->stats.frame.fragments == 0 && !c.quiet && s->reader.info().min != s->reader.info().max) {
      const uint64_t drawn = r->stats.nodes_drawn;
      if (drawn > 0 && r->stats.frame.boxes_transparent == drawn)
        std::fprintf(stderr, "mdtrender: note: the image is empty: the transfer function makes %s %llu drawn "
                             "box%s transparent%s\n",
                     drawn == 1 ? "the" : "all", static_cast<unsigned long long>(drawn), drawn == 1 ? "" : "es",
                     budget > 0 && r->stats.max_depth_used >= 0 && r->stats.max_depth_used <= 1
                         ? " (the time budget allowed only the coarsest levels)" : "");
      else if (drawn > 0)
        std::fprintf(stderr, "mdtrender: note: the image is empty: no drawn box covers a pixel centre at %dx%d "
                             "(a larger --size or --zoom shows them)\n",
                     r->image.width, r->image.height);
      else
        std::fprintf(stderr, "mdtrender: note: the image is empty: no node was drawn (the region or clipping "
                             "leaves nothing in view)\n");
    }
    const Image8 img8 = alpha ? to_rgba8(r->image) : to_rgb8(r->image);
    // The PNG and the EXR are one output: check both paths before writing either, and take
    // a new PNG back when the EXR fails after all (an old PNG has been replaced by then).
    for (const std::string* p : {&out_png, &out_exr})
      if (auto st = output_problem(*p); !st) return fail_on(*p, st);
    std::error_code ec;
    const bool png_existed = std::filesystem::exists(out_png, ec);
    if (auto st = write_png(out_png, img8); !st) return fail_on(out_png, st);
    if (!out_exr.empty()) {
      if (auto st = write_exr(out_exr, r->image); !st) {
        if (!png_existed) std::filesystem::remove(out_png, ec);
        return fail_on(out_exr, st);
      }
    }
    const RenderStats& st = r->stats;
    if (c.json) {
      json j;
      j["output"] = out_png;
      j["width"] = r->image.width;
      j["height"] = r->image.height;
      add_view_json(j, s->opt);
      j["error"] = error;
      j["render_ms"] = st.render_ms;
      if (frames > 1) {
        j["frames"] = frames;
        j["cold_ms"] = cold_ms;
        j["warm_pages_decoded"] = warm_pages;  // the last warm frame's (0 unless --cache-mb dropped pages)
        j["cached_bytes"] = s->reader.cached_bytes();
        if (cache_mb > 0) j["cache_mb"] = cache_mb;
      }
      j["nodes_visited"] = st.nodes_visited;
      j["nodes_drawn"] = st.nodes_drawn;
      j["boxes_transparent"] = st.frame.boxes_transparent;
      j["triangles"] = st.frame.triangles;
      j["fragments"] = st.frame.fragments;
      j["bytes_read"] = st.bytes_read;
      j["pages_decoded"] = st.pages_decoded;
      j["file_bytes"] = st.file_bytes;
      j["max_depth_used"] = st.max_depth_used;
      if (budget > 0) {
        j["time_budget_ms"] = budget;
        j["cost_per_node_ms"] = calibration_ms_per_node;
        j["fixed_ms"] = calibration_fixed_ms;
        // What the budget was spent on: the fixed part and the drawn nodes at the calibrated cost.
        j["predicted_ms"] = calibration_fixed_ms + calibration_ms_per_node * static_cast<double>(st.nodes_drawn);
      }
      j["renderer"] = renderer->describe();
      std::cout << j.dump(2, ' ', false, json::error_handler_t::replace) << "\n";  // non-UTF-8 text as U+FFFD
    } else if (!c.quiet) {
      // The --json fields that every frame has, in one line.
      std::printf("render_ms=%.2f nodes_drawn=%llu nodes_visited=%llu triangles=%llu fragments=%llu bytes_read=%llu "
                  "pages_decoded=%llu file_bytes=%llu max_depth_used=%d\n",
                  st.render_ms, static_cast<unsigned long long>(st.nodes_drawn),
                  static_cast<unsigned long long>(st.nodes_visited),
                  static_cast<unsigned long long>(st.frame.triangles),
                  static_cast<unsigned long long>(st.frame.fragments),
                  static_cast<unsigned long long>(st.bytes_read), static_cast<unsigned long long>(st.pages_decoded),
                  static_cast<unsigned long long>(st.file_bytes), st.max_depth_used);
    }
    return 0;
  } catch (const UsageError& e) {
    return fail(e.what, kUsage);
  }
}

int run_diff(int argc, char** argv) {
  CLI::App app{"Image error between two PNGs (paper §7): RMS (rme2) and max abs (mae) difference on\n"
               "the 0-255 scale over pixels non-black in either image, and the Table 3 error level\n"
               "(0 identical, 1-4, 5 = worse than level 4).",
               "mdtrender diff"};
  std::string a, b;
  bool as_json = false;
  app.add_option("A", a, "reference PNG (the standard image)")->required();
  app.add_option("B", b, "PNG to compare")->required();
  app.add_flag("--json", as_json, "print JSON");
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    return parse_failure(e, app, argc, argv);
  }
  // Sizes first: two images that cannot be compared are not decoded (an 8000 x 8000 PNG beside
  // a small one cost 490 MB before "image sizes differ").
  auto sa = png_size(a);
  if (!sa) return fail_on(a, sa.status());
  auto sb = png_size(b);
  if (!sb) return fail_on(b, sb.status());
  if (mdt::Status st = same_size(sa->first, sa->second, sb->first, sb->second); !st) return fail(st.to_string());
  auto ia = read_png_rgb(a);
  if (!ia) return fail_on(a, ia.status());
  auto ib = read_png_rgb(b);
  if (!ib) return fail_on(b, ib.status());
  auto d = image_difference(*ia, *ib);
  if (!d) return fail(d.status().to_string());
  if (as_json) {
    json j;
    j["rme2"] = d->rme2;
    j["mae"] = d->mae;
    j["level"] = d->level;
    j["pixels"] = d->pixels;
    j["mask"] = "non-black in either image";
    std::cout << j.dump(2, ' ', false, json::error_handler_t::replace) << "\n";  // non-UTF-8 text as U+FFFD
  } else {
    std::printf("rme2=%.4f mae=%.0f level=%d pixels=%llu\n", d->rme2, d->mae, d->level,
                static_cast<unsigned long long>(d->pixels));
  }
  return 0;
}

int run_sweep(int argc, char** argv) {
  CLI::App app{"Table 3 (paper §8.2) for one file and view: the standard image (error 0, all the way\n"
               "down), then the largest error thresholds whose images reach error levels 1-4, with\n"
               "render time (median of --frames after a warm-up frame), speedup, nodes and bytes.",
               "mdtrender sweep"};
  Common c;
  c.add_to(app);
  SweepOptions sw;
  app.add_option("--frames", sw.frames, "timed frames per level (default 5)")->check(CLI::Range(1, 1000));
  app.add_option("--max-error", sw.max_error, "largest threshold searched (default 16)")->check(finite_number(true));
  app.add_option("--steps", sw.bisection_steps, "bisection steps per level (default 7)")->check(CLI::Range(0, 40));
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    return parse_failure(e, app, argc, argv);
  }
  try {
    std::string subject;
    auto s = setup(c, subject);
    if (!s) return fail_on(subject, s.status());
    const uint64_t open_bytes = s->reader.stats().bytes_read;  // counted in every level's reads
    auto renderer = Renderer::create();
    if (!renderer) return fail(renderer.status().to_string());
    renderer->set_opacity_mode(c.opacity == "per-vertex" ? OpacityMode::per_vertex : OpacityMode::per_fragment);
    // A sweep draws some 80 frames (about a minute on a 256^3 file): on a terminal, a
    // progress line on stderr, erased before anything else is printed.
    const bool show = !c.quiet && ::isatty(STDERR_FILENO) == 1;
    int shown = -1;  // the percentage on the line
    if (show) {
      sw.progress = [&shown](double f) {
        const int pct = static_cast<int>(f * 100);
        if (pct == shown) return;
        shown = pct;
        std::fprintf(stderr, "\rmdtrender sweep: %3d %%", pct);
        std::fflush(stderr);
      };
    }
    auto levels = sweep(*renderer, s->reader, s->opt, sw);
    if (show) {
      std::fputs("\r\033[K", stderr);
      std::fflush(stderr);
    }
    if (!levels) return fail_on(c.input, levels.status());
    for (auto& l : *levels) l.bytes_read += open_bytes;
    if (c.json) {
      json j;
      j["input"] = c.input;
      j["width"] = s->opt.view.width;
      j["height"] = s->opt.view.height;
      add_view_json(j, s->opt);
      j["file_bytes"] = s->reader.info().file_bytes;
      j["levels"] = json::array();
      for (const auto& l : *levels) {
        j["levels"].push_back({{"level", l.level}, {"error", l.error}, {"achieved_level", l.achieved_level},
                               {"render_ms", l.render_ms}, {"speedup", l.speedup}, {"rme2", l.rme2},
                               {"mae", l.mae}, {"nodes_drawn", l.nodes_drawn}, {"triangles", l.triangles},
                               {"fragments", l.fragments}, {"nodes_visited", l.nodes_visited},
                               {"fill_floor_ms", l.fill_floor_ms}, {"frame_fixed_ms", l.frame_fixed_ms},
                               {"fragment_ns", l.fragment_ns},
                               {"bytes_read", l.bytes_read},
                               {"cpu_ms", l.cpu_ms}, {"cpu_speedup", l.cpu_speedup}, {"cold_ms", l.cold_ms},
                               {"cold_cpu_ms", l.cold_cpu_ms}, {"pages_decoded", l.pages_decoded},
                               {"bytes_fraction", static_cast<double>(l.bytes_read) /
                                                      static_cast<double>(std::max<uint64_t>(1, s->reader.info().file_bytes))}});
      }
      std::cout << j.dump(2, ' ', false, json::error_handler_t::replace) << "\n";  // non-UTF-8 text as U+FFFD
    } else {
      std::printf("%-5s %-10s %-8s %10s %8s %9s %8s %8s %6s %12s %12s %12s %6s\n", "level", "error", "achieved",
                  "render_ms", "speedup", "cpu_ms", "cpu_spd", "rme2", "mae", "nodes_drawn", "fragments", "bytes_read",
                  "frac");
      const double fb = static_cast<double>(std::max<uint64_t>(1, s->reader.info().file_bytes));
      for (const auto& l : *levels) {
        std::printf("%-5d %-10.5g %-8d %10.2f %8.2f %9.2f %8.2f %8.3f %6.0f %12llu %12llu %12llu %6.3f\n", l.level,
                    l.error, l.achieved_level, l.render_ms, l.speedup, l.cpu_ms, l.cpu_speedup, l.rme2, l.mae,
                    static_cast<unsigned long long>(l.nodes_drawn), static_cast<unsigned long long>(l.fragments),
                    static_cast<unsigned long long>(l.bytes_read),
                    static_cast<double>(l.bytes_read) / fb);
      }
    }
    return 0;
  } catch (const UsageError& e) {
    return fail(e.what, kUsage);
  }
}

}  // namespace

int main(int argc, char** argv) {
  // A file size limit (ulimit -f) fails the write (EFBIG: one-line error, no temporary file
  // left) instead of ending the process with SIGXFSZ.
  std::signal(SIGXFSZ, SIG_IGN);
  // Ended by a signal (Ctrl-C, kill, a closed terminal or pipe), the temporaries of writes in
  // progress are removed first.
  mdt::remove_temporary_files_on_signals();
#if defined(__GLIBC__)
  // llvmpipe allocates and frees its binned scene memory every frame. With glibc's default
  // trim and mmap thresholds each frame hands megabytes back to the kernel and faults them in
  // again, which doubled the time of coarse (level 4) frames here (perf: ~2,250 page faults
  // per frame). Keep freed memory in the process instead; a frame's peak is unchanged.
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
#endif
  int status;
  try {
    if (argc >= 2 && std::string(argv[1]) == "diff") status = run_diff(argc - 1, argv + 1);
    else if (argc >= 2 && std::string(argv[1]) == "sweep") status = run_sweep(argc - 1, argv + 1);
    else status = run_render(argc, argv);
  } catch (const std::bad_alloc&) {
    // The image, the GL context or a decode too large for the memory the system grants:
    // one line and status 2, as the library's own limit_exceeded, not an abort.
    return fail(mdt::Status(mdt::Error::limit_exceeded, "out of memory (an allocation was refused)").to_string());
  } catch (const std::exception& e) {
    // Nothing here is meant to throw: should something, one line and status 2.
    return fail(std::string("internal error (a bug): ") + e.what());
  }
  // Output on stdout that did not all arrive (a full disk behind a redirection) is a failure.
  errno = 0;
  std::cout.flush();
  if (!std::cout || std::fflush(stdout) != 0 || std::ferror(stdout)) {
    const int err = errno;
    fail(std::string("standard output: io_write: cannot write") + (err != 0 ? std::string(": ") + std::strerror(err) : ""));
    return status == 0 ? kFailed : status;
  }
  return status;
}
