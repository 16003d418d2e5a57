// Running build/bin/mdtcodec from the CLI tests: exit status, stdout and stderr captured.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace mdt_cli {

struct Run {
  int status = -1;  // exit status; -1 if the process did not exit normally
  std::string out, err;
  // Lines of stderr without the empty tail.
  std::vector<std::string> err_lines() const;
};

// Path of the mdtcodec binary under test.
std::string mdtcodec();
// Runs mdtcodec with `args` (each passed as one argument), stdin from /dev/null; the
// captured streams go through files in `scratch_dir`.
Run run(const std::string& scratch_dir, const std::vector<std::string>& args);

// FNV-1a over a whole file's bytes (0 when it cannot be read), and existence.
uint64_t file_hash(const std::string& path);
bool exists(const std::string& path);
std::string read_file(const std::string& path);  // a whole file's bytes ("" when unreadable)
std::vector<std::string> list_dir(const std::string& dir);
void write_text(const std::string& path, const std::string& text);

// A small volume made with `mdtcodec synth` in dir: returns the .nhdr path (fails the
// current test on error).
std::string synth_volume(const std::string& dir, const std::string& kind = "marschner-lobb",
                         const std::string& size = "16", const std::string& name = "vol.nhdr");

}  // namespace mdt_cli
