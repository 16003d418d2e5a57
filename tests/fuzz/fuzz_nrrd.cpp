// Target: the NRRD header parser and data reader (attached .nrrd from the input bytes).
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include "fuzz_common.hpp"
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // read_nrrd takes a path: write the input to a file, in memory (/dev/shm) when there is one,
  // so the fuzzer spends its time parsing rather than in the kernel.
  // The file is removed at exit (ctest's replay used to leave one in /dev/shm per run).
  static const std::string path = [] {
    std::string p = (::access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp") + std::string("/mdt-fuzz-nrrd-") +
                    std::to_string(::getpid()) + ".nrrd";
    static std::string to_remove;
    to_remove = p;
    std::atexit([] { std::remove(to_remove.c_str()); });
    return p;
  }();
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
