#include "cli_run.hpp"

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "test_support.hpp"

namespace mdt_cli {
namespace {
std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}
}  // namespace

std::string read_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::ostringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

std::vector<std::string> Run::err_lines() const {
  std::vector<std::string> lines;
  std::istringstream ss(err);
  for (std::string l; std::getline(ss, l);) lines.push_back(l);
  while (!lines.empty() && lines.back().empty()) lines.pop_back();
  return lines;
}

std::string mdtcodec() { return mdt_test::bin_dir() + "/mdtcodec"; }

Run run(const std::string& scratch_dir, const std::vector<std::string>& args) {
  static int counter = 0;
  const std::string tag = scratch_dir + "/.run" + std::to_string(counter++);
  std::string cmd = quote(mdtcodec());
  for (const auto& a : args) cmd += ' ' + quote(a);
  cmd += " </dev/null >" + quote(tag + ".out") + " 2>" + quote(tag + ".err");
  const int rc = std::system(cmd.c_str());
  Run r;
  r.status = (rc != -1 && WIFEXITED(rc)) ? WEXITSTATUS(rc) : -1;
  r.out = read_file(tag + ".out");
  r.err = read_file(tag + ".err");
  std::filesystem::remove(tag + ".out");
  std::filesystem::remove(tag + ".err");
  return r;
}

uint64_t file_hash(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return 0;
  uint64_t h = 0xcbf29ce484222325ull;
  char buf[1 << 14];
  while (f.read(buf, sizeof buf) || f.gcount() > 0) {
    for (std::streamsize i = 0; i < f.gcount(); ++i) {
      h ^= static_cast<unsigned char>(buf[i]);
      h *= 1099511628211ull;
    }
  }
  return h;
}

bool exists(const std::string& path) { return std::filesystem::exists(path); }

std::vector<std::string> list_dir(const std::string& dir) {
  std::vector<std::string> names;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

void write_text(const std::string& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary);
  f << text;
}

std::string synth_volume(const std::string& dir, const std::string& kind, const std::string& size,
                         const std::string& name) {
  const std::string path = dir + "/" + name;
  const Run r = run(dir, {"synth", kind, path, "--size", size, "-q"});
  EXPECT_EQ(r.status, 0) << r.err;
  return path;
}

}  // namespace mdt_cli
