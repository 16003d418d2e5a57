// Predictive sample codec: encode/decode throughput on the 256^3 shared volumes and a ratio table
// against zstd -19 of the whole raw file and the SZ3 reference ratios. Each volume is tiled into
// independent 64^3 blocks, as the page writer will. Never run by ctest.
//
//   build/bin/mdt_bench --benchmark_filter=Predictive
#include <benchmark/benchmark.h>
#include <zstd.h>

#include <cstdio>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include "internal/predictive.hpp"

namespace {

using mdt::SampleType;

struct Vol {
  const char* name;
  SampleType type;
  uint32_t dims[3];
  double stddev;
  double sz3_001, sz3_01;  // SZ3 ratios at eps = 0.01 sigma and 0.1 sigma
};
const Vol kVols[] = {
    {"ironProt", SampleType::u8, {68, 68, 68}, 39.6846, 4.17, 14.6},
    {"neghip", SampleType::u8, {66, 66, 66}, 43.0719, 4.05, 15.7},
    {"bolt", SampleType::u8, {70, 123, 66}, 81.4176, 10.3, 25.0},
    {"embryo", SampleType::u8, {256, 256, 256}, 15.2715, 4.86, 9.90},
    {"headsq_quarter", SampleType::i16, {64, 64, 93}, 579.966, 5.30, 14.9},
    {"HeadMRVolume", SampleType::u8, {48, 62, 42}, 35.6058, 1.53, 3.74},
    {"hydrogen", SampleType::f32, {64, 64, 64}, 0.0655666, 72.2, 155},
    {"frogtissue_crop", SampleType::u8, {256, 256, 128}, 3.44597, 20.4, 21.6},
};

std::size_t tsize(SampleType t) { return t == SampleType::u8 ? 1 : t == SampleType::i16 ? 2 : 4; }

struct Tiles {
  std::size_t raw_bytes = 0;
  std::vector<std::vector<uint32_t>> dims;
  std::vector<std::vector<uint8_t>> blocks;
};

const Tiles* tiles(const Vol& v) {
  static std::map<std::string, Tiles> cache;
  auto it = cache.find(v.name);
  if (it != cache.end()) return &it->second;
  const std::string path = std::string(MDT_SHARED_DATA_DIR) + "/" + v.name + ".raw";
  FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return nullptr;
  const std::size_t sz = tsize(v.type);
  std::vector<uint8_t> raw(std::size_t{v.dims[0]} * v.dims[1] * v.dims[2] * sz);
  const bool ok = std::fread(raw.data(), 1, raw.size(), f) == raw.size();
  std::fclose(f);
  if (!ok) return nullptr;
  Tiles t;
  t.raw_bytes = raw.size();
  const uint32_t B = 64;
  for (uint32_t z0 = 0; z0 < v.dims[2]; z0 += B)
    for (uint32_t y0 = 0; y0 < v.dims[1]; y0 += B)
      for (uint32_t x0 = 0; x0 < v.dims[0]; x0 += B) {
        std::vector<uint32_t> bd = {std::min(B, v.dims[0] - x0), std::min(B, v.dims[1] - y0), std::min(B, v.dims[2] - z0)};
        std::vector<uint8_t> blk(std::size_t{bd[0]} * bd[1] * bd[2] * sz);
        for (uint32_t z = 0; z < bd[2]; ++z)
          for (uint32_t y = 0; y < bd[1]; ++y)
            std::memcpy(&blk[(std::size_t{z} * bd[1] + y) * bd[0] * sz],
                        &raw[((std::size_t{z0 + z} * v.dims[1] + y0 + y) * v.dims[0] + x0) * sz], bd[0] * sz);
        t.dims.push_back(bd);
        t.blocks.push_back(std::move(blk));
      }
  return &cache.emplace(v.name, std::move(t)).first->second;
}

double eps_of(const Vol& v, int code) { return code == 0 ? 0.0 : (code == 1 ? 0.01 : 0.1) * v.stddev; }

// args: volume index, eps code (0 lossless, 1 = 0.01 sigma, 2 = 0.1 sigma)
void BM_PredictiveEncode(benchmark::State& state) {
  const Vol& v = kVols[state.range(0)];
  const Tiles* t = tiles(v);
  if (!t) { state.SkipWithError("shared data missing"); return; }
  const double eps = eps_of(v, static_cast<int>(state.range(1)));
  std::size_t bytes = 0;
  for (auto _ : state) {
    bytes = 0;
    for (std::size_t b = 0; b < t->blocks.size(); ++b) {
      std::vector<uint8_t> work = t->blocks[b];
      bytes += mdt::detail::predictive_encode(v.type, t->dims[b], work.data(), nullptr, eps).size();
    }
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * t->raw_bytes));
  state.counters["ratio"] = static_cast<double>(t->raw_bytes) / static_cast<double>(bytes);
  state.SetLabel(v.name);
}

void BM_PredictiveDecode(benchmark::State& state) {
  const Vol& v = kVols[state.range(0)];
  const Tiles* t = tiles(v);
  if (!t) { state.SkipWithError("shared data missing"); return; }
  const double eps = eps_of(v, static_cast<int>(state.range(1)));
  std::vector<std::vector<uint8_t>> payloads;
  for (std::size_t b = 0; b < t->blocks.size(); ++b) {
    std::vector<uint8_t> work = t->blocks[b];
    payloads.push_back(mdt::detail::predictive_encode(v.type, t->dims[b], work.data(), nullptr, eps));
  }
  std::vector<uint8_t> out(64 * 64 * 64 * tsize(v.type));
  for (auto _ : state) {
    for (std::size_t b = 0; b < payloads.size(); ++b) {
      const mdt::Status s = mdt::detail::predictive_decode(v.type, t->dims[b], payloads[b], out.data(), nullptr);
      if (!s) { state.SkipWithError(s.to_string().c_str()); return; }
    }
    benchmark::DoNotOptimize(out.data());
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * t->raw_bytes));
  state.SetLabel(v.name);
}

// One iteration per volume: counters hold ratios vs native bytes and vs zstd -19 of the whole file.
void BM_PredictiveRatio(benchmark::State& state) {
  const Vol& v = kVols[state.range(0)];
  const Tiles* t = tiles(v);
  if (!t) { state.SkipWithError("shared data missing"); return; }
  for (auto _ : state) {
    std::vector<uint8_t> raw;  // reassemble the whole file for zstd -19
    {
      const std::string path = std::string(MDT_SHARED_DATA_DIR) + "/" + v.name + ".raw";
      FILE* f = std::fopen(path.c_str(), "rb");
      raw.resize(t->raw_bytes);
      if (!f || std::fread(raw.data(), 1, raw.size(), f) != raw.size()) { state.SkipWithError("read"); return; }
      std::fclose(f);
    }
    std::vector<uint8_t> z(ZSTD_compressBound(raw.size()));
    const std::size_t z19 = ZSTD_compress(z.data(), z.size(), raw.data(), raw.size(), 19);
    double ratio[3];
    for (int code = 0; code < 3; ++code) {
      std::size_t bytes = 0;
      for (std::size_t b = 0; b < t->blocks.size(); ++b) {
        std::vector<uint8_t> work = t->blocks[b];
        bytes += mdt::detail::predictive_encode(v.type, t->dims[b], work.data(), nullptr, eps_of(v, code)).size();
      }
      ratio[code] = static_cast<double>(t->raw_bytes) / static_cast<double>(bytes);
    }
    const double zr = static_cast<double>(t->raw_bytes) / static_cast<double>(z19);
    state.counters["zstd19"] = zr;
    state.counters["lossless"] = ratio[0];
    state.counters["lossless_vs_zstd19"] = ratio[0] / zr;
    state.counters["r_0.01sd"] = ratio[1];
    state.counters["vs_sz3_0.01sd"] = ratio[1] / v.sz3_001;
    state.counters["r_0.1sd"] = ratio[2];
    state.counters["vs_sz3_0.1sd"] = ratio[2] / v.sz3_01;
  }
  state.SetLabel(v.name);
}

}  // namespace

// embryo (3) and frogtissue_crop (7) are the 256^3-class volumes of the speed targets.
BENCHMARK(BM_PredictiveEncode)->ArgsProduct({{3, 7}, {0, 1, 2}})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_PredictiveDecode)->ArgsProduct({{3, 7}, {0, 1, 2}})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_PredictiveRatio)->DenseRange(0, 7)->Iterations(1)->Unit(benchmark::kMillisecond);
