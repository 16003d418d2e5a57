// BON tree build throughput (one core) on 256^3 volumes, per model and sample type.
// Bytes processed = input bytes; counter tree_bytes_per_sample = BonTree::memory_bytes() / n.
#include <benchmark/benchmark.h>

#include <cstdint>
#include <limits>
#include <map>
#include <vector>

#include "mdt/synth.hpp"
#include "mdt/tree.hpp"
#include "peak_memory.hpp"

namespace {

const mdt::Volume& volume(mdt::SampleType t) {
  static std::map<mdt::SampleType, mdt::Volume> cache;
  auto it = cache.find(t);
  if (it != cache.end()) return it->second;
  mdt::SynthOptions o;
  o.dims = {256, 256, 256};
  o.type = t;
  o.seed = 7;
  auto v = mdt::synthesize(mdt::SynthKind::blobs, o);
  if (!v.is_ok()) {
    // Deterministic fallback fill if the synthesizer is unavailable.
    auto w = mdt::Volume::create(t, o.dims);
    for (uint64_t i = 0; i < w->sample_count(); ++i)
      w->set(i, static_cast<double>((i * 2654435761u) % 251));
    return cache.emplace(t, std::move(w).value()).first->second;
  }
  return cache.emplace(t, std::move(v).value()).first->second;
}

void run(benchmark::State& state, mdt::Model m, mdt::SampleType t, double q = 2.0) {
  const mdt::Volume& v = volume(t);
  mdt::TreeOptions o;
  o.model = m;
  o.norm_q = q;
  std::size_t bytes = 0;
  mdt_bench::peak_reset();
  for (auto _ : state) {
    auto tree = mdt::BonTree::build(v, o);
    if (!tree.is_ok()) {
      state.SkipWithError(tree.status().to_string().c_str());
      return;
    }
    bytes = tree->memory_bytes();
    benchmark::DoNotOptimize(tree->node(0).error);
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations()) * static_cast<int64_t>(v.byte_size()));
  state.counters["tree_bytes_per_sample"] = static_cast<double>(bytes) / static_cast<double>(v.sample_count());
  state.counters["peak_MB"] = static_cast<double>(mdt_bench::peak_bytes()) / 1e6;
}

void BM_Build_mean(benchmark::State& s) { run(s, mdt::Model::voxel_mean, static_cast<mdt::SampleType>(s.range(0))); }
void BM_Build_voxel_linear(benchmark::State& s) {
  run(s, mdt::Model::voxel_linear, static_cast<mdt::SampleType>(s.range(0)));
}
void BM_Build_cell_linear(benchmark::State& s) {
  run(s, mdt::Model::cell_linear, static_cast<mdt::SampleType>(s.range(0)));
}
// q = infinity (the L-infinity nodal error, the encoder's default).
constexpr double kInf = std::numeric_limits<double>::infinity();
void BM_Build_mean_linf(benchmark::State& s) {
  run(s, mdt::Model::voxel_mean, static_cast<mdt::SampleType>(s.range(0)), kInf);
}
void BM_Build_voxel_linear_linf(benchmark::State& s) {
  run(s, mdt::Model::voxel_linear, static_cast<mdt::SampleType>(s.range(0)), kInf);
}
void BM_Build_cell_linear_linf(benchmark::State& s) {
  run(s, mdt::Model::cell_linear, static_cast<mdt::SampleType>(s.range(0)), kInf);
}

// Argument: the SampleType value (7 = f32, 1 = u8).
#define MDT_TYPES ->Arg(static_cast<int>(mdt::SampleType::f32))->Arg(static_cast<int>(mdt::SampleType::u8)) \
                      ->Unit(benchmark::kMillisecond)->UseRealTime()
BENCHMARK(BM_Build_mean) MDT_TYPES;
BENCHMARK(BM_Build_voxel_linear) MDT_TYPES;
BENCHMARK(BM_Build_cell_linear) MDT_TYPES;
BENCHMARK(BM_Build_mean_linf) MDT_TYPES;
BENCHMARK(BM_Build_voxel_linear_linf) MDT_TYPES;
BENCHMARK(BM_Build_cell_linear_linf) MDT_TYPES;

}  // namespace


