#include "test_support.hpp"

#include <gtest/gtest.h>

#include <atomic>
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
std::string temp_dir() {
  static std::atomic<int> counter{0};
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = info ? std::string(info->test_suite_name()) + "." + info->name() : "mdt";
  for (auto& c : name) if (c == '/') c = '_';
  auto dir = std::filesystem::temp_directory_path() /
             ("mdt-test-" + std::to_string(::getpid()) + "-" + std::to_string(counter++) + "-" + name);
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir.string();
}
}  // namespace mdt_test
