// Codec benchmarks (issues 3 and 4): encode / decode MB/s per model, file ratios against
// gzip -9 and zstd -19 measured in the same run on the same bytes, error-bounded ratios, the
// cost of node records for H = 1..4 and of page independence, and region decode bytes.
//
//   build/bin/mdt_bench --benchmark_filter=Codec
//
// Volumes: every 3-D volume in ../shared/data (when present) plus generated ones.
#include <benchmark/benchmark.h>
#include <zlib.h>
#include <zstd.h>

#include <chrono>
#include <cstring>
#include <filesystem>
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
    for (const char* n : {"ironProt", "neghip", "bolt", "headsq_quarter", "HeadMRVolume", "hydrogen",
                          "frogtissue_crop", "embryo"}) {
      auto v = mdt::read_nrrd(dir + "/" + n + ".nhdr");
      if (v) out.push_back({n, std::move(v.value())});
    }
    mdt::SynthOptions so;
    so.dims = {128, 128, 128};
    so.type = mdt::SampleType::f32;
    if (auto v = mdt::synthesize(mdt::SynthKind::marschner_lobb, so)) out.push_back({"marschner_lobb_128", std::move(v.value())});
    return out;
  }();
  return vols;
}

std::size_t zstd19_bytes(const mdt::Volume& v) {
  std::vector<uint8_t> out(ZSTD_compressBound(v.byte_size()));
  return ZSTD_compress(out.data(), out.size(), v.data(), v.byte_size(), 19);
}

// Of the long-lived volumes() only: the memo is keyed by address.
std::size_t zstd19(const mdt::Volume& v) {
  static std::map<const mdt::Volume*, std::size_t> memo;
  if (auto it = memo.find(&v); it != memo.end()) return it->second;
  return memo[&v] = zstd19_bytes(v);
}

// The orthant `corner` of the volume halved on every axis as a volume of its own (a copy, row
// by row): axis j spans [0, n/2) if bit j of `corner` is clear, else [n/2, n).
mdt::Volume orthant(const mdt::Volume& v, unsigned corner) {
  std::vector<uint64_t> lo(v.dims().size()), ext(v.dims());
  for (std::size_t j = 0; j < ext.size(); ++j) {
    const uint64_t half = std::max<uint64_t>(1, v.dim(static_cast<int>(j)) / 2);
    const bool upper = (corner >> j & 1) && half < ext[j];
    lo[j] = upper ? half : 0;
    ext[j] = upper ? ext[j] - half : half;
  }
  auto o = mdt::Volume::create(v.type(), ext);
  const std::size_t ss = v.byte_size() / v.sample_count();
  const std::size_t row = static_cast<std::size_t>(ext[0]) * ss;
  std::vector<uint64_t> c(ext.size(), 0), at(ext.size());
  for (uint8_t* dst = o->data(); dst < o->data() + o->byte_size(); dst += row) {
    for (std::size_t j = 0; j < c.size(); ++j) at[j] = lo[j] + c[j];
    std::memcpy(dst, v.data() + v.index(at) * ss, row);
    for (std::size_t j = 1; j < c.size() && ++c[j] == ext[j]; ++j) c[j] = 0;
  }
  return std::move(o.value());
}

// Options coding `part` of a volume of standard deviation `sigma` on its own as `o` codes the
// whole: one page, and the same absolute bound (the relative error rescaled to part's sigma).
mdt::EncodeOptions alone_options(const mdt::EncodeOptions& o, double sigma, const mdt::Volume& part) {
  mdt::EncodeOptions a = o;
  a.page_height = 30;  // capped at the root height: a single page
  const double s = mdt::compute_stats(part).stddev;
  if (o.error > 0 && s > 0) a.error = o.error * sigma / s;
  return a;
}

// Bytes of a file's pages (record and sample blocks): the file without its header, section
// table, top records and page index; 0 on failure.
uint64_t page_content_bytes(const std::vector<uint8_t>& bytes) {
  auto r = mdt::Reader::open_memory(bytes);
  if (!r) return 0;
  uint64_t n = 0;
  for (const mdt::PageStats& p : r->page_stats()) n += p.record_bytes + p.sample_bytes;
  return n;
}

// Share of the file `bytes` that a decode of the lower 1/8 region [0, n/2)^3 of the 3-D
// volume `v` reads (header, top records, page index and the pages it touches); < 0 on failure.
// The counters start at open, so they include what the open reads (header, section table,
// top records, page index).
double lower_region_read_fraction(const std::vector<uint8_t>& bytes, const mdt::Volume& v) {
  auto r = mdt::Reader::open_memory(bytes);
  if (!r) return -1;
  mdt::DecodeOptions d;
  d.region = mdt::Region{{0, 0, 0}, {v.dim(0) / 2, v.dim(1) / 2, v.dim(2) / 2}};
  auto out = r->decode(d);
  if (!out) return -1;
  benchmark::DoNotOptimize(out->data());
  return static_cast<double>(r->stats().bytes_read) / static_cast<double>(bytes.size());
}

// The same for each of the eight 1/8 regions of the volume halved on every axis ([0, n/2) or
// [n/2, n) per axis): {mean, largest} share read; {-1, -1} on failure.
// Each decode counts what the open read (one open serves the eight) plus its own reads.
std::pair<double, double> corner_region_read_fractions(const std::vector<uint8_t>& bytes, const mdt::Volume& v) {
  auto r = mdt::Reader::open_memory(bytes);
  if (!r) return {-1, -1};
  const uint64_t at_open = r->stats().bytes_read;
  double sum = 0, worst = 0;
  for (unsigned c = 0; c < 8; ++c) {
    mdt::DecodeOptions d;
    mdt::Region g{{0, 0, 0}, {0, 0, 0}};
    for (int j = 0; j < 3; ++j) {
      const uint64_t half = v.dim(j) / 2;
      g.lo[static_cast<std::size_t>(j)] = (c >> j & 1) ? half : 0;
      g.hi[static_cast<std::size_t>(j)] = (c >> j & 1) ? v.dim(j) : half;
    }
    d.region = g;
    r->reset_stats();
    auto out = r->decode(d);
    if (!out) return {-1, -1};
    benchmark::DoNotOptimize(out->data());
    const double f = static_cast<double>(at_open + r->stats().bytes_read) / static_cast<double>(bytes.size());
    sum += f;
    worst = std::max(worst, f);
  }
  return {sum / 8, worst};
}

std::size_t gzip9(const mdt::Volume& v) {
  static std::map<const mdt::Volume*, std::size_t> memo;
  if (auto it = memo.find(&v); it != memo.end()) return it->second;
  uLongf cap = compressBound(static_cast<uLong>(v.byte_size()));
  std::vector<uint8_t> out(cap);
  compress2(out.data(), &cap, v.data(), static_cast<uLong>(v.byte_size()), 9);
  return memo[&v] = cap + 18 - 6;  // gzip framing (18 bytes) instead of zlib's (6)
}

const char* model_tag(mdt::Model m) {
  return m == mdt::Model::voxel_mean ? "mean" : m == mdt::Model::voxel_linear ? "vlin" : "cell";
}

void register_all() {
  const double inf = std::numeric_limits<double>::infinity();
  for (const auto& nv : volumes()) {
    const mdt::Volume* v = &nv.v;
    for (mdt::Model m : {mdt::Model::voxel_mean, mdt::Model::voxel_linear, mdt::Model::cell_linear}) {
      for (double err : {0.0, 0.01, 0.05, 0.1}) {
        for (mdt::CodecChoice codec : {mdt::CodecChoice::plain, mdt::CodecChoice::auto_select}) {
          if (m != mdt::Model::voxel_mean && codec == mdt::CodecChoice::plain && err > 0.01) continue;
          const std::string name = std::string("BM_Codec_Encode/") + nv.name + "/" + model_tag(m) + "/e" +
                                   std::to_string(err).substr(0, 4) + (codec == mdt::CodecChoice::plain ? "/plain" : "/auto");
          benchmark::RegisterBenchmark(name.c_str(), [v, m, err, codec, inf](benchmark::State& st) {
            mdt::EncodeOptions o;
            o.model = m;
            o.error = err;
            o.norm_q = inf;
            o.codec = codec;
            mdt::EncodeReport rep;
            std::size_t bytes = 0;
            mdt_bench::peak_reset();
            for (auto _ : st) {
              auto e = mdt::encode(*v, o);
              if (!e) { st.SkipWithError(e.status().to_string().c_str()); return; }
              rep = e->report;
              bytes = e->bytes.size();
              benchmark::DoNotOptimize(e->bytes.data());
            }
            st.SetBytesProcessed(static_cast<int64_t>(st.iterations() * v->byte_size()));
            st.counters["ratio"] = rep.ratio;
            st.counters["vs_zstd19"] = static_cast<double>(zstd19(*v)) / static_cast<double>(bytes);
            st.counters["vs_gzip9"] = static_cast<double>(gzip9(*v)) / static_cast<double>(bytes);
            st.counters["max_err_sigma"] = rep.sigma > 0 ? rep.max_abs_error / rep.sigma : 0;
            st.counters["record_share"] = static_cast<double>(rep.record_bytes) / static_cast<double>(bytes);
            st.counters["peak_MB"] = static_cast<double>(mdt_bench::peak_bytes()) / 1e6;
          })->Unit(benchmark::kMillisecond)->Iterations(1)->Repetitions(3)->ReportAggregatesOnly(true);
        }
        if (err == 0.0 || err == 0.05) {
          const std::string dname = std::string("BM_Codec_Decode/") + nv.name + "/" + model_tag(m) + "/e" + std::to_string(err).substr(0, 4);
          benchmark::RegisterBenchmark(dname.c_str(), [v, m, err, inf](benchmark::State& st) {
            mdt::EncodeOptions o;
            o.model = m;
            o.error = err;
            o.norm_q = inf;
            auto e = mdt::encode(*v, o);
            if (!e) { st.SkipWithError(e.status().to_string().c_str()); return; }
            mdt_bench::peak_reset();
            for (auto _ : st) {
              auto r = mdt::Reader::open_memory(e->bytes);
              auto d = r->decode();
              benchmark::DoNotOptimize(d->data());
            }
            st.SetBytesProcessed(static_cast<int64_t>(st.iterations() * v->byte_size()));
            st.counters["peak_MB"] = static_cast<double>(mdt_bench::peak_bytes()) / 1e6;
          })->Unit(benchmark::kMillisecond)->MinTime(0.5);
          if (err == 0.0) {
            // Coarser-threshold decode of the lossless file: nodes whose stored error is within
            // E sigma are evaluated from their models (DecodeOptions::error).
            for (double coarse : {0.05, 0.2}) {
              const std::string cname = std::string("BM_Codec_CoarseDecode/") + nv.name + "/" + model_tag(m) +
                                        "/e" + std::to_string(coarse).substr(0, 4);
              benchmark::RegisterBenchmark(cname.c_str(), [v, m, coarse](benchmark::State& st) {
                mdt::EncodeOptions o;
                o.model = m;
                auto e = mdt::encode(*v, o);
                if (!e) { st.SkipWithError(e.status().to_string().c_str()); return; }
                double frac = 0;
                for (auto _ : st) {
                  auto r = mdt::Reader::open_memory(e->bytes);
                  mdt::DecodeOptions d;
                  d.error = coarse;
                  auto out = r->decode(d);
                  benchmark::DoNotOptimize(out->data());
                  frac = static_cast<double>(r->stats().bytes_read) / static_cast<double>(e->bytes.size());
                }
                st.SetBytesProcessed(static_cast<int64_t>(st.iterations() * v->byte_size()));
                st.counters["read_frac"] = frac;
              })->Unit(benchmark::kMillisecond)->MinTime(0.5);
            }
          }
        }
      }
    }
    // Cost of node records for H = 1..4 (mean model, lossless): file bytes relative to H = 4.
    const std::string hname = std::string("BM_Codec_RecordHeight/") + nv.name;
    benchmark::RegisterBenchmark(hname.c_str(), [v](benchmark::State& st) {
      std::array<double, 5> size{};
      for (auto _ : st) {
        for (int H = 1; H <= 4; ++H) {
          mdt::EncodeOptions o;
          o.record_height = H;
          o.page_height = std::max(5, H);
          auto e = mdt::encode(*v, o);
          size[static_cast<std::size_t>(H)] = static_cast<double>(e->bytes.size());
          st.counters["records_share_H" + std::to_string(H)] =
              static_cast<double>(e->report.record_bytes) / static_cast<double>(e->bytes.size());
        }
      }
      for (int H = 1; H <= 3; ++H) st.counters["size_H" + std::to_string(H) + "_over_H4"] = size[static_cast<std::size_t>(H)] / size[4];
    })->Unit(benchmark::kMillisecond)->Iterations(1);
    // Issue 4's random-access budget, default options, lossless and L-inf 0.01 sigma: what page
    // independence costs (file bytes over the same encode as one page, minus 1), the share of
    // node records in the file, and the share of the file a 1/8-volume region decode reads.
    for (double err : {0.0, 0.01}) {
      const std::string pname = std::string("BM_Codec_PageCost/") + nv.name + "/e" + std::to_string(err).substr(0, 4);
      benchmark::RegisterBenchmark(pname.c_str(), [v, err](benchmark::State& st) {
        if (v->rank() != 3) { st.SkipWithError("needs a 3-D volume"); return; }
        mdt::EncodeOptions o = err > 0 ? mdt::EncodeOptions::max_error(err) : mdt::EncodeOptions::lossless();
        for (auto _ : st) {
          auto a = mdt::encode(*v, o);
          mdt::EncodeOptions one = o;
          one.page_height = 30;  // capped at the root height: a single page
          auto b = mdt::encode(*v, one);
          if (!a || !b) { st.SkipWithError("encode failed"); return; }
          const double read = lower_region_read_fraction(a->bytes, *v);
          if (read < 0) { st.SkipWithError("region decode failed"); return; }
          const double size = static_cast<double>(a->bytes.size());
          st.counters["pages"] = static_cast<double>(a->report.pages);
          st.counters["independence_cost"] = size / static_cast<double>(b->bytes.size()) - 1.0;
          st.counters["record_share"] = static_cast<double>(a->report.record_bytes) / size;
          st.counters["read_frac_1_8"] = read;
          const auto [corner_mean, corner_max] = corner_region_read_fractions(a->bytes, *v);
          if (corner_mean < 0) { st.SkipWithError("region decode failed"); return; }
          st.counters["read_frac_corner_mean"] = corner_mean;
          st.counters["read_frac_corner_max"] = corner_max;
          st.counters["vs_zstd19"] = static_cast<double>(zstd19(*v)) / size;
          // What any layout must read for the region [0, n/2) (orthant 0), estimated by coding it
          // alone: its file (same options and bound, one page) and its zstd -19 size over the
          // whole volume's. And eight independent pages, one per orthant, cost about what the
          // eight orthants coded alone cost: their pages' bytes summed over the one-page file's
          // (each alone file's header and index left out), minus 1; an estimate from above, since
          // pages inside one file share its header, lattice and upper tree. The largest orthant's
          // pages over the file: about the least a decode of that 1/8 region reads in any such layout.
          const double sigma = mdt::compute_stats(*v).stddev;
          double octants = 0, worst = 0;
          for (unsigned corner = 0; corner < 8; ++corner) {
            const mdt::Volume part = orthant(*v, corner);
            auto q = mdt::encode(part, alone_options(o, sigma, part));
            const uint64_t n = q ? page_content_bytes(q->bytes) : 0;
            if (n == 0) { st.SkipWithError("orthant encode failed"); return; }
            octants += static_cast<double>(n);
            worst = std::max(worst, static_cast<double>(n));
            if (corner == 0) {
              st.counters["region_alone_frac"] = static_cast<double>(q->bytes.size()) / size;
              st.counters["region_alone_zstd19_frac"] =
                  static_cast<double>(zstd19_bytes(part)) / static_cast<double>(zstd19(*v));
            }
          }
          const double one_content = static_cast<double>(page_content_bytes(b->bytes));
          st.counters["octants_alone_cost"] = octants / one_content - 1.0;
          st.counters["worst_octant_alone_frac"] = worst / size;
        }
      })->Unit(benchmark::kMillisecond)->Iterations(1);
      // The same budget at every page height from two below the default to one page: file
      // size over the one-page file, and the share a 1/8 region decode reads.
      const std::string sname = std::string("BM_Codec_PageHeightSweep/") + nv.name + "/e" + std::to_string(err).substr(0, 4);
      benchmark::RegisterBenchmark(sname.c_str(), [v, err](benchmark::State& st) {
        if (v->rank() != 3) { st.SkipWithError("needs a 3-D volume"); return; }
        mdt::EncodeOptions o = err > 0 ? mdt::EncodeOptions::max_error(err) : mdt::EncodeOptions::lossless();
        for (auto _ : st) {
          auto dflt = mdt::encode(*v, o);
          if (!dflt) { st.SkipWithError("encode failed"); return; }
          const mdt::FileInfo info = mdt::Reader::open_memory(dflt->bytes)->info();
          std::vector<std::pair<int, std::vector<uint8_t>>> files;
          for (int P = std::max(info.record_height, info.page_height - 2); P <= info.root_height; ++P) {
            mdt::EncodeOptions op = o;
            op.page_height = P;
            auto e = mdt::encode(*v, op);
            if (!e) { st.SkipWithError("encode failed"); return; }
            files.emplace_back(P, std::move(e->bytes));
          }
          const double one = static_cast<double>(files.back().second.size());
          st.counters["default_P"] = info.page_height;
          for (const auto& [P, bytes] : files) {
            const double read = lower_region_read_fraction(bytes, *v);
            if (read < 0) { st.SkipWithError("region decode failed"); return; }
            const std::string tag = "P" + std::to_string(P);
            st.counters[tag + "_size_over_one_page"] = static_cast<double>(bytes.size()) / one;
            st.counters[tag + "_read_frac_1_8"] = read;
          }
        }
      })->Unit(benchmark::kMillisecond)->Iterations(1);
    }
    // Region decode: bytes read for 1/8 and 1/64 of the volume.
    const std::string rname = std::string("BM_Codec_RegionDecode/") + nv.name;
    benchmark::RegisterBenchmark(rname.c_str(), [v](benchmark::State& st) {
      auto e = mdt::encode(*v, mdt::EncodeOptions::max_error(0.01));
      if (!e || v->rank() < 3) { st.SkipWithError("needs a 3-D volume"); return; }
      double frac8 = 0, frac64 = 0;
      uint64_t samples = 0;
      for (auto _ : st) {
        for (int div : {2, 4}) {
          auto r = mdt::Reader::open_memory(e->bytes);  // counts from open: header and tables too
          mdt::DecodeOptions d;
          d.region = mdt::Region{{0, 0, 0}, {v->dim(0) / static_cast<uint64_t>(div), v->dim(1) / static_cast<uint64_t>(div),
                                            v->dim(2) / static_cast<uint64_t>(div)}};
          auto out = r->decode(d);
          benchmark::DoNotOptimize(out->data());
          samples += out->sample_count();
          (div == 2 ? frac8 : frac64) = static_cast<double>(r->stats().bytes_read) / static_cast<double>(e->bytes.size());
        }
      }
      st.counters["read_frac_1_8"] = frac8;
      st.counters["read_frac_1_64"] = frac64;
      // Output samples of both regions per second (native bytes).
      st.SetBytesProcessed(static_cast<int64_t>(samples * (v->byte_size() / v->sample_count())));
    })->Unit(benchmark::kMillisecond)->Iterations(3);
  }
}

// Thin volumes (generated): the automatic page height counts the volume's extents, so a slab
// of a few slices or a short 4-D series gets pages of about as many samples as a cube. Each:
// the default file against the same encode at the height floor(18/k) the rule starts from
// (64^3 pages in 3-D, 16^4 in 4-D), in bytes and in encode seconds; max_err_sigma checks the
// bound of both.
void register_thin() {
  struct Thin { const char* name; mdt::SynthKind kind; mdt::SampleType type; std::vector<uint64_t> dims; };
  static const Thin thin[] = {
      {"slab_blobs_u16_1024x1024x6", mdt::SynthKind::blobs, mdt::SampleType::u16, {1024, 1024, 6}},
      {"slab_noise_u8_1024x1024x6", mdt::SynthKind::noise, mdt::SampleType::u8, {1024, 1024, 6}},
      {"series_blobs4d_u8_128x128x128x2", mdt::SynthKind::blobs4d, mdt::SampleType::u8, {128, 128, 128, 2}},
      {"strip_marschner_lobb_f32_4096x4096x1", mdt::SynthKind::marschner_lobb, mdt::SampleType::f32, {4096, 4096, 1}},
  };
  for (const Thin& t : thin) {
    for (double err : {0.0, 0.01}) {
      const std::string name = std::string("BM_Codec_ThinVolume/") + t.name + "/e" + std::to_string(err).substr(0, 4);
      benchmark::RegisterBenchmark(name.c_str(), [&t, err](benchmark::State& st) {
        mdt::SynthOptions so;
        so.dims = t.dims;
        so.type = t.type;
        auto v = mdt::synthesize(t.kind, so);
        if (!v) { st.SkipWithError(v.status().to_string().c_str()); return; }
        mdt::EncodeOptions o = err > 0 ? mdt::EncodeOptions::max_error(err) : mdt::EncodeOptions::lossless();
        mdt::EncodeOptions cube = o;
        cube.page_height = 18 / static_cast<int>(t.dims.size());
        for (auto _ : st) {
          const auto t0 = std::chrono::steady_clock::now();
          auto a = mdt::encode(*v, o);
          const auto t1 = std::chrono::steady_clock::now();
          auto b = mdt::encode(*v, cube);
          const auto t2 = std::chrono::steady_clock::now();
          if (!a || !b) { st.SkipWithError("encode failed"); return; }
          st.counters["default_P"] = mdt::Reader::open_memory(a->bytes)->info().page_height;
          st.counters["cube_P"] = cube.page_height;
          st.counters["default_ratio"] = a->report.ratio;
          st.counters["cube_ratio"] = b->report.ratio;
          st.counters["default_over_cube_bytes"] =
              static_cast<double>(a->bytes.size()) / static_cast<double>(b->bytes.size());
          st.counters["default_over_cube_seconds"] =
              std::chrono::duration<double>(t1 - t0).count() / std::chrono::duration<double>(t2 - t1).count();
          const double sigma = a->report.sigma > 0 ? a->report.sigma : 1;
          st.counters["max_err_sigma"] = std::max(a->report.max_abs_error, b->report.max_abs_error) / sigma;
        }
      })->Unit(benchmark::kMillisecond)->Iterations(1)->Repetitions(3);
    }
  }
}

// A long 1-D signal against a cube of the same sample count (102^3 = 1,061,208), voxel-linear
// at 0.01 sigma: encode seconds of each and their ratio. The 1-D tree is binary, 21 levels
// deep; its pages' record blocks are large and repetitive, where zlib level 9 took 3 of the
// 4.3 s of the command (now level 6 from 64 KiB on: median 1.25 s in the library against the
// cube's 0.36 s, 3.5x; it was about 9x).
void register_long_signal() {
  benchmark::RegisterBenchmark("BM_Codec_LongSignal/blobs_f32_1061208", [](benchmark::State& st) {
    mdt::SynthOptions line, cube;
    line.dims = {1, 1, 1061208};
    cube.dims = {102, 102, 102};
    auto a = mdt::synthesize(mdt::SynthKind::blobs, line);
    auto b = mdt::synthesize(mdt::SynthKind::blobs, cube);
    if (!a || !b) { st.SkipWithError("synthesis failed"); return; }
    const mdt::EncodeOptions o = mdt::EncodeOptions::max_error(0.01, mdt::Model::voxel_linear);
    for (auto _ : st) {
      const auto t0 = std::chrono::steady_clock::now();
      auto ea = mdt::encode(*a, o);
      const auto t1 = std::chrono::steady_clock::now();
      auto eb = mdt::encode(*b, o);
      const auto t2 = std::chrono::steady_clock::now();
      if (!ea || !eb) { st.SkipWithError("encode failed"); return; }
      st.counters["line_seconds"] = std::chrono::duration<double>(t1 - t0).count();
      st.counters["cube_seconds"] = std::chrono::duration<double>(t2 - t1).count();
      st.counters["line_over_cube_seconds"] = st.counters["line_seconds"] / st.counters["cube_seconds"];
      st.counters["line_ratio"] = ea->report.ratio;
    }
  })->Unit(benchmark::kMillisecond)->Iterations(1)->Repetitions(3);
}

// Writing a decoded volume (mdtcodec decompress): heap peak over the volume's bytes per output
// format. The single-file writers built the header and the samples in one buffer, a second
// copy of the volume (mdtcodec's .raw output made the same copy: a 512^3 u16 decode peaked at
// 542 MB RSS, now 280 MB); they now write the two as parts, so the heap peak is the header
// (and, for .nii.gz, the compressed bytes). TIFF is built in memory by libtiff, then written
// atomically: one copy of the volume.
void register_write() {
  for (const char* ext : {".raw", ".nhdr", ".nrrd", ".nii", ".mha", ".mhd", ".nii.gz", ".tif"}) {
    const std::string name = std::string("BM_Io_Write/marschner_lobb_128/") + (ext + 1);
    benchmark::RegisterBenchmark(name.c_str(), [ext](benchmark::State& st) {
      mdt::SynthOptions so;
      so.dims = {128, 128, 128};
      so.type = mdt::SampleType::f32;
      auto v = mdt::synthesize(mdt::SynthKind::marschner_lobb, so);
      if (!v) { st.SkipWithError("synthesis failed"); return; }
      const std::filesystem::path dir = std::filesystem::temp_directory_path() / "mdt_bench_write";
      std::filesystem::create_directories(dir);
      const std::string path = (dir / (std::string("v") + ext)).string();
      mdt_bench::peak_reset();
      for (auto _ : st) {
        const std::string e = ext;
        mdt::NrrdWriteOptions nrrd;
        nrrd.detached = e == ".nhdr";
        const mdt::Status s = e == ".raw"                      ? mdt::write_raw(*v, path)
                              : e == ".nhdr" || e == ".nrrd"   ? mdt::write_nrrd(*v, path, nrrd)
                              : e == ".mha" || e == ".mhd"     ? mdt::write_metaimage(*v, path)
                              : e == ".tif"                    ? mdt::write_tiff(*v, path, {})
                                                               : mdt::write_nifti(*v, path);
        if (!s) { st.SkipWithError(s.to_string().c_str()); return; }
      }
      st.SetBytesProcessed(static_cast<int64_t>(st.iterations() * v->byte_size()));
      st.counters["peak_over_volume"] = static_cast<double>(mdt_bench::peak_bytes()) / static_cast<double>(v->byte_size());
      std::filesystem::remove_all(dir);
    })->Unit(benchmark::kMillisecond)->Iterations(3);
  }
}

const int registered = (register_all(), register_thin(), register_long_signal(), register_write(), 0);

}  // namespace
