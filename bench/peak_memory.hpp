// Peak heap bytes of C++ allocations (operator new) inside the benchmark binary, for the
// "peak memory" counters. Allocations made by C libraries (zlib, zstd, liblzma, Mesa) through
// malloc are not seen; for the encoders that is the back ends' few-MB work space.
#pragma once
#include <cstddef>

namespace mdt_bench {
// Starts a measurement: the peak is reset to the bytes allocated now.
void peak_reset() noexcept;
// Highest allocated bytes since peak_reset(), minus those allocated at the reset.
std::size_t peak_bytes() noexcept;
}  // namespace mdt_bench
