// Target: the NIfTI, MetaImage and TIFF readers. The first input byte picks the file name
// (its low two bits: 0 .nii, 1 .mha, 2 .nii.gz, read through zlib's gzip reader, 3 .tif),
// the rest is the file. A .hdr pair and a .mhd data file are not exercised here (the readers open
// them with the same code as their single-file forms).
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include "fuzz_common.hpp"
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  static const std::string base = [] {
    std::string p = (::access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp") + std::string("/mdt-fuzz-volfmt-") +
                    std::to_string(::getpid());
    static std::string to_remove;
    to_remove = p;
    std::atexit([] {
      for (const char* e : {".nii", ".nii.gz", ".mha", ".tif"}) std::remove((to_remove + e).c_str());
    });
    return p;
  }();
  static const char* const kNames[] = {".nii", ".mha", ".nii.gz", ".tif"};
  const int kind = data[0] & 3;
  const std::string path = base + kNames[kind];
  if (std::FILE* f = std::fopen(path.c_str(), "wb")) {
    std::fwrite(data + 1, 1, size - 1, f);
    std::fclose(f);
  }
  mdt::VolumeLimits lim;
  lim.max_samples = 1u << 20;
  lim.max_extent = 1u << 12;
  (void)mdt::read_volume(path, lim);
  return 0;
}
