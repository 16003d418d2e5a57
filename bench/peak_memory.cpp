// Replaces the global operator new/delete of the benchmark binary (not of the library) with
// versions that count live bytes; see peak_memory.hpp.
#include "peak_memory.hpp"

#include <atomic>
#include <cstdlib>
#include <new>

namespace {
std::atomic<std::size_t> live{0}, peak{0}, base{0};
constexpr std::size_t kHeader = alignof(std::max_align_t);  // keeps user pointers aligned

void* allocate(std::size_t n) {
  void* p = std::malloc(n + kHeader);
  if (!p) throw std::bad_alloc();
  *static_cast<std::size_t*>(p) = n;
  const std::size_t now = live.fetch_add(n, std::memory_order_relaxed) + n;
  std::size_t seen = peak.load(std::memory_order_relaxed);
  while (now > seen && !peak.compare_exchange_weak(seen, now, std::memory_order_relaxed)) {
  }
  return static_cast<char*>(p) + kHeader;
}

void release(void* q) noexcept {
  if (!q) return;
  void* p = static_cast<char*>(q) - kHeader;
  live.fetch_sub(*static_cast<std::size_t*>(p), std::memory_order_relaxed);
  std::free(p);
}
}  // namespace

void* operator new(std::size_t n) { return allocate(n); }
void* operator new[](std::size_t n) { return allocate(n); }
void operator delete(void* p) noexcept { release(p); }
void operator delete[](void* p) noexcept { release(p); }
void operator delete(void* p, std::size_t) noexcept { release(p); }
void operator delete[](void* p, std::size_t) noexcept { release(p); }

namespace mdt_bench {
void peak_reset() noexcept {
  const std::size_t now = live.load(std::memory_order_relaxed);
  base.store(now, std::memory_order_relaxed);
  peak.store(now, std::memory_order_relaxed);
}
std::size_t peak_bytes() noexcept {
  return peak.load(std::memory_order_relaxed) - base.load(std::memory_order_relaxed);
}
}  // namespace mdt_bench
