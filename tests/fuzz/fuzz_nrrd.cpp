// Target: the NRRD header parser and data reader (attached .nrrd from the input bytes).
#include "fuzz_common.hpp"
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // read_nrrd takes a path: the input goes to a scratch file (removed at exit: ctest's replay
  // used to leave one in /dev/shm per run).
  static const std::string path = mdt_fuzz::scratch_file("nrrd", ".nrrd");
  mdt_fuzz::write_scratch(path, data, size);
  (void)mdt::read_nrrd(path, mdt_fuzz::volume_limits());
  return 0;
}
