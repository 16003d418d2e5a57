// Helpers of the volume-file tests (test_nrrd.cpp, test_nifti_metaimage.cpp): writing and
// reading bytes, noise volumes of every type, gzip streams made by zlib here.
#pragma once

#include <gtest/gtest.h>
#include <zlib.h>

#include <cstdint>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "mdt/synth.hpp"
#include "mdt/volume.hpp"

namespace mdt_test_files {

inline constexpr mdt::SampleType kAllTypes[] = {mdt::SampleType::u8,  mdt::SampleType::i8,  mdt::SampleType::u16,
                                                mdt::SampleType::i16, mdt::SampleType::u32, mdt::SampleType::i32,
                                                mdt::SampleType::f32, mdt::SampleType::f64};

inline void write_bytes(const std::string& path, const std::vector<uint8_t>& b) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
  ASSERT_TRUE(f.good()) << path;
}
inline void write_text(const std::string& path, const std::string& s) {
  write_bytes(path, std::vector<uint8_t>(s.begin(), s.end()));
}
inline std::vector<uint8_t> slurp(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}
inline std::vector<uint8_t> bytes_of(const mdt::Volume& v) { return {v.data(), v.data() + v.byte_size()}; }

// Noise volume: every byte pattern exercised, seeded, deterministic.
inline mdt::Volume noise(mdt::SampleType t, std::vector<uint64_t> dims, uint64_t seed = 3) {
  mdt::SynthOptions o;
  o.dims = std::move(dims);
  o.type = t;
  o.seed = seed;
  auto r = mdt::synthesize(mdt::SynthKind::noise, o);
  EXPECT_TRUE(r.is_ok()) << r.status().to_string();
  return std::move(r).value();
}

// A gzip (RFC 1952) stream of `in`, from zlib directly (not the library's writer).
inline std::vector<uint8_t> gzip(const std::vector<uint8_t>& in) {
  z_stream zs{};
  EXPECT_EQ(deflateInit2(&zs, 9, Z_DEFLATED, 16 + MAX_WBITS, 8, Z_DEFAULT_STRATEGY), Z_OK);
  std::vector<uint8_t> out(deflateBound(&zs, static_cast<uLong>(in.size())) + 64);
  zs.next_in = const_cast<Bytef*>(in.data());
  zs.avail_in = static_cast<uInt>(in.size());
  zs.next_out = out.data();
  zs.avail_out = static_cast<uInt>(out.size());
  EXPECT_EQ(deflate(&zs, Z_FINISH), Z_STREAM_END);
  out.resize(zs.total_out);
  deflateEnd(&zs);
  return out;
}

}  // namespace mdt_test_files
