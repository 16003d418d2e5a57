// Shared by the fuzz targets: the API limits used when decoding hostile bytes, and scratch
// files for the readers that take a path.
#pragma once
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "mdt/mdt.hpp"

namespace mdt_fuzz {
// Small limits so a fuzzer never allocates more than a few MB. With checksums off (the
// default here) mutated bytes get past the CRCs to the parsers and decoders behind them.
inline mdt::DecodeLimits limits(bool verify_checksums = false) {
  mdt::DecodeLimits l;
  l.max_samples = 1u << 20;
  l.max_extent = 1u << 12;
  l.max_nodes = 1u << 20;
  l.max_pages = 1u << 12;
  l.max_section_bytes = 1u << 24;
  l.max_page_bytes = 1u << 24;
  l.verify_checksums = verify_checksums;
  return l;
}

// A scratch file for targets whose API takes a path: in memory (/dev/shm) when there is one, so
// the fuzzer spends its time parsing rather than in the kernel; named by the target, the
// process and `ext` (which tells read_volume the format); removed at exit.
inline std::string scratch_file(const std::string& target, const std::string& ext) {
  static std::vector<std::string> made;
  std::string p = (::access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp") + std::string("/mdt-fuzz-") + target + "-" +
                  std::to_string(::getpid()) + ext;
  if (made.empty()) std::atexit([] { for (const auto& f : made) std::remove(f.c_str()); });
  made.push_back(p);
  return p;
}

// Writes the bytes to `path` (replacing it).
inline void write_scratch(const std::string& path, const uint8_t* data, size_t size) {
  if (std::FILE* f = std::fopen(path.c_str(), "wb")) {
    std::fwrite(data, 1, size, f);
    std::fclose(f);
  }
}

// The volume limits of the volume-file targets: a few MB at the most.
inline mdt::VolumeLimits volume_limits() {
  mdt::VolumeLimits lim;
  lim.max_samples = 1u << 20;
  lim.max_extent = 1u << 12;
  return lim;
}
}  // namespace mdt_fuzz
