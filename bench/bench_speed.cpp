// Issue 4 speed target: encode >= 60 MB/s and decode >= 120 MB/s of native samples, one core,
// on the 256^3-class volumes (embryo 256^3 u8, frogtissue_crop 256x256x128 u8, and the
// generated mandelbrot 256^3 f32), in memory (no file I/O, no process start), at lossless,
// 0.01 sigma and 0.1 sigma (L-infinity), for each encoder effort and two decode-oriented
// settings. Counters: ratio and the ratio against the default effort's file in the same run.
//
// Baseline in the same run: zstd at levels 3 and 19 on the same native bytes (one thread).
//
//   build/bin/mdt_bench --benchmark_filter=BM_Speed     (bench/tables/speed_library.py tabulates it)
#include <benchmark/benchmark.h>
#include <zstd.h>

#include <algorithm>
#include <array>
#include <limits>
#include <map>
#include <string>

#include "mdt/mdt.hpp"
#include "peak_memory.hpp"

namespace {

struct NamedVolume {
  std::string name;
  mdt::Volume v;
};

const std::vector<NamedVolume>& volumes() {
  static std::vector<NamedVolume> vols = [] {
    std::vector<NamedVolume> out;
    const std::string dir = MDT_SHARED_DATA_DIR;
    for (const char* n : {"embryo", "frogtissue_crop"}) {
      auto v = mdt::read_nrrd(dir + "/" + n + ".nhdr");
      if (v) out.push_back({n, std::move(v.value())});
    }
    mdt::SynthOptions so;
    so.dims = {256, 256, 256};
    so.type = mdt::SampleType::f32;
    if (auto v = mdt::synthesize(mdt::SynthKind::mandelbrot, so)) out.push_back({"mandelbrot256", std::move(v.value())});
    return out;
  }();
  return vols;
}

// Encoder settings measured: the three efforts with the default entropy back end, two
// decode-oriented ones (symbol streams everywhere; LZMA2 off, as its pages decode slowly), and
// `fast` with one thread per hardware thread for the page encodes and decodes (the same file
// as `fast`; every other row is one thread).
struct Config {
  const char* tag;
  mdt::Effort effort;
  mdt::Entropy entropy;
  int lzma_preset;
  unsigned threads = 1;
};
const Config kConfigs[] = {
    {"fast", mdt::Effort::fast, mdt::Entropy::auto_select, 9},
    {"balanced", mdt::Effort::balanced, mdt::Entropy::auto_select, 9},
    {"best", mdt::Effort::best, mdt::Entropy::auto_select, 9},
    {"fast-streams", mdt::Effort::fast, mdt::Entropy::streams, -1},
    {"balanced-streams", mdt::Effort::balanced, mdt::Entropy::streams, -1},
    {"fast-threads", mdt::Effort::fast, mdt::Entropy::auto_select, 9, 0},
};

mdt::EncodeOptions options(double err, const Config& c) {
  mdt::EncodeOptions o;
  o.error = err;
  o.norm_q = std::numeric_limits<double>::infinity();
  o.effort = c.effort;
  o.entropy = c.entropy;
  o.lzma_preset = c.lzma_preset;
  o.threads = c.threads;
  return o;
}

// Encoded files, one per (volume, bound, config), shared by the decode benchmarks.
const std::vector<uint8_t>& encoded(const NamedVolume& nv, double err, const Config& e) {
  static std::map<std::string, std::vector<uint8_t>> memo;
  const std::string key = nv.name + "/" + std::to_string(err) + "/" + e.tag;
  auto it = memo.find(key);
  if (it != memo.end()) return it->second;
  auto r = mdt::encode(nv.v, options(err, e));
  return memo[key] = r ? std::move(r->bytes) : std::vector<uint8_t>{};
}

void register_all() {
  for (const auto& nv : volumes()) {
    const NamedVolume* p = &nv;
    for (int level : {3, 19}) {
      const std::string tail = nv.name + "/zstd" + std::to_string(level);
      benchmark::RegisterBenchmark(("BM_Speed_Baseline_Encode/" + tail).c_str(), [p, level](benchmark::State& st) {
        std::vector<uint8_t> out(ZSTD_compressBound(p->v.byte_size()));
        std::size_t n = 0;
        for (auto _ : st) {
          n = ZSTD_compress(out.data(), out.size(), p->v.data(), p->v.byte_size(), level);
          benchmark::DoNotOptimize(out.data());
        }
        st.SetBytesProcessed(static_cast<int64_t>(st.iterations() * p->v.byte_size()));
        st.counters["ratio"] = static_cast<double>(p->v.byte_size()) / static_cast<double>(n);
      })->Unit(benchmark::kMillisecond)->Iterations(1)->Repetitions(3)->ReportAggregatesOnly(true);
      benchmark::RegisterBenchmark(("BM_Speed_Baseline_Decode/" + tail).c_str(), [p, level](benchmark::State& st) {
        std::vector<uint8_t> z(ZSTD_compressBound(p->v.byte_size()));
        z.resize(ZSTD_compress(z.data(), z.size(), p->v.data(), p->v.byte_size(), level));
        std::vector<uint8_t> back(p->v.byte_size());
        for (auto _ : st) {
          ZSTD_decompress(back.data(), back.size(), z.data(), z.size());
          benchmark::DoNotOptimize(back.data());
        }
        st.SetBytesProcessed(static_cast<int64_t>(st.iterations() * p->v.byte_size()));
        st.counters["ratio"] = static_cast<double>(p->v.byte_size()) / static_cast<double>(z.size());
      })->Unit(benchmark::kMillisecond)->MinTime(1.0)->Repetitions(3)->ReportAggregatesOnly(true);
    }
    for (double err : {0.0, 0.01, 0.1}) {
      const std::string bound = err == 0 ? "lossless" : (err == 0.01 ? "e0.01" : "e0.1");
      for (const Config& e : kConfigs) {
        const std::string tail = nv.name + "/" + bound + "/" + e.tag;
        auto* enc = benchmark::RegisterBenchmark(("BM_Speed_Encode/" + tail).c_str(), [p, err, &e](benchmark::State& st) {
          std::size_t bytes = 0;
          for (auto _ : st) {
            auto r = mdt::encode(p->v, options(err, e));
            if (!r) { st.SkipWithError(r.status().to_string().c_str()); return; }
            bytes = r->bytes.size();
            benchmark::DoNotOptimize(r->bytes.data());
          }
          st.SetBytesProcessed(static_cast<int64_t>(st.iterations() * p->v.byte_size()));
          st.counters["ratio"] = static_cast<double>(p->v.byte_size()) / static_cast<double>(bytes);
          const auto& ref = encoded(*p, err, kConfigs[1]);
          st.counters["size_vs_balanced"] = static_cast<double>(bytes) / static_cast<double>(ref.size());
        });
        enc->Unit(benchmark::kMillisecond)->Iterations(1)->Repetitions(3)->ReportAggregatesOnly(true);
        // Rates from wall time where other threads work too (the calling thread's CPU time
        // would leave theirs out).
        if (e.threads != 1) enc->UseRealTime();
        auto* dec = benchmark::RegisterBenchmark(("BM_Speed_Decode/" + tail).c_str(), [p, err, &e](benchmark::State& st) {
          const auto& bytes = encoded(*p, err, e);
          if (bytes.empty()) { st.SkipWithError("encode failed"); return; }
          for (auto _ : st) {
            auto r = mdt::Reader::open_memory(bytes);
            if (!r) { st.SkipWithError(r.status().to_string().c_str()); return; }
            mdt::DecodeOptions dopt;
            dopt.threads = e.threads;
            auto d = r->decode(dopt);
            if (!d) { st.SkipWithError(d.status().to_string().c_str()); return; }
            benchmark::DoNotOptimize(d->data());
          }
          st.SetBytesProcessed(static_cast<int64_t>(st.iterations() * p->v.byte_size()));
          st.counters["ratio"] = static_cast<double>(p->v.byte_size()) / static_cast<double>(bytes.size());
        });
        dec->Unit(benchmark::kMillisecond)->MinTime(1.0)->Repetitions(3)->ReportAggregatesOnly(true);
        if (e.threads != 1) dec->UseRealTime();
      }
    }
    // Walks coarser than the file's bound on one thread and on one per hardware thread (pages
    // listed by a dry run first): a decode at 0.05 sigma and a selective traversal at 0.05 sigma
    // handing its nodes to a callback that keeps nothing, of the `fast` 0.01 sigma file.
    for (unsigned threads : {1u, 0u}) {
      const std::string tail = nv.name + "/e0.01/coarse0.05/threads" + std::to_string(threads);
      benchmark::RegisterBenchmark(("BM_Speed_CoarseDecode/" + tail).c_str(), [p, threads](benchmark::State& st) {
        const auto& bytes = encoded(*p, 0.01, kConfigs[0]);
        if (bytes.empty()) { st.SkipWithError("encode failed"); return; }
        for (auto _ : st) {
          auto r = mdt::Reader::open_memory(bytes);
          if (!r) { st.SkipWithError(r.status().to_string().c_str()); return; }
          mdt::DecodeOptions dopt;
          dopt.error = 0.05;
          dopt.threads = threads;
          auto d = r->decode(dopt);
          if (!d) { st.SkipWithError(d.status().to_string().c_str()); return; }
          benchmark::DoNotOptimize(d->data());
        }
        st.SetBytesProcessed(static_cast<int64_t>(st.iterations() * p->v.byte_size()));
      })->Unit(benchmark::kMillisecond)->MinTime(1.0)->Repetitions(3)->ReportAggregatesOnly(true)->UseRealTime();
      benchmark::RegisterBenchmark(("BM_Speed_Traverse/" + tail).c_str(), [p, threads](benchmark::State& st) {
        const auto& bytes = encoded(*p, 0.01, kConfigs[0]);
        if (bytes.empty()) { st.SkipWithError("encode failed"); return; }
        uint64_t drawn = 0;
        mdt_bench::peak_reset();
        for (auto _ : st) {
          auto r = mdt::Reader::open_memory(bytes);
          if (!r) { st.SkipWithError(r.status().to_string().c_str()); return; }
          mdt::TraversalOptions t;
          t.error = 0.05;
          t.threads = threads;
          auto s = mdt::traverse(*r, t, [](const mdt::DrawNode& n) { benchmark::DoNotOptimize(&n); });
          if (!s) { st.SkipWithError(s.status().to_string().c_str()); return; }
          drawn = s->nodes_drawn;
        }
        st.SetBytesProcessed(static_cast<int64_t>(st.iterations() * p->v.byte_size()));
        st.counters["nodes_drawn"] = static_cast<double>(drawn);
        // Heap peak of a frame: the decoded pages are dropped as the walk leaves them.
        st.counters["peak_MB"] = static_cast<double>(mdt_bench::peak_bytes()) / 1e6;
      })->Unit(benchmark::kMillisecond)->MinTime(1.0)->Repetitions(3)->ReportAggregatesOnly(true)->UseRealTime();
    }
    // A viewer's warm frames (keep_page_cache) at the file's own threshold, turning between
    // four view directions: with every page kept (cache0) and with the cache held to a quarter
    // of that (page_cache_bytes), which then decodes again each frame what it dropped.
    for (const char* cache : {"cache0", "cache_quarter"}) {
      const std::string name = "BM_Speed_WarmTraverse/" + nv.name + "/e0.01/" + cache;
      const bool quarter = std::string(cache) == "cache_quarter";
      benchmark::RegisterBenchmark(name.c_str(), [p, quarter](benchmark::State& st) {
        const auto& bytes = encoded(*p, 0.01, kConfigs[0]);
        if (bytes.empty()) { st.SkipWithError("encode failed"); return; }
        auto r = mdt::Reader::open_memory(bytes);
        if (!r) { st.SkipWithError(r.status().to_string().c_str()); return; }
        mdt::TraversalOptions t;
        t.error = 0.01;
        t.keep_page_cache = true;
        auto keep_nothing = [](const mdt::DrawNode& n) { benchmark::DoNotOptimize(&n); };
        if (auto s = mdt::traverse(*r, t, keep_nothing); !s) { st.SkipWithError(s.status().to_string().c_str()); return; }
        const uint64_t all = r->cached_bytes();
        if (quarter) t.page_cache_bytes = std::max<uint64_t>(1, all / 4);
        const std::array<std::array<double, 3>, 4> dirs{{{1, 0.2, 0.1}, {-0.3, 1, 0.2}, {-1, -0.2, 0.3}, {0.2, -1, -0.4}}};
        uint64_t frames = 0, pages = 0;
        for (auto _ : st) {
          t.view_dir = dirs[frames++ % dirs.size()];
          auto s = mdt::traverse(*r, t, keep_nothing);
          if (!s) { st.SkipWithError(s.status().to_string().c_str()); return; }
          pages += s->pages_decoded;
        }
        st.SetBytesProcessed(static_cast<int64_t>(st.iterations() * p->v.byte_size()));
        st.counters["all_cached_MB"] = static_cast<double>(all) / 1e6;
        st.counters["cached_MB"] = static_cast<double>(r->cached_bytes()) / 1e6;
        st.counters["pages_per_frame"] = frames ? static_cast<double>(pages) / static_cast<double>(frames) : 0;
      })->Unit(benchmark::kMillisecond)->MinTime(1.0)->Repetitions(3)->ReportAggregatesOnly(true)->UseRealTime();
    }
  }
}

const int registered = (register_all(), 0);

}  // namespace
