// Private: how many worker threads a page-parallel job uses.
#pragma once

#include <algorithm>
#include <cstddef>
#include <thread>

namespace mdt::detail {

// More threads than this are never started, whatever is asked for.
inline constexpr unsigned kMaxWorkerThreads = 256;

// `requested` as in EncodeOptions::threads: 0 means one per hardware thread (1 when the
// system does not say), anything else is taken as given, up to kMaxWorkerThreads.
inline unsigned worker_threads(unsigned requested) noexcept {
  unsigned n = requested;
  if (n == 0) n = std::max(1u, std::thread::hardware_concurrency());
  return std::min(n, kMaxWorkerThreads);
}

}  // namespace mdt::detail
