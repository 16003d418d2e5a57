// Reference renderer frame times at 512^2 (renderer-notes 1.4: time after a warm-up frame).
// Run: env -u DISPLAY build/bin/mdt_bench --benchmark_filter=Render
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <memory>

#include "mdt/codec.hpp"
#include "mdt/synth.hpp"
#include "mdt/traversal.hpp"
#include "mdtrender/file_render.hpp"
#include "mdtrender/grid_source.hpp"
#include "mdtrender/renderer.hpp"

namespace {

using namespace mdtrender;

Renderer& renderer() {
  static std::unique_ptr<Renderer> r = [] {
    auto c = Renderer::create();
    if (!c) std::abort();
    return std::make_unique<Renderer>(std::move(c.value()));
  }();
  return *r;
}

const mdt::Volume& blobs64() {
  static mdt::Volume v = [] {
    mdt::SynthOptions o;
    o.dims = {64, 64, 64};
    return mdt::synthesize(mdt::SynthKind::blobs, o).value();
  }();
  return v;
}

struct EncodedFile {
  std::vector<uint8_t> bytes;
  mdt::Reader reader;
};

EncodedFile& file64(mdt::Model model) {
  static std::unique_ptr<EncodedFile> files[3];
  auto& f = files[static_cast<int>(model)];
  if (!f) {
    f = std::make_unique<EncodedFile>();
    f->bytes = mdt::encode(blobs64(), mdt::EncodeOptions::lossless(model)).value().bytes;
    f->reader = std::move(mdt::Reader::open_memory(f->bytes).value());
  }
  return *f;
}

// Dense 64^3 grid (no tree: the paper's "No Tree" coherent projection), 512^2.
void BM_RenderDenseGrid(benchmark::State& state) {
  const auto model = static_cast<mdt::Model>(state.range(0));
  const auto& v = blobs64();
  Vec3 lo, hi;
  model_domain(model, {64, 64, 64}, lo, hi);
  const auto cam = Camera::orthographic({512, 512, 30, 20}, lo, hi, {1, 1, 1}).value();
  const auto tf = TransferFunction::default_for(0, 1, std::sqrt(3.0) * 64);
  auto frame = [&] {
    (void)renderer().begin_frame(cam, tf);
    (void)for_each_grid_box(v, model, cam.view_dir_index(), [](const mdt::DrawNode& n) { renderer().draw(n); });
    auto img = renderer().end_frame();
    benchmark::DoNotOptimize(img);
  };
  frame();  // warm-up: llvmpipe compiles state variants on first use
  for (auto _ : state) frame();
  state.counters["boxes"] = static_cast<double>(renderer().stats().boxes);
  state.counters["triangles"] = static_cast<double>(renderer().stats().triangles);
  state.SetLabel(mdt::model_name(model));
}
BENCHMARK(BM_RenderDenseGrid)->Arg(0)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

// A lossless 64^3 .mdt file through mdt::traverse, at error thresholds 0 and 0.1 sigma; warm
// frames (decoded pages kept), as mdtrender --frames and the sweep time them.
void BM_RenderFile(benchmark::State& state) {
  const auto model = static_cast<mdt::Model>(state.range(0));
  auto& f = file64(model);
  RenderOptions opt;
  opt.view = {512, 512, 30, 20};
  opt.traversal.error = static_cast<double>(state.range(1)) / 100.0;
  opt.traversal.keep_page_cache = true;  // warm frames: the first one decodes the pages
  RenderStats st;
  auto frame = [&] {
    auto r = render_file(renderer(), f.reader, opt);
    if (r) st = r->stats;
  };
  frame();
  for (auto _ : state) frame();
  state.counters["nodes_drawn"] = static_cast<double>(st.nodes_drawn);
  state.counters["bytes_read"] = static_cast<double>(st.bytes_read);
  state.SetLabel(std::string(mdt::model_name(model)) + " error=" + std::to_string(opt.traversal.error));
}
BENCHMARK(BM_RenderFile)->Args({0, 0})->Args({0, 10})->Args({2, 0})->Args({2, 10})->Unit(benchmark::kMillisecond)->UseRealTime();

// The allowed-time option (TraversalOptions::time_budget_ms, `mdtrender --time-budget`):
// calibrate the cost per drawn node with one frame at a moderate depth (as mdtrender does),
// then render with the budget; reports achieved/budget. Stated slack: a frame meets its
// budget when achieved <= 1.25 x budget (within_slack = 1). Frames are warm (page cache
// kept), so the calibration and the budgeted frames measure the same work.
void BM_Render_TimeBudget(benchmark::State& state) {
  const auto model = static_cast<mdt::Model>(state.range(0));
  const double budget = static_cast<double>(state.range(1));
  auto& f = file64(model);
  RenderOptions cal;
  cal.view = {512, 512, 30, 20};
  cal.traversal.keep_page_cache = true;
  cal.traversal.max_depth = std::max(1, f.reader.info().root_height - 2);
  RenderResult r;
  (void)render_file(renderer(), f.reader, cal, r);  // warm-up (decodes the pages it needs)
  (void)render_file(renderer(), f.reader, cal, r);
  const double cost = r.stats.render_ms / static_cast<double>(std::max<uint64_t>(1, r.stats.nodes_drawn));
  RenderOptions opt = cal;
  opt.traversal.max_depth = -1;
  opt.traversal.time_budget_ms = budget;
  opt.traversal.cost_per_node_ms = cost;
  (void)render_file(renderer(), f.reader, opt, r);  // warm-up at the chosen depth
  double sum_ms = 0, max_ms = 0;
  int n = 0;
  for (auto _ : state) {
    (void)render_file(renderer(), f.reader, opt, r);
    sum_ms += r.stats.render_ms;
    max_ms = std::max(max_ms, r.stats.render_ms);
    ++n;
  }
  const double achieved = n ? sum_ms / n : 0;
  state.counters["budget_ms"] = budget;
  state.counters["achieved_ms"] = achieved;
  state.counters["max_ms"] = max_ms;
  state.counters["achieved_over_budget"] = achieved / budget;
  state.counters["within_slack"] = achieved <= 1.25 * budget ? 1 : 0;
  state.counters["depth"] = r.stats.max_depth_used;
  state.counters["nodes_drawn"] = static_cast<double>(r.stats.nodes_drawn);
  state.counters["cost_per_node_us"] = cost * 1e3;
  state.SetLabel(std::string(mdt::model_name(model)) + " budget=" + std::to_string(state.range(1)) + "ms");
}
BENCHMARK(BM_Render_TimeBudget)
    ->Args({0, 20})->Args({0, 50})->Args({0, 100})->Args({2, 50})
    ->Unit(benchmark::kMillisecond)->UseRealTime();

// Traversal alone (no drawing): how much of a frame is the library's.
void BM_TraverseOnly(benchmark::State& state) {
  auto& f = file64(mdt::Model::voxel_mean);
  mdt::TraversalOptions t;
  t.view_dir = {-0.4, -0.3, -0.8};
  uint64_t n = 0;
  for (auto _ : state) {
    auto r = mdt::traverse(f.reader, t, [&](const mdt::DrawNode&) { ++n; });
    benchmark::DoNotOptimize(r);
  }
  state.counters["nodes"] = benchmark::Counter(static_cast<double>(n), benchmark::Counter::kAvgIterations);
}
BENCHMARK(BM_TraverseOnly)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
