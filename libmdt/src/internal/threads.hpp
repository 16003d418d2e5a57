// Private: how many worker threads a page-parallel job uses.
#pragma once

#include <algorithm>
#include <cstddef>
#include <exception>
#include <system_error>
#include <thread>
#include <vector>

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

// Runs work(t) for t = 0 .. n-1: t = 0 on the calling thread, the others on threads of their
// own; returns when every one has returned. The workers share their work through the caller's
// own counters, so a thread the system refuses to start (std::system_error) is simply not
// started: the others take its share. An exception a worker throws is rethrown here, after the
// others have finished (the lowest t's, when several throw).
template <class F>
void run_on_threads(unsigned n, F&& work) {
  std::vector<std::exception_ptr> thrown(std::max(n, 1u));
  auto guarded = [&](unsigned t) {
    try {
      work(t);
    } catch (...) {
      thrown[t] = std::current_exception();
    }
  };
  std::vector<std::thread> pool;
  for (unsigned t = 1; t < n; ++t) {
    try {
      pool.emplace_back(guarded, t);
    } catch (const std::system_error&) {
      break;
    }
  }
  guarded(0);
  for (auto& th : pool) th.join();
  for (auto& e : thrown)
    if (e) std::rethrow_exception(e);
}

}  // namespace mdt::detail
