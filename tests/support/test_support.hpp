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
