#include "test_support.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <cstdio>
#include <mutex>
#include <vector>
#include <cstdlib>
#include <filesystem>
#include <unistd.h>

namespace mdt_test {
std::string shared_data_dir() {
  if (const char* e = std::getenv("MDT_SHARED_DATA_DIR")) return e;
  return MDT_SHARED_DATA_DIR;
}
bool have_shared_data() {
  return std::filesystem::exists(std::filesystem::path(shared_data_dir()) / "ironProt.nhdr");
}
std::string source_dir() { return MDT_SOURCE_DIR; }
std::string bin_dir() { return MDT_BIN_DIR; }
namespace {
// The scratch directories of the running test, removed when it ends unless it failed (then
// they are kept for a look, and named) or MDT_KEEP_TEST_DIRS is set: every run left some 500
// directories in /tmp. Tests on threads of their own call temp_dir() from the test's thread.
class TempDirCleaner : public ::testing::EmptyTestEventListener {
 public:
  std::mutex mu;
  std::vector<std::filesystem::path> dirs;
  void OnTestEnd(const ::testing::TestInfo& info) override {
    std::vector<std::filesystem::path> mine;
    {
      std::lock_guard<std::mutex> lock(mu);
      mine.swap(dirs);
    }
    const bool keep = std::getenv("MDT_KEEP_TEST_DIRS") != nullptr || info.result()->Failed();
    for (const auto& d : mine) {
      if (keep) {
        if (info.result()->Failed()) std::fprintf(stderr, "[ kept     ] %s\n", d.string().c_str());
        continue;
      }
      std::error_code ec;
      std::filesystem::remove_all(d, ec);
    }
  }
};
TempDirCleaner* cleaner() {
  // Owned by gtest's listener list once appended.
  static TempDirCleaner* c = [] {
    auto* l = new TempDirCleaner;
    ::testing::UnitTest::GetInstance()->listeners().Append(l);
    return l;
  }();
  return c;
}
}  // namespace

std::string temp_dir() {
  static std::atomic<int> counter{0};
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = info ? std::string(info->test_suite_name()) + "." + info->name() : "mdt";
  for (auto& c : name) if (c == '/') c = '_';
  auto dir = std::filesystem::temp_directory_path() /
             ("mdt-test-" + std::to_string(::getpid()) + "-" + std::to_string(counter++) + "-" + name);
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  if (info) {
    TempDirCleaner* c = cleaner();
    std::lock_guard<std::mutex> lock(c->mu);
    c->dirs.push_back(dir);
  }
  return dir.string();
}
}  // namespace mdt_test
