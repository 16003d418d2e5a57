// mdtcodec check FILE...: full verification by mdt::check_file (the same routine the fuzzers
// use). One line per file on stdout; the exit status is the number of bad files (capped at
// 125 so that it never wraps to 0 or collides with the shell's own statuses).
#include <algorithm>
#include <iostream>
#include <memory>

#include "common.hpp"

namespace mdtcodec {
namespace {

struct CheckArgs {
  std::vector<std::string> files;
  bool json = false;
};

int run_check(const CheckArgs& a) {
  int bad = 0;
  Json files = Json::array();
  for (const auto& f : a.files) {
    const mdt::Status s = mdt::check_file(f);
    if (!s.is_ok()) ++bad;
    if (a.json) {
      files.push_back({{"file", f},
                       {"ok", s.is_ok()},
                       {"error", s.is_ok() ? Json(nullptr) : Json(mdt::error_name(s.code()))},
                       {"message", s.is_ok() ? Json(nullptr) : Json(s.message())}});
    } else if (s.is_ok()) {
      if (verbosity() >= 1) std::cout << printable(f) << ": ok\n";
    } else {
      // The library names the file in some messages too: say it once.
      const std::string msg = without_subject(f, s.message());
      std::cout << printable(f + ": " + mdt::error_name(s.code()) + (msg.empty() ? "" : ": " + msg)) << '\n';
    }
  }
  if (a.json) print_json({{"files", files}, {"bad", bad}});
  std::cout << std::flush;
  return std::min(bad, 125);
}

}  // namespace

Command add_check(CLI::App& app) {
  auto a = std::make_shared<CheckArgs>();
  CLI::App* c = app.add_subcommand(
      "check",
      "Verify .mdt files completely (checksums, links, every page); exit status = bad files");
  c->add_option("FILE", a->files, "Files to verify")->required();
  c->add_flag("--json", a->json, "Print one JSON object: a row per file (ok, error, message) and the bad count");
  return {c, [a] { return run_check(*a); }};
}

}  // namespace mdtcodec
