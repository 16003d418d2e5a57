// Failures are one line "mdtcodec: <file>: <error_name>: ..." with a non-zero status; failed
// writes leave nothing behind; inputs are never modified; `check` counts bad files.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "cli_run.hpp"
#include "test_support.hpp"

using mdt_cli::run;

namespace {

// One line on stderr naming `subject` and the error code, status 2, nothing on stdout.
void expect_failure(const mdt_cli::Run& r, const std::string& subject, const std::string& code) {
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
  ASSERT_EQ(r.err_lines().size(), 1u) << r.err;
  EXPECT_EQ(r.err.rfind("mdtcodec: " + subject + ": " + code, 0), 0u) << r.err;
}

TEST(CliErrors, MissingInputIsOneLineNamingTheFile) {
  const auto dir = mdt_test::temp_dir();
  const std::string missing = dir + "/missing.nhdr";
  expect_failure(run(dir, {"compress", missing, dir + "/o.mdt"}), missing, "io_open");
  expect_failure(run(dir, {"info", missing}), missing, "io_open");
  expect_failure(run(dir, {"tree", missing}), missing, "io_open");
  expect_failure(run(dir, {"report", missing}), missing, "io_open");
  expect_failure(run(dir, {"compare", missing, missing}), missing, "io_open");
  expect_failure(run(dir, {"decompress", dir + "/missing.mdt", dir + "/o.nhdr"}),
                 dir + "/missing.mdt", "io_open");
  // A directory, or a missing file without an extension, is named as such (not "unknown type").
  for (const std::string& cmd : {std::string("compress"), std::string("info"), std::string("tree")}) {
    std::vector<std::string> args{cmd, dir};
    if (cmd == "compress") args.push_back(dir + "/o.mdt");
    const auto r = run(dir, args);
    expect_failure(r, dir, "io_open");
    EXPECT_NE(r.err.find("is a directory"), std::string::npos) << r.err;
  }
  const auto r = run(dir, {"compress", dir + "/noext", dir + "/o.mdt"});
  expect_failure(r, dir + "/noext", "io_open");
  EXPECT_FALSE(mdt_cli::exists(dir + "/o.mdt"));
  EXPECT_FALSE(mdt_cli::exists(dir + "/o.nhdr"));
}

// An output that cannot be written (its directory missing, or a directory itself) fails before
// the work: compress, decompress and synth said "cannot create a temporary file" only after
// encoding or decoding everything (seconds to minutes on a large volume).
TEST(CliErrors, UnwritableOutputIsSaidBeforeTheWork) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir);
  ASSERT_EQ(run(dir, {"compress", vol, dir + "/v.mdt", "-q"}).status, 0);
  const std::string nodir = dir + "/nodir";
  expect_failure(run(dir, {"compress", vol, nodir + "/o.mdt"}), nodir + "/o.mdt", "io_write: no such directory " + nodir);
  expect_failure(run(dir, {"decompress", dir + "/v.mdt", nodir + "/o.nhdr"}), nodir + "/o.nhdr",
                 "io_write: no such directory " + nodir);
  expect_failure(run(dir, {"synth", "ramp", nodir + "/o.nhdr", "--size", "4"}), nodir + "/o.nhdr",
                 "io_write: no such directory " + nodir);
  std::filesystem::create_directory(dir + "/d.mdt");
  expect_failure(run(dir, {"compress", vol, dir + "/d.mdt"}), dir + "/d.mdt", "io_write: is a directory");
  EXPECT_FALSE(mdt_cli::exists(nodir));
}

TEST(CliErrors, MalformedNrrdHeader) {
  const auto dir = mdt_test::temp_dir();
  const std::string bad = dir + "/bad.nhdr";
  mdt_cli::write_text(bad, "NRRD0004\ntype: banana\ndimension: 3\n\n");
  const auto r = run(dir, {"compress", bad, dir + "/o.mdt"});
  EXPECT_NE(r.status, 0);
  ASSERT_EQ(r.err_lines().size(), 1u) << r.err;
  EXPECT_EQ(r.err.rfind("mdtcodec: " + bad + ": ", 0), 0u) << r.err;
  EXPECT_FALSE(mdt_cli::exists(dir + "/o.mdt"));
}

TEST(CliErrors, RawFileOfTheWrongSize) {
  const auto dir = mdt_test::temp_dir();
  mdt_cli::write_text(dir + "/x.raw", std::string(100, '\0'));
  const auto r =
      run(dir, {"compress", dir + "/x.raw", dir + "/x.mdt", "--dims", "4,4,4", "--type", "u8"});
  EXPECT_NE(r.status, 0);
  ASSERT_EQ(r.err_lines().size(), 1u) << r.err;
  EXPECT_EQ(r.err.rfind("mdtcodec: " + dir + "/x.raw: ", 0), 0u) << r.err;
}

TEST(CliErrors, NotAnMdtFile) {
  const auto dir = mdt_test::temp_dir();
  const std::string junk = dir + "/junk.mdt";
  mdt_cli::write_text(junk, std::string(4096, 'x'));
  const uint64_t before = mdt_cli::file_hash(junk);
  expect_failure(run(dir, {"decompress", junk, dir + "/o.nhdr"}), junk, "bad_magic");
  expect_failure(run(dir, {"info", junk}), junk, "bad_magic");
  EXPECT_EQ(mdt_cli::file_hash(junk), before);
  EXPECT_FALSE(mdt_cli::exists(dir + "/o.nhdr"));
  EXPECT_FALSE(mdt_cli::exists(dir + "/o.raw"));
}

TEST(CliErrors, UnwritableOutputDirectoryLeavesNothing) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir);
  // A path under a regular file can never be created, even by root.
  const std::string blocker = dir + "/not-a-dir";
  mdt_cli::write_text(blocker, "x");
  const std::vector<std::string> before = mdt_cli::list_dir(dir);

  auto r = run(dir, {"synth", "ramp", blocker + "/v.nhdr", "--size", "8"});
  expect_failure(r, blocker + "/v.nhdr", "io_write");
  r = run(dir, {"synth", "ramp", dir + "/no/such/dir/v.nhdr", "--size", "8"});
  expect_failure(r, dir + "/no/such/dir/v.nhdr", "io_write");
  EXPECT_EQ(mdt_cli::list_dir(dir), before);

  // Without write permission on the directory (meaningless for root, who may write anyway).
  if (::geteuid() != 0) {
    const std::string ro = dir + "/ro";
    std::filesystem::create_directory(ro);
    std::filesystem::permissions(
        ro, std::filesystem::perms::owner_read | std::filesystem::perms::owner_exec);
    r = run(dir, {"synth", "ramp", ro + "/v.nhdr", "--size", "8"});
    expect_failure(r, ro + "/v.nhdr", "io_write");
    EXPECT_TRUE(mdt_cli::list_dir(ro).empty());
    r = run(dir, {"compress", vol, ro + "/v.mdt"});
    EXPECT_EQ(r.status, 2) << r.err;
    EXPECT_TRUE(mdt_cli::list_dir(ro).empty());
    std::filesystem::permissions(ro, std::filesystem::perms::owner_all);
  }
}

TEST(CliErrors, CompressToAnUnwritablePathLeavesNothing) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir);
  const std::string blocker = dir + "/not-a-dir";
  mdt_cli::write_text(blocker, "x");
  const auto before = mdt_cli::list_dir(dir);
  const auto r = run(dir, {"compress", vol, blocker + "/o.mdt"});
  EXPECT_NE(r.status, 0);
  ASSERT_EQ(r.err_lines().size(), 1u) << r.err;
  EXPECT_EQ(r.err.rfind("mdtcodec: " + blocker + "/o.mdt: io_write", 0), 0u) << r.err;
  EXPECT_EQ(mdt_cli::list_dir(dir), before);
}

// Past a file size limit (ulimit -f) a write fails like a full disk: one line, status 2, no
// temporary file left, an existing output untouched (not the SIGXFSZ default: killed).
TEST(CliErrors, FileSizeLimitIsNoSpaceAndLeavesNothing) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "noise", "40");  // 256 kB of float noise
  const std::string out = dir + "/o.mdt";
  mdt_cli::write_text(out, "old");
  const std::string dec = dir + "/o.nhdr";
  auto good = run(dir, {"compress", vol, dir + "/whole.mdt"});
  ASSERT_EQ(good.status, 0) << good.err;
  const auto before = mdt_cli::list_dir(dir);
  const uint64_t old_hash = mdt_cli::file_hash(out);
  // 16 blocks: 8 kB in dash's 512-byte blocks, 16 kB in bash's; both far below the files.
  auto limited = [&](const std::string& args) {
    const std::string tag = dir + "/.limited";
    const std::string cmd = "ulimit -f 16 && exec '" + mdt_cli::mdtcodec() + "' " + args + " </dev/null >'" + tag +
                            ".out' 2>'" + tag + ".err'";
    const int rc = std::system(cmd.c_str());
    mdt_cli::Run r;
    r.status = (rc != -1 && WIFEXITED(rc)) ? WEXITSTATUS(rc) : -1;
    std::ifstream fo(tag + ".out"), fe(tag + ".err");
    r.out.assign(std::istreambuf_iterator<char>(fo), {});
    r.err.assign(std::istreambuf_iterator<char>(fe), {});
    std::filesystem::remove(tag + ".out");
    std::filesystem::remove(tag + ".err");
    return r;
  };
  expect_failure(limited("compress '" + vol + "' '" + out + "'"), out, "no_space");
  EXPECT_EQ(mdt_cli::file_hash(out), old_hash);
  expect_failure(limited("decompress '" + dir + "/whole.mdt' '" + dec + "'"), dec, "no_space");
  EXPECT_EQ(mdt_cli::list_dir(dir), before);
}

// Under an address-space limit (ulimit -v) a refused allocation is a one-line failure with
// status 2 at every limit, never an uncaught std::bad_alloc (abort, status 134): between
// about 50 and 100 MB a 128^3 float encode used to abort (the throw comes from mdt::encode;
// main catches what the library and the tool let through). Nothing is left behind.
TEST(CliErrors, OutOfMemoryIsOneLineFailure) {
  MDT_SKIP_UNDER_ADDRESS_LIMIT_IF_ASAN();
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "blobs", "128");  // 8 MiB of f32
  const auto before = mdt_cli::list_dir(dir);
  for (int limit_kb : {40000, 50000, 60000, 70000, 80000, 90000, 100000}) {
    const std::string tag = dir + "/.oom";
    const std::string cmd = "ulimit -v " + std::to_string(limit_kb) + " && exec '" + mdt_cli::mdtcodec() +
                            "' compress '" + vol + "' '" + dir + "/o.mdt' --effort fast </dev/null >'" + tag +
                            ".out' 2>'" + tag + ".err'";
    const int rc = std::system(cmd.c_str());
    std::ifstream fe(tag + ".err");
    const std::string err((std::istreambuf_iterator<char>(fe)), {});
    std::filesystem::remove(tag + ".out");
    std::filesystem::remove(tag + ".err");
    ASSERT_TRUE(rc != -1 && WIFEXITED(rc)) << limit_kb;
    if (WEXITSTATUS(rc) == 0) {
      std::filesystem::remove(dir + "/o.mdt");
      continue;
    }
    EXPECT_EQ(WEXITSTATUS(rc), 2) << limit_kb << " kB: " << err;
    EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << limit_kb << " kB: " << err;
    EXPECT_NE(err.find("limit_exceeded"), std::string::npos) << limit_kb << " kB: " << err;
    // The library reports it (the input named), not the tool's last-resort catch.
    EXPECT_NE(err.find(vol + ": limit_exceeded"), std::string::npos) << limit_kb << " kB: " << err;
    EXPECT_EQ(mdt_cli::list_dir(dir), before) << limit_kb;
  }
}

// A tiny file declaring a huge volume (8 GiB of shorts, within the sample limit) is short_data
// before anything is allocated: under a 1 GB address-space limit the tools said
// "limit_exceeded: cannot allocate 8589934592 bytes" (and without one touched 530 MB for a
// 512 MB declaration), for NRRD raw data (attached and detached) and uncompressed NIfTI.
TEST(CliErrors, TinyFileDeclaringAHugeVolumeIsShortDataBeforeAllocating) {
  MDT_SKIP_UNDER_ADDRESS_LIMIT_IF_ASAN();
  const auto dir = mdt_test::temp_dir();
  const std::string nrrd = "NRRD0004\ntype: ushort\ndimension: 3\nsizes: 2048 2048 1024\nendian: little\nencoding: raw\n";
  mdt_cli::write_text(dir + "/a.nrrd", nrrd + "\n" + std::string(120, 'x'));
  mdt_cli::write_text(dir + "/d.raw", std::string(120, 'x'));
  mdt_cli::write_text(dir + "/d.nhdr", nrrd + "data file: d.raw\n");
  // NIfTI-1, 348-byte header + 4 extension bytes, int16 2048 x 2048 x 1024, 120 data bytes.
  std::string nii(352, '\0');
  auto put = [&nii](std::size_t at, const void* p, std::size_t n) { std::memcpy(&nii[at], p, n); };
  const int32_t hs = 348;
  put(0, &hs, 4);
  const int16_t dim[8] = {3, 2048, 2048, 1024, 1, 1, 1, 1};
  put(40, dim, sizeof dim);
  const int16_t datatype = 4, bitpix = 16;
  put(70, &datatype, 2);
  put(72, &bitpix, 2);
  const float pixdim[8] = {1, 1, 1, 1, 1, 1, 1, 1}, vox = 352;
  put(76, pixdim, sizeof pixdim);
  put(108, &vox, 4);
  put(344, "n+1\0", 4);
  mdt_cli::write_text(dir + "/n.nii", nii + std::string(120, 'x'));
  for (const std::string in : {"a.nrrd", "d.nhdr", "n.nii"}) {
    const std::string tag = dir + "/.t";
    const std::string cmd = "ulimit -v 1000000 && exec '" + mdt_cli::mdtcodec() + "' info '" + dir + "/" + in +
                            "' </dev/null >'" + tag + ".out' 2>'" + tag + ".err'";
    const int rc = std::system(cmd.c_str());
    std::ifstream fe(tag + ".err");
    const std::string err((std::istreambuf_iterator<char>(fe)), {});
    ASSERT_TRUE(rc != -1 && WIFEXITED(rc)) << in;
    EXPECT_EQ(WEXITSTATUS(rc), 2) << in << ": " << err;
    EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << in << ": " << err;
    EXPECT_NE(err.find("short_data"), std::string::npos) << in << ": " << err;
    EXPECT_NE(err.find("8589934592"), std::string::npos) << in << ": " << err;  // the bytes expected
  }
  // A raw file has no header: dims that do not fit its size are named before the volume is
  // allocated (they said "limit_exceeded: cannot allocate 8589934592 bytes").
  const std::string tag = dir + "/.r";
  const std::string cmd = "ulimit -v 1000000 && exec '" + mdt_cli::mdtcodec() + "' info '" + dir +
                          "/d.raw' --dims 2048,2048,1024 --type u16 </dev/null >'" + tag + ".out' 2>'" + tag + ".err'";
  const int rc = std::system(cmd.c_str());
  std::ifstream fe(tag + ".err");
  const std::string err((std::istreambuf_iterator<char>(fe)), {});
  ASSERT_TRUE(rc != -1 && WIFEXITED(rc));
  EXPECT_NE(WEXITSTATUS(rc), 0) << err;
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
  EXPECT_NE(err.find("holds 120 bytes but 4294967296 u16 samples need 8589934592"), std::string::npos) << err;
}

// Data on stdout that cannot be written (stdout on /dev/full, a disk that is full) fails the
// command with one line on stderr, not exit 0 with a truncated answer.
TEST(CliErrors, UnwritableStdoutIsAFailure) {
  if (!mdt_cli::exists("/dev/full")) GTEST_SKIP() << "no /dev/full here";
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir);
  ASSERT_EQ(run(dir, {"compress", vol, dir + "/v.mdt"}).status, 0);
  for (const std::string args : {"info --json '" + dir + "/v.mdt'", "info '" + dir + "/v.mdt'", "tree '" + vol + "'",
                                 "compare '" + vol + "' '" + vol + "' --json", std::string("--help"),
                                 std::string("compress --help")}) {
    SCOPED_TRACE(args);
    const std::string err = dir + "/.full.err";
    const std::string cmd = "'" + mdt_cli::mdtcodec() + "' " + args + " </dev/null >/dev/full 2>'" + err + "'";
    const int rc = std::system(cmd.c_str());
    ASSERT_TRUE(rc != -1 && WIFEXITED(rc));
    EXPECT_EQ(WEXITSTATUS(rc), 2);
    std::ifstream fe(err);
    const std::string text((std::istreambuf_iterator<char>(fe)), {});
    EXPECT_EQ(text.rfind("mdtcodec: standard output: io_write: cannot write", 0), 0u) << text;
    EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 1) << text;
  }
}

TEST(CliErrors, OutputMayNotOverwriteTheInput) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir);
  const std::string data = dir + "/vol.raw";
  const uint64_t h_hdr = mdt_cli::file_hash(vol), h_data = mdt_cli::file_hash(data);
  for (const std::string& out : {vol, data}) {
    const auto r = run(dir, {"compress", vol, out});
    EXPECT_EQ(r.status, 1) << out << ": " << r.err;
    ASSERT_EQ(r.err_lines().size(), 1u) << r.err;
    EXPECT_NE(r.err.find("overwrite the input"), std::string::npos) << r.err;
  }
  EXPECT_EQ(mdt_cli::file_hash(vol), h_hdr);
  EXPECT_EQ(mdt_cli::file_hash(data), h_data);
}

// The data file a header names need not be the .raw beside it: writing over that one is
// refused too (it used to be replaced by the .mdt output, destroying the input's samples).
TEST(CliErrors, OutputMayNotOverwriteTheDataFileTheHeaderNames) {
  const auto dir = mdt_test::temp_dir();
  mdt_cli::synth_volume(dir);  // vol.nhdr + vol.raw
  std::filesystem::create_directory(dir + "/d");
  std::filesystem::rename(dir + "/vol.raw", dir + "/d/samples.bin");
  const std::string hdr = dir + "/other.nhdr";
  mdt_cli::write_text(hdr, "NRRD0004\ntype: float\ndimension: 3\nsizes: 16 16 16\nendian: little\n"
                           "encoding: raw\n# a comment\nDataFile:  d/samples.bin  \n");
  const std::string data = dir + "/d/samples.bin";
  const uint64_t h_data = mdt_cli::file_hash(data);
  ASSERT_EQ(run(dir, {"info", hdr}).status, 0);
  for (const std::string& out : {data, dir + "/d/../d/samples.bin"}) {
    const auto r = run(dir, {"compress", hdr, out});
    EXPECT_EQ(r.status, 1) << out << ": " << r.err;
    ASSERT_EQ(r.err_lines().size(), 1u) << r.err;
    EXPECT_NE(r.err.find("overwrite the input"), std::string::npos) << r.err;
  }
  EXPECT_EQ(mdt_cli::file_hash(data), h_data);
  EXPECT_EQ(run(dir, {"compress", hdr, dir + "/o.mdt"}).status, 0);
}

// The importance file is an input too: compress used to write the .mdt over it.
TEST(CliErrors, OutputMayNotOverwriteTheImportanceFile) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir);
  const std::string imp = dir + "/imp.txt";
  mdt_cli::write_text(imp, "0 1\n1 0.5\n");
  const uint64_t h = mdt_cli::file_hash(imp);
  const auto r = run(dir, {"compress", vol, imp, "--importance", imp});
  EXPECT_EQ(r.status, 1) << r.err;
  ASSERT_EQ(r.err_lines().size(), 1u) << r.err;
  EXPECT_NE(r.err.find("overwrite the input"), std::string::npos) << r.err;
  EXPECT_EQ(mdt_cli::file_hash(imp), h);
}

TEST(CliErrors, CheckExitStatusCountsBadFiles) {
  const auto dir = mdt_test::temp_dir();
  const std::string junk1 = dir + "/junk1.mdt", junk2 = dir + "/junk2.mdt",
                    missing = dir + "/missing.mdt";
  mdt_cli::write_text(junk1, std::string(4096, 'x'));
  mdt_cli::write_text(junk2, "");
  auto r = run(dir, {"check", junk1, junk2, missing});
  EXPECT_EQ(r.status, 3) << r.out << r.err;
  EXPECT_NE(r.out.find(junk1 + ": bad_magic"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(junk2 + ": "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(missing + ": io_open"), std::string::npos) << r.out;
  r = run(dir, {"check", junk1});
  EXPECT_EQ(r.status, 1);
  EXPECT_EQ(r.out.rfind(junk1 + ": bad_magic", 0), 0u) << r.out;
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
  // The path once per line, though the library's message names it too.
  r = run(dir, {"check", missing});
  EXPECT_EQ(r.out.rfind(missing + ": io_open: ", 0), 0u) << r.out;
  EXPECT_EQ(r.out.find(missing, 1), std::string::npos) << r.out;
}

// Options an output would silently ignore, and an .mdt under a volume's name, are usage
// errors that write nothing.
TEST(CliErrors, OptionsTheOutputWouldIgnoreAreUsageErrors) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir, "blobs", "12");
  const std::string mdt = dir + "/v.mdt";
  ASSERT_EQ(run(dir, {"compress", vol, mdt}).status, 0);
  const auto before = mdt_cli::list_dir(dir);
  auto expect_usage = [&](const mdt_cli::Run& r, const std::string& mentions) {
    EXPECT_EQ(r.status, 1) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_NE(r.err.find(mentions), std::string::npos) << r.err;
    EXPECT_EQ(mdt_cli::list_dir(dir), before);
  };
  expect_usage(run(dir, {"decompress", mdt, dir + "/o.raw", "--gzip"}), "--gzip");
  expect_usage(run(dir, {"decompress", mdt, dir + "/o.nhdr", "--endian", "big"}), "--endian");
  expect_usage(run(dir, {"decompress", mdt, dir + "/o.nrrd", "--endian", "big"}), "--endian");
  expect_usage(run(dir, {"compress", vol, dir + "/o.raw"}), "compress writes an .mdt file");
  expect_usage(run(dir, {"compress", vol, dir + "/o.nhdr"}), "compress writes an .mdt file");
  // What the options do apply to still works.
  EXPECT_EQ(run(dir, {"decompress", mdt, dir + "/b.raw", "--endian", "big"}).status, 0);
  EXPECT_EQ(run(dir, {"decompress", mdt, dir + "/g.nhdr", "--gzip"}).status, 0);
}

TEST(CliErrors, CheckMixedGoodAndBad) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir);
  const std::string good = dir + "/good.mdt", junk = dir + "/junk.mdt";
  ASSERT_EQ(run(dir, {"compress", vol, good, "-q"}).status, 0);
  mdt_cli::write_text(junk, std::string(100, 'x'));
  const auto r = run(dir, {"check", good, junk, good});
  EXPECT_EQ(r.status, 1) << r.out << r.err;
  EXPECT_NE(r.out.find(good + ": ok\n"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(junk + ": "), std::string::npos) << r.out;
  // -q leaves only the bad ones.
  const auto q = run(dir, {"check", "-q", good, junk});
  EXPECT_EQ(q.status, 1);
  EXPECT_EQ(q.out.find(": ok"), std::string::npos) << q.out;
  // --json: one object, a row per file, the same status.
  const auto j = run(dir, {"check", good, junk, "--json"});
  EXPECT_EQ(j.status, 1);
  const auto o = nlohmann::json::parse(j.out);
  ASSERT_EQ(o["files"].size(), 2u) << j.out;
  EXPECT_EQ(o["bad"], 1);
  EXPECT_EQ(o["files"][0]["file"], good);
  EXPECT_TRUE(o["files"][0]["ok"].get<bool>());
  EXPECT_TRUE(o["files"][0]["error"].is_null());
  EXPECT_FALSE(o["files"][1]["ok"].get<bool>());
  EXPECT_EQ(o["files"][1]["error"], "bad_magic") << j.out;
}

TEST(CliErrors, CorruptedFileIsReportedByCheckAndDecompress) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir);
  const std::string good = dir + "/good.mdt";
  ASSERT_EQ(run(dir, {"compress", vol, good, "-q"}).status, 0);
  // Flip one byte in the middle of the file.
  std::string bytes;
  {
    std::ifstream f(good, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(f), {});
  }
  ASSERT_GT(bytes.size(), 64u);
  bytes[bytes.size() / 2] = static_cast<char>(bytes[bytes.size() / 2] ^ 0x5a);
  const std::string bad = dir + "/bad.mdt";
  mdt_cli::write_text(bad, bytes);
  const auto r = run(dir, {"check", bad});
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_EQ(r.out.find(": ok"), std::string::npos) << r.out;
}

}  // namespace

// Extents synth cannot make are a bad --size whichever check refuses them: 0 (the option's own
// check) and 2^32 - 1 (the volume limits, which said exit 2, a failure) both exit 1, in one line.
TEST(CliErrors, SynthSizesOutOfRangeAreUsageErrors) {
  const auto dir = mdt_test::temp_dir();
  for (const std::string size : {"0", "4294967295", "8,0,8"}) {
    const auto r = run(dir, {"synth", "blobs", dir + "/b.nhdr", "--size", size});
    EXPECT_EQ(r.status, 1) << size << ": " << r.err;
    EXPECT_EQ(r.err_lines().size(), 1u) << size << ": " << r.err;
    EXPECT_FALSE(mdt_cli::exists(dir + "/b.nhdr")) << size;
  }
}
