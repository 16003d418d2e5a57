// Helpers shared by the test binaries.
#include <cstdlib>
#pragma once
#include <string>

namespace mdt_test {
// Directory holding the shared real volumes (../shared/data beside the checkout).
std::string shared_data_dir();
// True if the shared data is present. When it is absent and MDT_REQUIRE_SHARED_DATA is set
// (as .ci/run does), the test fails; otherwise it is skipped with a visible message.
// Use as: if (!mdt_test::have_shared_data()) GTEST_SKIP() << "...";
bool have_shared_data();
std::string source_dir();
std::string bin_dir();
// A fresh empty temporary directory for the current test (removed at exit is not guaranteed).
std::string temp_dir();
}  // namespace mdt_test

#define MDT_REQUIRE_SHARED_DATA()                                                       \
  do {                                                                                  \
    if (!mdt_test::have_shared_data()) {                                                \
      if (std::getenv("MDT_REQUIRE_SHARED_DATA")) {                                     \
        FAIL() << "shared data missing at " << mdt_test::shared_data_dir()              \
               << " but MDT_REQUIRE_SHARED_DATA is set";                                \
      }                                                                                 \
      GTEST_SKIP() << "shared data not found at " << mdt_test::shared_data_dir()        \
                   << " (clone with ../shared beside the checkout to run this test)";   \
    }                                                                                   \
  } while (0)

// True when built with AddressSanitizer (GCC's __SANITIZE_ADDRESS__ or clang's feature test).
#if defined(__SANITIZE_ADDRESS__)
#define MDT_TEST_UNDER_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define MDT_TEST_UNDER_ASAN 1
#endif
#endif
#ifndef MDT_TEST_UNDER_ASAN
#define MDT_TEST_UNDER_ASAN 0
#endif

// Tests that run a tool under an address-space limit (ulimit -v) skip under ASan, whose shadow
// memory needs far more address space than any such limit allows.
#define MDT_SKIP_UNDER_ADDRESS_LIMIT_IF_ASAN()                                                 \
  do {                                                                                         \
    if (MDT_TEST_UNDER_ASAN) GTEST_SKIP() << "an address-space limit and ASan's shadow memory do not mix"; \
  } while (0)
