// Target: the importance transfer-function parser and evaluation.
#include <string_view>

#include "fuzz_common.hpp"
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  auto f = mdt::ImportanceFunction::parse(std::string_view(reinterpret_cast<const char*>(data), size));
  if (f) {
    (void)(*f)(0.5);
    (void)f->max_over(-1e300, 1e300);
  }
  return 0;
}
