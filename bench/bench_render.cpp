// Reference renderer frame times at 512^2 (renderer-notes 1.4: time after a warm-up frame).
// Run: env -u DISPLAY build/bin/mdt_bench --benchmark_filter=Render
#include <benchmark/benchmark.h>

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

// A lossless 64^3 .mdt file through mdt::traverse, at error thresholds 0 and 0.1 sigma.
void BM_RenderFile(benchmark::State& state) {
  const auto model = static_cast<mdt::Model>(state.range(0));
  auto& f = file64(model);
  RenderOptions opt;
  opt.view = {512, 512, 30, 20};
  opt.traversal.error = static_cast<double>(state.range(1)) / 100.0;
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
