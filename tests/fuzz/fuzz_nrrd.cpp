// Target: the NRRD header parser and data reader (attached .nrrd from the input bytes).
#include <unistd.h>

#include <cstdio>
#include <string>

#include "fuzz_common.hpp"
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = "/tmp/mdt-fuzz-nrrd-" + std::to_string(::getpid()) + ".nrrd";
  if (std::FILE* f = std::fopen(path.c_str(), "wb")) {
    std::fwrite(data, 1, size, f);
    std::fclose(f);
  }
  mdt::VolumeLimits lim;
  lim.max_samples = 1u << 20;
  lim.max_extent = 1u << 12;
  (void)mdt::read_nrrd(path, lim);
  return 0;
}
