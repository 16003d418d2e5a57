// Predictive sample codec: encode/decode throughput on the 256^3 shared volumes and a ratio table
// against zstd -19 of the whole raw file and the SZ3 reference ratios. Each volume is tiled into
// independent 64^3 blocks, as the page writer will. Never run by ctest.
//
//   build/bin/mdt_bench --benchmark_filter=Predictive
#include <benchmark/benchmark.h>
#include <zstd.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include "internal/predictive.hpp"
#include "mdt/synth.hpp"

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

// Design study for issue 4's random-access budget on the 64^3-class volumes: what would sub-page
// tiles cost if a page coded its coarse levels once and its fine levels per tile of edge E = 2^m?
// The volume is one block (the baseline: one payload, as a one-page file). Tiled: the samples whose
// coordinates are all multiples of E are coded first (one payload over that subsampled grid); then,
// per tile, its edges (samples with two coordinates multiples of E, predicted along their line),
// its low faces (one coordinate) and its interior, each given every coarser stratum as known
// values, which the cubic stencil of predictive-codec.md §6.2 then never crosses: a tile needs only
// its own interior plus the edges and faces of the tiles one step above it. Every payload's fixed
// header (measured: a payload of one predictable sample, minus one byte) is taken off and 7 bytes
// per tile chunk (range-coder flush and a length) are charged for two chunks per tile (boundary,
// interior): an optimistic estimate of the file a tiled payload would give. `read` is the share a
// decode of [0, n/2) in every axis would read: coarse grid + interiors of the tiles it touches +
// boundaries of those and of the next tile up on every axis.
// args: volume index, bound code (as above), log2 E
void BM_PredictiveTiledStudy(benchmark::State& state) {
  const Vol& v = kVols[state.range(0)];
  const double eps = eps_of(v, static_cast<int>(state.range(1)));
  const int64_t E = int64_t{1} << state.range(2);
  const std::size_t sz = tsize(v.type);
  const int64_t N[3] = {v.dims[0], v.dims[1], v.dims[2]};
  std::vector<uint8_t> raw(static_cast<std::size_t>(N[0] * N[1] * N[2]) * sz);
  {
    const std::string path = std::string(MDT_SHARED_DATA_DIR) + "/" + v.name + ".raw";
    FILE* f = std::fopen(path.c_str(), "rb");
    const bool ok = f && std::fread(raw.data(), 1, raw.size(), f) == raw.size();
    if (f) std::fclose(f);
    if (!ok) { state.SkipWithError("shared data missing"); return; }
  }
  constexpr std::size_t kChunk = 7;
  for (auto _ : state) {
    std::vector<uint8_t> work = raw;
    const std::size_t base = mdt::detail::predictive_encode(v.type, v.dims, work.data(), nullptr, eps).size();
    std::size_t header;
    {
      std::vector<uint8_t> two(2 * sz, 0);
      const uint8_t known[2] = {1, 0};
      const uint32_t d2[1] = {2};
      header = mdt::detail::predictive_encode(v.type, d2, two.data(), known, eps).size() - 1;
    }
    std::vector<uint8_t> rec = raw;  // reconstructed values, the known values of later payloads
    auto at = [&](int64_t x, int64_t y, int64_t z) { return static_cast<std::size_t>((z * N[1] + y) * N[0] + x) * sz; };
    auto stratum = [&](int64_t x, int64_t y, int64_t z) { return (x % E == 0) + (y % E == 0) + (z % E == 0); };
    // Codes the samples of stratum `want` in the box [lo, hi] (inclusive), the box's samples of
    // higher strata known; returns the payload bytes without the fixed header.
    auto code_box = [&](const int64_t lo[3], const int64_t hi[3], int want) -> std::size_t {
      int64_t bn[3];
      std::vector<uint32_t> dims;
      for (int a = 0; a < 3; ++a) {
        bn[a] = hi[a] - lo[a] + 1;
        if (bn[a] > 1) dims.push_back(static_cast<uint32_t>(bn[a]));
      }
      if (dims.empty()) return 0;
      const std::size_t n = static_cast<std::size_t>(bn[0] * bn[1] * bn[2]);
      std::vector<uint8_t> buf(n * sz), known(n);
      std::size_t coded = 0, i = 0;
      for (int64_t z = 0; z < bn[2]; ++z)
        for (int64_t y = 0; y < bn[1]; ++y)
          for (int64_t x = 0; x < bn[0]; ++x, ++i) {
            std::memcpy(&buf[i * sz], &rec[at(lo[0] + x, lo[1] + y, lo[2] + z)], sz);
            const int s = stratum(lo[0] + x, lo[1] + y, lo[2] + z);
            known[i] = s > want;
            coded += s == want;
          }
      if (coded == 0) return 0;
      const std::size_t bytes = mdt::detail::predictive_encode(v.type, dims, buf.data(), known.data(), eps).size();
      i = 0;
      for (int64_t z = 0; z < bn[2]; ++z)
        for (int64_t y = 0; y < bn[1]; ++y)
          for (int64_t x = 0; x < bn[0]; ++x, ++i) std::memcpy(&rec[at(lo[0] + x, lo[1] + y, lo[2] + z)], &buf[i * sz], sz);
      return bytes > header ? bytes - header : 0;
    };
    int64_t C[3], T[3];
    for (int a = 0; a < 3; ++a) {
      C[a] = (N[a] - 1) / E + 1;
      T[a] = (N[a] + E - 1) / E;
    }
    std::size_t coarse;
    {
      std::vector<uint8_t> grid(static_cast<std::size_t>(C[0] * C[1] * C[2]) * sz);
      const uint32_t cd[3] = {static_cast<uint32_t>(C[0]), static_cast<uint32_t>(C[1]), static_cast<uint32_t>(C[2])};
      for (int pass = 0; pass < 2; ++pass) {
        std::size_t i = 0;
        for (int64_t z = 0; z < C[2]; ++z)
          for (int64_t y = 0; y < C[1]; ++y)
            for (int64_t x = 0; x < C[0]; ++x, ++i) {
              uint8_t* g = &grid[i * sz];
              uint8_t* r = &rec[at(x * E, y * E, z * E)];
              pass == 0 ? std::memcpy(g, r, sz) : std::memcpy(r, g, sz);
            }
        if (pass == 0) coarse = mdt::detail::predictive_encode(v.type, cd, grid.data(), nullptr, eps).size();
      }
    }
    const std::size_t ntiles = static_cast<std::size_t>(T[0] * T[1] * T[2]);
    std::vector<std::size_t> boundary(ntiles, kChunk), interior(ntiles, kChunk);
    for (int want = 2; want >= 0; --want)
      for (int64_t tz = 0; tz < T[2]; ++tz)
        for (int64_t ty = 0; ty < T[1]; ++ty)
          for (int64_t tx = 0; tx < T[0]; ++tx) {
            const std::size_t t = static_cast<std::size_t>((tz * T[1] + ty) * T[0] + tx);
            const int64_t lo[3] = {tx * E, ty * E, tz * E};
            for (int free = 0; free < 8; ++free) {  // bit a set: the box spans the tile along axis a
              if (__builtin_popcount(static_cast<unsigned>(free)) != 3 - want) continue;
              int64_t hi[3];
              for (int a = 0; a < 3; ++a) hi[a] = (free >> a & 1) ? std::min(lo[a] + E, N[a] - 1) : lo[a];
              (want == 0 ? interior : boundary)[t] += code_box(lo, hi, want);
            }
          }
    std::size_t total = coarse, read = coarse;
    int64_t R[3], R1[3];
    for (int a = 0; a < 3; ++a) {
      R[a] = (N[a] / 2 - 1) / E + 1;
      R1[a] = std::min(R[a] + 1, T[a]);
    }
    for (int64_t tz = 0; tz < T[2]; ++tz)
      for (int64_t ty = 0; ty < T[1]; ++ty)
        for (int64_t tx = 0; tx < T[0]; ++tx) {
          const std::size_t t = static_cast<std::size_t>((tz * T[1] + ty) * T[0] + tx);
          total += boundary[t] + interior[t];
          if (tx < R1[0] && ty < R1[1] && tz < R1[2]) read += boundary[t];
          if (tx < R[0] && ty < R[1] && tz < R[2]) read += interior[t];
        }
    state.counters["one_block"] = static_cast<double>(base);
    state.counters["tiled"] = static_cast<double>(total);
    state.counters["tiled_over_one_block"] = static_cast<double>(total) / static_cast<double>(base);
    state.counters["read_frac_1_8"] = static_cast<double>(read) / static_cast<double>(total);
  }
  state.SetLabel(v.name);
}

// Design study for 3-D views of 4-D data (bench/results/slice_reads.md: one time step reads every
// page that spans it, 32 steps at the default height): what if a 4-D page coded, once, the
// samples whose spatial coordinates are all even (every time step; the classic order's coarse
// levels and its time passes, predictive-codec.md §5.1), then each time step's remaining samples
// (the finest level's spatial passes, which never leave their time step) as a 3-D payload of its
// own with the coarse samples known? One time step would then read the coarse payload and its own.
// Series: `mdtcodec synth blobs4d` 64^3 x 32 f32 in 32^4 pages (the default height). Each payload
// is a whole predictive payload (its header included), as the naive layout would store it. Also
// measured: the joint pages in the classic order only, whose finest level, like the slices',
// predicts along one axis at a time (the multi-axis order, §5.2, also predicts along time there).
// args: bound code (0 lossless, 1 = 0.01 sigma, 2 = 0.1 sigma)
void BM_PredictiveSlicedStudy(benchmark::State& state) {
  mdt::SynthOptions so;
  so.dims = {64, 64, 64, 32};
  so.type = SampleType::f32;
  auto vol = mdt::synthesize(mdt::SynthKind::blobs4d, so);
  if (!vol) { state.SkipWithError(vol.status().to_string().c_str()); return; }
  const float* v = vol->as<float>();
  const std::size_t n = vol->sample_count();
  double mean = 0, var = 0;
  for (std::size_t i = 0; i < n; ++i) mean += v[i];
  mean /= static_cast<double>(n);
  for (std::size_t i = 0; i < n; ++i) var += (v[i] - mean) * (v[i] - mean);
  const double sigma = std::sqrt(var / static_cast<double>(n));
  const double eps = state.range(0) == 0 ? 0.0 : (state.range(0) == 1 ? 0.01 : 0.1) * sigma;
  constexpr int P = 32, H = P / 2;
  for (auto _ : state) {
    std::size_t joint = 0, joint_classic = 0, coarse = 0, slices = 0;
    for (int z0 = 0; z0 < 64; z0 += P)
      for (int y0 = 0; y0 < 64; y0 += P)
        for (int x0 = 0; x0 < 64; x0 += P) {
          std::vector<float> page(std::size_t{P} * P * P * P), lattice(std::size_t{H} * H * H * P);
          std::size_t o = 0, q = 0;
          for (int t = 0; t < P; ++t)
            for (int z = 0; z < P; ++z)
              for (int y = 0; y < P; ++y)
                for (int x = 0; x < P; ++x) {
                  const float s = v[((std::size_t(t) * 64 + z0 + z) * 64 + y0 + y) * 64 + x0 + x];
                  page[o++] = s;
                  if (!(x & 1) && !(y & 1) && !(z & 1)) lattice[q++] = s;
                }
          const uint32_t d4[4] = {P, P, P, P}, dl[4] = {H, H, H, P}, d3[3] = {P, P, P};
          std::vector<float> work = page;
          joint += mdt::detail::predictive_encode(SampleType::f32, d4, work.data(), nullptr, eps).size();
          work = page;
          mdt::detail::PredictiveParams classic;  // the classic order only (§5.1), as the slices use
          classic.try_multi = false;
          joint_classic += mdt::detail::predictive_encode(SampleType::f32, d4, work.data(), nullptr, eps, classic).size();
          coarse += mdt::detail::predictive_encode(SampleType::f32, dl, lattice.data(), nullptr, eps).size();
          std::vector<uint8_t> known(std::size_t{P} * P * P);
          for (std::size_t i = 0; i < known.size(); ++i) known[i] = !(i & 1) && !((i / P) & 1) && !((i / (P * P)) & 1);
          for (int t = 0; t < P; ++t) {  // the coarse samples as the coarse payload reconstructs them
            std::vector<float> step(page.begin() + std::ptrdiff_t(t) * P * P * P, page.begin() + std::ptrdiff_t(t + 1) * P * P * P);
            for (std::size_t i = 0, c = std::size_t(t) * H * H * H; i < step.size(); ++i)
              if (known[i]) step[i] = lattice[c++];
            slices += mdt::detail::predictive_encode(SampleType::f32, d3, step.data(), known.data(), eps).size();
          }
        }
    const double sliced = static_cast<double>(coarse + slices);
    state.counters["one_payload"] = static_cast<double>(joint);
    state.counters["sliced"] = sliced;
    state.counters["sliced_over_one_payload"] = sliced / static_cast<double>(joint);
    state.counters["classic_over_one_payload"] = static_cast<double>(joint_classic) / static_cast<double>(joint);
    state.counters["coarse_share"] = static_cast<double>(coarse) / sliced;
    state.counters["read_frac_one_step"] = (static_cast<double>(coarse) + static_cast<double>(slices) / P) / sliced;
  }
  state.SetLabel("blobs4d 64x64x64x32 f32");
}

}  // namespace

// embryo (3) and frogtissue_crop (7) are the 256^3-class volumes of the speed targets.
BENCHMARK(BM_PredictiveEncode)->ArgsProduct({{3, 7}, {0, 1, 2}})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_PredictiveDecode)->ArgsProduct({{3, 7}, {0, 1, 2}})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_PredictiveRatio)->DenseRange(0, 7)->Iterations(1)->Unit(benchmark::kMillisecond);
// The 64^3-class volumes (ironProt, neghip, bolt, headsq_quarter, hydrogen), 3 bounds, E = 8, 16.
BENCHMARK(BM_PredictiveTiledStudy)->ArgsProduct({{0, 1, 2, 4, 6}, {0, 1, 2}, {3, 4}})->Iterations(1)->Unit(benchmark::kMillisecond);
// The 4-D sliced-page study: lossless, 0.01 sigma, 0.1 sigma.
BENCHMARK(BM_PredictiveSlicedStudy)->DenseRange(0, 2)->Iterations(1)->Unit(benchmark::kMillisecond);
