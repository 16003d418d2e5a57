// Target: the shared check() routine; a file that passes must also decode.
#include <cstdlib>
#include "fuzz_common.hpp"
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const mdt::Status s = mdt::check_memory({data, size}, mdt_fuzz::limits());
  if (s.is_ok()) {
    auto r = mdt::Reader::open_memory({data, size}, mdt_fuzz::limits());
    if (!r || !r->decode()) std::abort();
  }
  return 0;
}
