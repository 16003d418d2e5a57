// Private: memory advice for large buffers that are written once, everywhere.
#pragma once

#include <cstddef>
#include <cstdint>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace mdt::detail {

// Buffers at least this large ask for transparent huge pages.
inline constexpr std::size_t kHugePageAdviceBytes = std::size_t{8} << 20;

// Asks the kernel to back the whole 4 KiB pages of [p, p + bytes) with transparent huge pages,
// before the first touch. On a system whose THP mode is "madvise" (as on our CI VM) a large
// buffer otherwise takes one fault per 4 KiB page, which can cost more than the work that fills
// it (a 64 MB decode output: a third of the decode on our VM). Advice only: errors are ignored,
// and other systems do nothing.
inline void advise_huge_pages(const void* p, std::size_t bytes) noexcept {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  if (p == nullptr || bytes < kHugePageAdviceBytes) return;
  const std::uintptr_t page = 4096;
  const std::uintptr_t b = (reinterpret_cast<std::uintptr_t>(p) + page - 1) & ~(page - 1);
  const std::uintptr_t e = (reinterpret_cast<std::uintptr_t>(p) + bytes) & ~(page - 1);
  if (e > b) (void)madvise(reinterpret_cast<void*>(b), e - b, MADV_HUGEPAGE);
#else
  (void)p;
  (void)bytes;
#endif
}

}  // namespace mdt::detail
