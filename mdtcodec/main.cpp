// mdtcodec: the command-line codec for .mdt files (STYLE.md practice 11). Data goes to stdout,
// messages to stderr; --help prints to stdout and exits 0; bad usage exits 1; any other
// failure prints one line "mdtcodec: <file>: <error>" and exits 2.
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <new>

#include "common.hpp"
#include "mdt/io.hpp"

namespace {

// Data on stdout that did not all arrive (a full disk behind a redirection, a closed pipe when
// SIGPIPE is ignored) is a failure, not a success with a truncated answer.
int finish_stdout(int status) {
  errno = 0;
  std::cout.flush();
  if (std::cout && std::fflush(stdout) == 0 && !std::ferror(stdout)) return status;
  const int err = errno;
  std::cerr << "mdtcodec: standard output: io_write: cannot write"
            << (err != 0 ? std::string(": ") + std::strerror(err) : std::string()) << "\n";
  return status == 0 ? mdtcodec::kExitFailure : status;
}

// Whether `arg` (--name or --name=value) is an option of the program or of the subcommand
// being parsed.
bool known_option(CLI::App& app, const char* arg) {
  std::string name(arg);
  name = name.substr(0, name.find('='));
  if (app.get_option_no_throw(name) != nullptr) return true;
  for (CLI::App* sub : app.get_subcommands())
    if (sub->get_option_no_throw(name) != nullptr) return true;
  return false;
}

}  // namespace

int main(int argc, char** argv) {
  // Past a file size limit (ulimit -f) the kernel sends SIGXFSZ, whose default action ends the
  // process and leaves the temporary output behind. Ignored, the write fails with EFBIG and the
  // usual one-line error follows, with the temporary file removed.
  std::signal(SIGXFSZ, SIG_IGN);
  // Ended by a signal (Ctrl-C, kill, a closed terminal or pipe), the temporaries of writes in
  // progress are removed first.
  mdt::remove_temporary_files_on_signals();
  CLI::App app{
      "mdtcodec: compress volumes into .mdt files of pruned multi-dimensional BON trees\n"
      "(Wilhelms & Van Gelder 1994), and decode, inspect and verify them.",
      "mdtcodec"};
  // Before the subcommands, which take the formatter they are created with.
  app.formatter(std::make_shared<mdtcodec::HelpFormatter>());
  app.require_subcommand(1);
  app.fallthrough();  // -q / -v also after the subcommand name
  app.set_version_flag("--version", std::string("mdtcodec ") + mdt::version_string());
  app.footer("Exit status: 0 success, 1 bad usage, 2 failure ('check': the number of bad files).");
  bool quiet = false;
  int verbose = 0;
  app.add_flag("-q,--quiet", quiet, "Print only errors on stderr");
  app.add_flag("-v,--verbose", verbose, "More messages on stderr (repeatable)");

  const std::vector<mdtcodec::Command> commands{
      mdtcodec::add_compress(app), mdtcodec::add_decompress(app), mdtcodec::add_info(app),
      mdtcodec::add_check(app),    mdtcodec::add_compare(app),    mdtcodec::add_report(app),
      mdtcodec::add_synth(app),    mdtcodec::add_tree(app)};

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return finish_stdout(app.exit(e));  // --help, --version: stdout, status 0
    // A first word that names no subcommand: say which (CLI11 says "A subcommand is required").
    if (argc > 1 && argv[1][0] != '-' && app.get_subcommands().empty()) {
      bool known = false;
      for (const auto& cmd : commands) known = known || cmd.app->get_name() == argv[1];
      if (!known) {
        std::string names;
        for (const auto& cmd : commands) names += (names.empty() ? "" : ", ") + cmd.app->get_name();
        std::cerr << mdtcodec::printable("mdtcodec: unknown subcommand '" + std::string(argv[1]) + "' (one of " + names +
                                         "; see 'mdtcodec --help')")
                  << "\n";
        return mdtcodec::kExitUsage;
      }
    }
    std::string what = e.what();
    if (what.find("not expected") != std::string::npos) {
      // An unknown option reaches CLI11 as an unexpected argument: name it as an option. Any
      // other extra word is most often a list given as several words.
      std::string unknown;
      for (int i = 1; i < argc && unknown.empty(); ++i)
        if (std::strncmp(argv[i], "--", 2) == 0 && argv[i][2] != 0 && !known_option(app, argv[i]))
          unknown = argv[i];
      if (!unknown.empty())
        what = (app.get_subcommands().empty() ? std::string() : app.get_subcommands().back()->get_name() + ": ") +
               "unknown option " + unknown.substr(0, unknown.find('='));
      else
        what += " (a list is one comma-separated argument, such as --dims 64,64,32)";
    }
    std::cerr << mdtcodec::printable("mdtcodec: " + what + " (see 'mdtcodec --help')") << "\n";
    return mdtcodec::kExitUsage;
  }
  for (const auto& cmd : commands)
    if (cmd.app->parsed())
      if (const std::string bad = mdtcodec::empty_list_item(*cmd.app, argc, argv); !bad.empty()) {
        std::cerr << mdtcodec::printable("mdtcodec: " + bad + " (see 'mdtcodec --help')") << "\n";
        return mdtcodec::kExitUsage;
      }
  // "-" names no file and no stream (compress wrote a file named "-"): refused wherever a
  // positional argument names one, before any command runs.
  for (const auto& cmd : commands)
    if (cmd.app->parsed())
      for (const CLI::Option* opt : cmd.app->get_options())
        if (opt->get_positional())
          for (const std::string& r : opt->results())
            if (r == "-") return mdtcodec::usage_error(r, mdtcodec::kNoStdio);
  mdtcodec::set_verbosity(quiet ? 0 : 1 + verbose);
  int status = mdtcodec::kExitUsage;  // stays so only if no subcommand ran (require_subcommand(1))
  for (const auto& cmd : commands)
    if (cmd.app->parsed()) {
      try {
        status = cmd.run();
      } catch (const std::bad_alloc&) {
        // An allocation the system refused that reached here (the library reports most as
        // limit_exceeded itself): one line and status 2, not an abort.
        mdtcodec::print_error(cmd.app->get_name(), mdt::Status(mdt::Error::limit_exceeded,
                                                               "out of memory (an allocation was refused)"));
        status = mdtcodec::kExitFailure;
      } catch (const std::exception& e) {
        // Nothing the tool calls is meant to throw: should something, one line and status 2.
        std::cerr << mdtcodec::printable("mdtcodec: " + cmd.app->get_name() + ": internal error (a bug): " + e.what()) << "\n";
        status = mdtcodec::kExitFailure;
      }
      break;
    }
  return finish_stdout(status);
}
