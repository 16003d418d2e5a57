// Shared by the fuzz targets: the API limits used when decoding hostile bytes.
#pragma once
#include <cstddef>
#include <cstdint>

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
}  // namespace mdt_fuzz
