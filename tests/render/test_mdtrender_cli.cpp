// mdtrender's command-line contract: exit codes, one-line errors on stderr, data on stdout.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <sys/wait.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "mdt/codec.hpp"
#include "mdt/synth.hpp"
#include "mdtrender/image.hpp"
#include "test_support.hpp"

namespace {

struct Run {
  int code = -1;
  std::string out, err;
};

std::string tool() { return mdt_test::bin_dir() + "/mdtrender"; }

Run run(const std::string& args) {
  const std::string err_path = mdt_test::temp_dir() + "/stderr.txt";
  const std::string cmd = "env -u DISPLAY " + tool() + " " + args + " 2>" + err_path;
  Run r;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return r;
  char buf[4096];
  std::size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) r.out.append(buf, n);
  const int st = pclose(p);
  r.code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  std::ifstream e(err_path);
  r.err.assign(std::istreambuf_iterator<char>(e), {});
  return r;
}

int lines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

class MdtrenderCli : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!std::filesystem::exists(tool())) GTEST_SKIP() << "build the mdtrender target first: " << tool();
    dir_ = mdt_test::temp_dir();
  }
  std::string file(mdt::SynthKind kind, std::vector<uint64_t> dims, const std::string& name) {
    mdt::SynthOptions o;
    o.dims = std::move(dims);
    auto v = mdt::synthesize(kind, o);
    EXPECT_TRUE(v.is_ok());
    const std::string p = dir_ + "/" + name;
    EXPECT_TRUE(mdt::encode_to_file(v.value(), mdt::EncodeOptions::lossless(), p).is_ok());
    return p;
  }
  std::string dir_;
};

}  // namespace

TEST_F(MdtrenderCli, HelpAndUsage) {
  auto r = run("--help");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("--view"), std::string::npos);
  EXPECT_EQ(run("").code, 1);
  EXPECT_EQ(run("diff --help").code, 0);
  EXPECT_EQ(run("sweep --help").code, 0);
  // --version as mdtcodec's: stdout, status 0 (it said "input is required", status 1).
  r = run("--version");
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.out.rfind("mdtrender ", 0), 0u) << r.out;
  EXPECT_EQ(run("x.mdt -o y.png --bogus").code, 1);
  // "-" is no stream here, as in mdtcodec (it tried to open a file named "-").
  r = run("- -o y.png");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("standard input and output are not supported"), std::string::npos) << r.err;
  // An option mdtrender does not have is named as one (CLI11 said "arguments were not
  // expected: 1 --bogus"), in each of the three forms.
  for (const char* args : {"x.mdt -o y.png --bogus 1", "diff a.png b.png --bogus=1", "sweep x.mdt --bogus"}) {
    SCOPED_TRACE(args);
    r = run(args);
    EXPECT_EQ(r.code, 1);
    EXPECT_EQ(lines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find("unknown option --bogus"), std::string::npos) << r.err;
  }
  // An empty image is written with a note saying why: a transfer function that makes every
  // box transparent, or an image too small to cover a pixel centre (both were silent).
  {
    const std::string tf = dir_ + "/clear.tf";
    std::ofstream(tf) << "0 1 1 1 0\n1 1 1 1 0\n";
    const std::string in8 = file(mdt::SynthKind::blobs, {8, 8, 8}, "e.mdt");
    r = run(in8 + " -o " + dir_ + "/clear.png --tf " + tf);
    EXPECT_EQ(r.code, 0) << r.err;
    EXPECT_NE(r.err.find("note: the image is empty: the transfer function makes all"), std::string::npos) << r.err;
    EXPECT_TRUE(std::filesystem::exists(dir_ + "/clear.png"));
    r = run(in8 + " -o " + dir_ + "/thin.png --size 1x1000");
    EXPECT_EQ(r.code, 0) << r.err;
    EXPECT_NE(r.err.find("note: the image is empty: no drawn box covers a pixel centre at 1x1000"), std::string::npos)
        << r.err;
    EXPECT_TRUE(run(in8 + " -o " + dir_ + "/thin.png --size 1x1000 -q").err.empty());
  }
  // A bare extension as an output name is a name left out (it would be a hidden file).
  const std::string in = file(mdt::SynthKind::blobs, {8, 8, 8}, "b.mdt");
  for (const std::string args : {" -o " + dir_ + "/.png", " -o " + dir_ + "/o.png --exr " + dir_ + "/.exr"}) {
    r = run(in + args);
    EXPECT_EQ(r.code, 1) << args;
    EXPECT_NE(r.err.find("only an extension"), std::string::npos) << r.err;
  }
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/.png"));
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/o.png"));
}

TEST_F(MdtrenderCli, RendersWithJsonSummary) {
  const auto in = file(mdt::SynthKind::blobs, {20, 20, 20}, "b.mdt");
  const auto png = dir_ + "/b.png", exr = dir_ + "/b.exr";
  auto r = run(in + " -o " + png + " --exr " + exr + " --size 64x48 --view 10,30 --json");
  ASSERT_EQ(r.code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out);
  for (const char* k : {"render_ms", "nodes_drawn", "bytes_read", "file_bytes", "fragments"}) EXPECT_TRUE(j.contains(k)) << k;
  EXPECT_GT(j["nodes_drawn"].get<int>(), 0);
  EXPECT_GT(j["fragments"].get<uint64_t>(), 0u);
  // The whole view of a lossless file needs every byte of it, the open's header, tables and
  // page index included, as mdtcodec decompress counts (they were left out).
  EXPECT_EQ(j["bytes_read"].get<uint64_t>(), j["file_bytes"].get<uint64_t>()) << r.out;
  auto img = mdtrender::read_png_rgb(png);
  ASSERT_TRUE(img.is_ok());
  EXPECT_EQ(img->width, 64);
  EXPECT_EQ(img->height, 48);
  EXPECT_TRUE(std::filesystem::exists(exr));
  r = run(in + " -o " + dir_ + "/budget.png --size 32 --time-budget 5 --json");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_GE(nlohmann::json::parse(r.out)["max_depth_used"].get<int>(), 0);
  // The calibration separates a frame's fixed part from its per-node cost, and the depth drawn
  // is predicted to fit (or is the root's); with --frames the first frame is cold whatever the
  // calibration decoded (it reported no pages).
  r = run(in + " -o " + dir_ + "/budget.png --size 32 --time-budget 5 --frames 3 --json");
  ASSERT_EQ(r.code, 0) << r.err;
  const auto jb = nlohmann::json::parse(r.out);
  EXPECT_GE(jb["fixed_ms"].get<double>(), 0.0);
  EXPECT_GT(jb["cost_per_node_ms"].get<double>(), 0.0);
  EXPECT_TRUE(jb["predicted_ms"].get<double>() <= 5.0 || jb["max_depth_used"].get<int>() == 0) << r.out;
  EXPECT_GT(jb["pages_decoded"].get<uint64_t>(), 0u) << r.out;
  EXPECT_GT(jb["bytes_read"].get<uint64_t>(), 0u) << r.out;
  // --cache-mb holds the pages kept between --frames to its budget: warm frames decode again
  // what it dropped, and draw the same image as an unbounded cache; without --frames it is
  // said to do nothing; a negative amount is a usage error.
  {
    const auto paged = dir_ + "/paged.mdt";
    mdt::SynthOptions so;
    so.dims = {20, 20, 20};
    mdt::EncodeOptions eo = mdt::EncodeOptions::lossless();
    eo.page_height = 3;  // 27 pages of 8^3
    eo.record_height = 2;
    ASSERT_TRUE(mdt::encode_to_file(mdt::synthesize(mdt::SynthKind::blobs, so).value(), eo, paged).is_ok());
    r = run(paged + " -o " + dir_ + "/all.png --size 32 --frames 2 --json");
    ASSERT_EQ(r.code, 0) << r.err;
    const auto ja = nlohmann::json::parse(r.out);
    EXPECT_EQ(ja["warm_pages_decoded"].get<uint64_t>(), 0u) << r.out;
    const uint64_t all = ja["cached_bytes"].get<uint64_t>();
    ASSERT_GT(all, 0u);
    const double mb = static_cast<double>(all) / 3 / 1048576.0;
    r = run(paged + " -o " + dir_ + "/third.png --size 32 --frames 2 --json --cache-mb " + std::to_string(mb));
    ASSERT_EQ(r.code, 0) << r.err;
    const auto jt = nlohmann::json::parse(r.out);
    EXPECT_GT(jt["warm_pages_decoded"].get<uint64_t>(), 0u) << r.out;
    EXPECT_LE(jt["cached_bytes"].get<uint64_t>(), static_cast<uint64_t>(mb * 1048576.0) + 1) << r.out;
    auto ia = mdtrender::read_png_rgb(dir_ + "/all.png"), it = mdtrender::read_png_rgb(dir_ + "/third.png");
    ASSERT_TRUE(ia.is_ok() && it.is_ok());
    EXPECT_TRUE(ia->data == it->data) << "a bounded cache changed the image";
    r = run(paged + " -o " + dir_ + "/one.png --size 32 --cache-mb 1");
    EXPECT_EQ(r.code, 0) << r.err;
    EXPECT_NE(r.err.find("--cache-mb"), std::string::npos) << r.err;
    EXPECT_EQ(run(paged + " -o " + dir_ + "/neg.png --cache-mb -1").code, 1);
  }
  // --zoom and --focus reach the JSON; a close-up of one corner decodes fewer bytes.
  r = run(in + " -o " + dir_ + "/z.png --size 64 --zoom 4 --focus 2,,3 --json");
  ASSERT_EQ(r.code, 0) << r.err;
  const auto jz = nlohmann::json::parse(r.out);
  EXPECT_EQ(jz["zoom"].get<double>(), 4.0);
  EXPECT_EQ(jz["focus"][0].get<double>(), 2.0);
  EXPECT_TRUE(jz["focus"][1].is_null());
  EXPECT_EQ(jz["focus"][2].get<double>(), 3.0);
  EXPECT_EQ(jz["fit"].get<std::string>(), "volume");
  r = run(in + " -o " + dir_ + "/zr.png --size 64 --region 0:10,0:10,0:10 --fit region --json");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(nlohmann::json::parse(r.out)["fit"].get<std::string>(), "region");
  EXPECT_LT(jz["nodes_visited"].get<uint64_t>(), j["nodes_visited"].get<uint64_t>());
  // The key=value line without --json; same pixels twice (deterministic).
  r = run(in + " -o " + dir_ + "/c.png --size 64x48 --view 10,30");
  ASSERT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("nodes_drawn="), std::string::npos);
  r = run("diff " + png + " " + dir_ + "/c.png");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("level=0"), std::string::npos) << r.out;
}

TEST_F(MdtrenderCli, BadInputIsOneLineAndNonZero) {
  const auto in = file(mdt::SynthKind::blobs, {12, 12, 12}, "b.mdt");
  const auto out = dir_ + "/o.png";
  struct Case { std::string args; int code; std::string needle; };
  const Case cases[] = {
      {in + " -o " + out + " --view 0,95", 1, "elevation"},
      {in + " -o " + out + " --view 30", 1, "--view"},
      {in + " -o " + out + " --size 0", 1, "--size"},
      {in + " -o " + out + " --size 20000", 1, "--size"},
      // 2^27 pixels and more: OSMesa's float target passes 2 GiB and it crashed (12000 x 12000).
      {in + " -o " + dir_ + "/o.jpg", 1, "must end in .png"},
      {in + " -o " + out + " --exr " + dir_ + "/o.tif", 1, "must end in .exr"},
      {in + " -o " + out + " --size 12000", 1, "134217728"},
      {in + " -o " + out + " --size 11585", 1, "134217728"},
      {in + " -o " + out + " --size 16384x8193", 1, "134217728"},
      {in + " -o " + out + " --slice q=3", 1, "--slice"},
      {in + " -o " + out + " --slice z=99", 1, "--slice"},
      // Failures name the file they are about, as mdtcodec's do (they named none).
      {in + " -o " + out + " --tf /nonexistent.tf", 2, "mdtrender: /nonexistent.tf: io_open"},
      {dir_ + "/missing.mdt -o " + out, 2, "mdtrender: " + dir_ + "/missing.mdt: io_open"},
      {"diff " + dir_ + "/missing.png " + dir_ + "/missing.png", 2, "PNG"},
      {in + " -o /nonexistent/o.png", 2, "mdtrender: /nonexistent/o.png: io_write: no such directory /nonexistent"},
      // Option errors CLI11 finds are one line too (they were two, with a range up to
      // 1.8e308 spelled out), and NaN is no number: it used to pass as --coverage and
      // --time-budget, and to fail --error with status 2.
      {in + " -o " + out + " --bogus", 1, "--bogus"},
      {in + " -o " + out + " --error=-1", 1, "--error"},
      {in + " -o " + out + " --error inf", 1, "--error"},
      {in + " -o " + out + " --error nan", 1, "--error"},
      {in + " -o " + out + " --coverage nan", 1, "--coverage"},
      {in + " -o " + out + " --time-budget nan", 1, "--time-budget"},
      {"sweep " + in + " --max-error nan", 1, "--max-error"},
      // The view's zoom and focus: range, number syntax, a focus inside the imaged domain.
      {in + " -o " + out + " --zoom 0", 1, "--zoom"},
      {in + " -o " + out + " --zoom 5000", 1, "--zoom"},
      {in + " -o " + out + " --zoom nan", 1, "--zoom"},
      {in + " -o " + out + " --focus 1,2,3,4", 1, "--focus"},
      {in + " -o " + out + " --focus 1,x", 1, "--focus"},
      {in + " -o " + out + " --focus ,inf", 1, "--focus"},
      {in + " -o " + out + " --zoom 2 --focus 6,6,13", 1, "focus z = 13 lies outside"},
      {"sweep " + in + " --focus=-1", 1, "focus x = -1 lies outside"},
      {in + " -o " + out + " --fit bogus", 1, "--fit"},
      {in + " -o " + out + " --region 2:8,2:8,2:8 --fit region --focus 9", 1, "focus x = 9 lies outside"},
  };
  for (const Case& c : cases) {
    const auto r = run(c.args);
    EXPECT_EQ(r.code, c.code) << c.args << "\n" << r.err;
    EXPECT_EQ(lines(r.err), 1) << c.args << "\n" << r.err;
    EXPECT_NE(r.err.find(c.needle), std::string::npos) << c.args << "\n" << r.err;
    EXPECT_TRUE(r.out.empty()) << c.args;
  }
  // A corrupt file: flip bytes in the middle.
  std::fstream f(in, std::ios::in | std::ios::out | std::ios::binary);
  f.seekp(static_cast<std::streamoff>(std::filesystem::file_size(in) / 2));
  f.write("\xff\x00\xff\x00\xff\x00\xff\x00", 8);
  f.close();
  const auto r = run(in + " -o " + out);
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_EQ(lines(r.err), 1) << r.err;
  // Spacings beyond what the float32 renderer draws are the file's failure (status 2, named,
  // `unsupported`), not a usage error.
  {
    mdt::SynthOptions o;
    o.dims = {8, 8, 8};
    auto v = mdt::synthesize(mdt::SynthKind::blobs, o).value();
    ASSERT_TRUE(v.set_spacing({9e-32, 1, 1}).is_ok());
    const std::string tiny = dir_ + "/tiny.mdt";
    ASSERT_TRUE(mdt::encode_to_file(v, mdt::EncodeOptions::lossless(), tiny).is_ok());
    const auto s = run(tiny + " -o " + out);
    EXPECT_EQ(s.code, 2) << s.err;
    EXPECT_EQ(lines(s.err), 1) << s.err;
    EXPECT_NE(s.err.find("mdtrender: " + tiny + ": unsupported: axis 0 spans"), std::string::npos) << s.err;
  }
  // A TF parse error names the line.
  std::ofstream(dir_ + "/bad.tf") << "0 0 0 0 0\n1 1 1\n";
  const auto in2 = file(mdt::SynthKind::blobs, {12, 12, 12}, "c.mdt");
  const auto t = run(in2 + " -o " + out + " --tf " + dir_ + "/bad.tf");
  EXPECT_EQ(t.code, 2);
  EXPECT_NE(t.err.find("line 2"), std::string::npos) << t.err;
}

// The PNG and the EXR are one output: when the EXR cannot be written (its path is a
// directory) no PNG is left behind (it used to be written first and kept, status 2), and
// one path for both is a usage error (the EXR used to replace the PNG silently).
TEST_F(MdtrenderCli, FailedExrLeavesNoPng) {
  const auto in = file(mdt::SynthKind::blobs, {8, 8, 8}, "b.mdt");
  const auto png = dir_ + "/o.png", exr_dir = dir_ + "/o.exr";
  std::filesystem::create_directory(exr_dir);
  auto r = run(in + " -o " + png + " --exr " + exr_dir + " --size 8");
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_EQ(lines(r.err), 1) << r.err;
  EXPECT_NE(r.err.find("io_write"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(png));
  r = run(in + " -o " + png + " --exr " + dir_ + "/missing/o.exr --size 8");
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_FALSE(std::filesystem::exists(png));
  r = run(in + " -o " + png + " --exr " + dir_ + "/../" + std::filesystem::path(dir_).filename().string() +
          "/o.png --size 8");
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_EQ(lines(r.err), 1) << r.err;
  EXPECT_NE(r.err.find("--exr"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(png));
  r = run(in + " -o " + png + " --exr " + dir_ + "/o2.exr --size 8");
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(std::filesystem::exists(png));
  EXPECT_TRUE(std::filesystem::exists(dir_ + "/o2.exr"));
}

// As for mdtcodec, an output that would overwrite the input is refused (the PNG or EXR used
// to replace the .mdt file, status 0). A hard link to the input is the same file.
TEST_F(MdtrenderCli, OutputMayNotOverwriteTheInput) {
  const auto in = file(mdt::SynthKind::blobs, {8, 8, 8}, "b.mdt");
  std::filesystem::create_hard_link(in, dir_ + "/link.png");
  std::ofstream(dir_ + "/t.tf") << "0 0 0 0 0\n1 1 1 1 1\n";
  const auto size = std::filesystem::file_size(in);
  for (const std::string& args : {in + " -o " + in, in + " -o " + dir_ + "/o.png --exr " + in,
                                  in + " -o " + dir_ + "/link.png", in + " -o " + dir_ + "/./b.mdt",
                                  in + " -o " + dir_ + "/t.tf --tf " + dir_ + "/t.tf"}) {
    const auto r = run(args + " --size 8");
    EXPECT_EQ(r.code, 1) << args << "\n" << r.err;
    EXPECT_EQ(lines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find("input"), std::string::npos) << r.err;
  }
  EXPECT_EQ(std::filesystem::file_size(in), size);
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/o.png"));
  EXPECT_EQ(run("--size 8 " + in + " -o " + dir_ + "/o.png").code, 0);
}

// An allocation the system refuses (here an 11584^2 float image, 2 GiB, under a 3 GB
// address-space limit) is a one-line failure with status 2, not an uncaught std::bad_alloc
// (abort, 134). (16384^2 is now refused as a usage error: OSMesa cannot draw 2 GiB frames.)
TEST_F(MdtrenderCli, OutOfMemoryIsOneLineFailure) {
  MDT_SKIP_UNDER_ADDRESS_LIMIT_IF_ASAN();
  const auto in = file(mdt::SynthKind::blobs, {4, 4, 4}, "b.mdt");
  const std::string err_path = dir_ + "/oom.txt";
  const std::string cmd = "ulimit -v 3000000 && env -u DISPLAY " + tool() + " " + in + " -o " + dir_ +
                          "/big.png --size 11584 2>" + err_path + " >/dev/null";
  const int st = std::system(("sh -c '" + cmd + "'").c_str());
  ASSERT_TRUE(WIFEXITED(st)) << st;
  std::ifstream e(err_path);
  const std::string err((std::istreambuf_iterator<char>(e)), {});
  EXPECT_EQ(WEXITSTATUS(st), 2) << err;
  EXPECT_EQ(lines(err), 1) << err;
  // "mdtrender: <file>: <error>: <message>", as mdtcodec's (the file name was missing).
  EXPECT_EQ(err.rfind("mdtrender: " + in + ": limit_exceeded: ", 0), 0u) << err;
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/big.png"));
}

// Under an address-space limit below about 1 GB, llvmpipe's rasterizer threads used to crash
// inside Mesa (SIGSEGV, status 139, at 500 MB on 2 cores). At every limit the render now either
// succeeds with the same image as without a limit, or fails with one line and status 2.
TEST_F(MdtrenderCli, AddressSpaceLimitNeverCrashesTheRasterizer) {
  MDT_SKIP_UNDER_ADDRESS_LIMIT_IF_ASAN();
  const auto in = file(mdt::SynthKind::blobs, {64, 64, 64}, "l.mdt");  // 260k boxes to draw
  ASSERT_EQ(run(in + " -o " + dir_ + "/ref.png --size 128 -q").code, 0);
  auto bytes = [](const std::string& path) {
    std::ifstream f(path, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(f)), {});
  };
  const std::string ref = bytes(dir_ + "/ref.png");
  ASSERT_FALSE(ref.empty());
  int rendered = 0;
  for (int limit_kb : {300000, 400000, 450000, 500000, 550000, 600000, 800000}) {
    const std::string err_path = dir_ + "/lim.txt", png = dir_ + "/lim.png";
    std::filesystem::remove(png);
    const std::string cmd = "ulimit -v " + std::to_string(limit_kb) + " && exec env -u DISPLAY -u LP_NUM_THREADS " +
                            tool() + " " + in + " -o " + png + " --size 128 -q 2>" + err_path + " >/dev/null";
    const int st = std::system(("sh -c '" + cmd + "'").c_str());
    std::ifstream e(err_path);
    const std::string err((std::istreambuf_iterator<char>(e)), {});
    ASSERT_TRUE(WIFEXITED(st)) << limit_kb << " kB: " << st;
    const int code = WEXITSTATUS(st);
    if (code == 0) {
      EXPECT_TRUE(bytes(png) == ref) << limit_kb << " kB: the image differs from the unlimited render";
      ++rendered;
    } else {
      EXPECT_EQ(code, 2) << limit_kb << " kB: " << err;
      EXPECT_EQ(lines(err), 1) << limit_kb << " kB: " << err;
    }
  }
  EXPECT_GT(rendered, 0) << "no limit left room for a 128x128 render";
}

TEST_F(MdtrenderCli, SweepJson) {
  const auto in = file(mdt::SynthKind::blobs, {24, 24, 24}, "s.mdt");
  auto r = run("sweep " + in + " --size 48 --frames 1 --steps 2 --json");
  ASSERT_EQ(r.code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["levels"].size(), 5u);
  for (int l = 0; l <= 4; ++l) {
    const auto& e = j["levels"][static_cast<std::size_t>(l)];
    EXPECT_EQ(e["level"].get<int>(), l);
    for (const char* k : {"error", "render_ms", "speedup", "rme2", "mae", "nodes_drawn", "bytes_read", "fragments"}) {
      EXPECT_TRUE(e.contains(k)) << k;
    }
  }
  // Coarser levels never draw more boxes than the standard image does; level 0 reads the
  // whole file, the open's bytes included.
  EXPECT_LE(j["levels"][4]["nodes_drawn"].get<uint64_t>(), j["levels"][0]["nodes_drawn"].get<uint64_t>());
  EXPECT_EQ(j["levels"][0]["bytes_read"].get<uint64_t>(), j["file_bytes"].get<uint64_t>()) << r.out;
}

// A constant volume renders to nothing, which is right, and says why (it was silent); a 4-D
// region whose time range leaves out 0 draws its own first step (it drew t = 0: black).
TEST_F(MdtrenderCli, ConstantVolumeAndRegionTimeStepAreNoted) {
  mdt::SynthOptions o;
  o.dims = {8, 8, 8};
  o.value = 5;
  auto v = mdt::synthesize(mdt::SynthKind::constant, o);
  ASSERT_TRUE(v.is_ok());
  const std::string in = dir_ + "/c.mdt";
  ASSERT_TRUE(mdt::encode_to_file(v.value(), mdt::EncodeOptions::lossless(), in).is_ok());
  auto r = run(in + " -o " + dir_ + "/c.png --size 16");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.err, "mdtrender: note: every sample is 5 (a constant volume): the image shows no structure\n");
  EXPECT_TRUE(run(in + " -o " + dir_ + "/c.png --size 16 -q").err.empty());
  const auto t = file(mdt::SynthKind::blobs4d, {12, 12, 12, 8}, "t.mdt");
  r = run(t + " -o " + dir_ + "/t.png --size 32 --region 0:12,0:12,0:12,5:7 --json");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.err, "mdtrender: note: axis 3 drawn at index 5 of 8; --slice t=K draws another\n");
  EXPECT_EQ(r.out.find("\"nodes_drawn\": 0,"), std::string::npos) << r.out;
}

// Options that cannot act are said: --importance on a file pruned without importance (every
// node stores 255) is a note, --fit region without a region a usage error (both were silent).
TEST_F(MdtrenderCli, OptionsThatCannotActAreSaid) {
  const auto in = file(mdt::SynthKind::blobs, {12, 12, 12}, "b.mdt");
  auto r = run(in + " -o " + dir_ + "/b.png --size 16 --importance");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.err, "mdtrender: note: the file stores no importance (it was compressed without --importance): "
                   "--importance changes nothing\n");
  EXPECT_TRUE(run(in + " -o " + dir_ + "/b.png --size 16 --importance -q").err.empty());
  // The text summary (stdout) has the frame's fragments and page decodes, as --json does.
  r = run(in + " -o " + dir_ + "/b.png --size 16");
  EXPECT_NE(r.out.find(" fragments="), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(" pages_decoded="), std::string::npos) << r.out;
  r = run(in + " -o " + dir_ + "/f.png --size 16 --fit region");
  EXPECT_EQ(r.code, 1);
  EXPECT_EQ(r.err, "mdtrender: --fit region: give the region with --region\n");
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/f.png"));
  EXPECT_EQ(run(in + " -o " + dir_ + "/f.png --size 16 --fit region --region 0:6 -q").code, 0);
}

// A list-first 4-D file (a Slicer sequence: kinds list space space space) images its three
// spatial axes and fixes the list axis, and names it by number: it imaged the list axis, x and
// y with z fixed, and said "--slice t=K", which cut z. Its first list entry draws as the 3-D
// volume of those samples does.
TEST_F(MdtrenderCli, ListFirstFileImagesItsSpatialAxes) {
  mdt::SynthOptions o;
  o.dims = {3, 12, 10, 8};
  o.type = mdt::SampleType::f32;
  auto v4 = mdt::synthesize(mdt::SynthKind::noise, o);
  ASSERT_TRUE(v4.is_ok());
  std::vector<mdt::AxisInfo> axes(4);
  axes[0].kind = "list";
  for (int j = 1; j < 4; ++j) axes[static_cast<std::size_t>(j)].kind = "space";
  v4->set_axes(axes);
  const std::vector<uint64_t> dims3{12, 10, 8};
  auto v3 = mdt::Volume::create(mdt::SampleType::f32, dims3);
  ASSERT_TRUE(v3.is_ok());
  mdt::Volume& first = v3.value();
  const mdt::Volume& series = v4.value();
  float* out = first.as<float>();
  const float* in = series.as<float>();
  for (std::size_t i = 0; i < 12 * 10 * 8; ++i) out[i] = in[3 * i];
  const std::string f4 = dir_ + "/seq.mdt", f3 = dir_ + "/first.mdt";
  ASSERT_TRUE(mdt::encode_to_file(v4.value(), mdt::EncodeOptions::lossless(), f4).is_ok());
  ASSERT_TRUE(mdt::encode_to_file(v3.value(), mdt::EncodeOptions::lossless(), f3).is_ok());
  // One transfer function for both (the default spans each file's own range).
  const std::string tf = dir_ + "/ramp.tf";
  std::ofstream(tf) << "0 0 0 1 0\n1 1 0.5 0 8\n";
  auto r = run(f4 + " -o " + dir_ + "/a.png --size 40 --tf " + tf + " --json");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.err, "mdtrender: note: axis 0 drawn at index 0 of 3; --slice 0=K draws another\n");
  EXPECT_NE(r.out.find("\"fixed\": [\n    [\n      0,\n      0\n    ]\n  ]"), std::string::npos) << r.out;
  ASSERT_EQ(run(f3 + " -o " + dir_ + "/b.png --size 40 --tf " + tf + " -q").code, 0);
  std::ifstream a(dir_ + "/a.png", std::ios::binary), b(dir_ + "/b.png", std::ios::binary);
  const std::string ia((std::istreambuf_iterator<char>(a)), {}), ib((std::istreambuf_iterator<char>(b)), {});
  EXPECT_FALSE(ia.empty());
  EXPECT_EQ(ia, ib);
  r = run(f4 + " -o " + dir_ + "/c.png --size 40 --slice t=1");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("no time axis"), std::string::npos) << r.err;
  EXPECT_EQ(run(f4 + " -o " + dir_ + "/c.png --size 40 --slice 0=1 -q").code, 0);
}

TEST_F(MdtrenderCli, SliceOf4dFile) {
  const auto in = file(mdt::SynthKind::blobs4d, {12, 12, 12, 4}, "t.mdt");
  auto r = run(in + " -o " + dir_ + "/t.png --size 48 --slice t=2 --json");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(r.err.empty()) << r.err;
  EXPECT_NE(r.out.find("\"fixed\": [\n    [\n      3,\n      2\n    ]\n  ]"), std::string::npos) << r.out;
  // Without --slice the first time step is drawn, with a note saying so (it was silent).
  r = run(in + " -o " + dir_ + "/t0.png --size 48 --json");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.err, "mdtrender: note: axis 3 drawn at index 0 of 4; --slice t=K draws another\n");
  EXPECT_NE(r.out.find("\"fixed\": [\n    [\n      3,\n      0\n    ]\n  ]"), std::string::npos) << r.out;
  EXPECT_TRUE(run(in + " -o " + dir_ + "/t0.png --size 48 -q").err.empty());
  r = run(in + " -o " + dir_ + "/t.png --size 48 --slice t=4");
  EXPECT_EQ(r.code, 1);
  // --slice before the input takes one value: the input stays the input.
  r = run("--slice t=2 " + in + " -o " + dir_ + "/u.png --size 48 --json");
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(std::filesystem::exists(dir_ + "/u.png"));
  // And -T: the same image on two threads.
  r = run(in + " -o " + dir_ + "/v.png --size 48 --slice t=2 --error 0.05 -T 2");
  ASSERT_EQ(r.code, 0) << r.err;
  r = run(in + " -o " + dir_ + "/w.png --size 48 --slice t=2 --error 0.05 -T 1");
  ASSERT_EQ(r.code, 0) << r.err;
  std::ifstream a(dir_ + "/v.png", std::ios::binary), b(dir_ + "/w.png", std::ios::binary);
  const std::string va((std::istreambuf_iterator<char>(a)), {}), vb((std::istreambuf_iterator<char>(b)), {});
  EXPECT_FALSE(va.empty());
  EXPECT_EQ(va, vb);
}
