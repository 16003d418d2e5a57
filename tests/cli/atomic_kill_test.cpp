// "Nothing lost": a process killed at any point of a write leaves either the old output file
// or the complete new one, never a partial file; the input is never changed.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <thread>

#include "cli_run.hpp"
#include "mdt/mdt.hpp"
#include "test_support.hpp"

namespace {

TEST(AtomicWrite, KilledCompressLeavesOldOrCompleteFile) {
  const std::string dir = mdt_test::temp_dir();
  const std::string in = mdt_cli::synth_volume(dir, "marschner-lobb", "96", "in.nhdr");
  const std::string out = dir + "/out.mdt";
  // An existing, valid old output.
  auto old = mdt_cli::run(dir, {"compress", in, out, "--error", "0.1"});
  ASSERT_EQ(old.status, 0) << old.err;
  const uint64_t old_hash = mdt_cli::file_hash(out);
  const uint64_t in_hash = mdt_cli::file_hash(in);
  int killed_mid_run = 0;
  // Kill the tool at increasing delays so some kills land in encoding and some in writing.
  for (int delay_ms : {1, 5, 20, 40, 80, 120, 200, 300}) {
    const pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      const std::string bin = mdt_cli::mdtcodec();
      ::execl(bin.c_str(), bin.c_str(), "compress", in.c_str(), out.c_str(), "--error", "0", "-q",
              static_cast<char*>(nullptr));
      _exit(127);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
    ::kill(pid, SIGKILL);
    int st = 0;
    ::waitpid(pid, &st, 0);
    if (WIFSIGNALED(st)) killed_mid_run++;
    // The output is either the old file or a complete new one that checks.
    ASSERT_TRUE(mdt_cli::exists(out));
    const uint64_t h = mdt_cli::file_hash(out);
    if (h != old_hash) {
      EXPECT_TRUE(mdt::check_file(out).is_ok()) << "partial output after kill at " << delay_ms << " ms";
    }
    EXPECT_EQ(mdt_cli::file_hash(in), in_hash) << "input changed";
  }
  EXPECT_GT(killed_mid_run, 0) << "no kill landed while the tool was running; the test proved nothing";
  // Stray temporaries of killed runs may remain (they are named .*.tmp*), but never under
  // the output's name; they are not mistaken for outputs.
  for (const auto& f : mdt_cli::list_dir(dir))
    if (f.find("out.mdt") != std::string::npos && f != "out.mdt")
      EXPECT_NE(f.find("tmp"), std::string::npos) << f;
}

}  // namespace
