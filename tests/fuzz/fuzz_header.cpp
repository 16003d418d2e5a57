// Target: open (header, section table, top records, page index) and page_stats.
#include "fuzz_common.hpp"
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  auto r = mdt::Reader::open_memory({data, size}, mdt_fuzz::limits());
  if (r) (void)r->page_stats();
  return 0;
}
