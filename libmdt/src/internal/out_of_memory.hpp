// Private: the library never throws (mdt/error.hpp). Allocations that are sized by the input are
// checked against limits and caught where they are made; every other allocation the system may
// refuse under memory pressure (a vector growing in a page encode, a decoder's buffers) is caught
// at the public entry points by this wrapper and reported as limit_exceeded.
#pragma once

#include <new>
#include <string>

#include "mdt/error.hpp"

namespace mdt::detail {

// f() (returning a Status or a Result); a std::bad_alloc it throws, on this thread or rethrown
// from a worker (run_on_threads), becomes limit_exceeded "out of memory while <doing>".
template <class F>
auto out_of_memory_is_an_error(const char* doing, F&& f) -> decltype(f()) {
  try {
    return f();
  } catch (const std::bad_alloc&) {
    return Status(Error::limit_exceeded, std::string("out of memory while ") + doing + " (an allocation was refused)");
  }
}

}  // namespace mdt::detail
