// CLI manners (STYLE.md practice 11): --help to stdout with status 0, bad usage to stderr
// with status 1 and a one-line message, nothing on stdout when the command fails.
#include <gtest/gtest.h>

#include "cli_run.hpp"
#include "test_support.hpp"

using mdt_cli::run;

namespace {

void expect_usage_error(const mdt_cli::Run& r, const std::string& mentions = "") {
  EXPECT_EQ(r.status, 1) << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
  ASSERT_EQ(r.err_lines().size(), 1u) << r.err;
  EXPECT_EQ(r.err.rfind("mdtcodec: ", 0), 0u) << r.err;
  if (!mentions.empty()) EXPECT_NE(r.err.find(mentions), std::string::npos) << r.err;
}

TEST(CliUsage, HelpGoesToStdoutWithStatusZero) {
  const auto dir = mdt_test::temp_dir();
  for (const std::vector<std::string>& args :
       std::vector<std::vector<std::string>>{{"--help"}, {"-h"}}) {
    const auto r = run(dir, args);
    EXPECT_EQ(r.status, 0);
    EXPECT_TRUE(r.err.empty()) << r.err;
    for (const char* sub :
         {"compress", "decompress", "info", "check", "compare", "report", "synth", "tree"})
      EXPECT_NE(r.out.find(sub), std::string::npos) << sub;
  }
}

// A first word that is no subcommand is named, with the ones there are (CLI11 said only "A
// subcommand is required"); no word at all still says that one is required.
TEST(CliUsage, UnknownSubcommandIsNamed) {
  const auto dir = mdt_test::temp_dir();
  const auto r = run(dir, {"bogus", "x.mdt"});
  expect_usage_error(r, "unknown subcommand 'bogus'");
  EXPECT_NE(r.err.find("one of compress, decompress, info, check, compare, report, synth, tree"), std::string::npos) << r.err;
  expect_usage_error(run(dir, {}), "subcommand is required");
}

TEST(CliUsage, EverySubcommandHasHelp) {
  const auto dir = mdt_test::temp_dir();
  const std::vector<std::pair<std::string, std::string>> subs{
      {"compress", "--model"}, {"decompress", "--slice"}, {"info", "--json"},  {"check", "FILE"},
      {"compare", "--json"},   {"report", "--codec"},     {"synth", "--size"}, {"tree", "--model"}};
  for (const auto& [sub, option] : subs) {
    const auto r = run(dir, {sub, "--help"});
    EXPECT_EQ(r.status, 0) << sub;
    EXPECT_TRUE(r.err.empty()) << sub << ": " << r.err;
    EXPECT_NE(r.out.find(option), std::string::npos) << sub << " help lacks " << option;
  }
}

TEST(CliUsage, VersionGoesToStdout) {
  const auto r = run(mdt_test::temp_dir(), {"--version"});
  EXPECT_EQ(r.status, 0);
  EXPECT_NE(r.out.find("mdtcodec "), std::string::npos) << r.out;
}

TEST(CliUsage, NoSubcommandIsAUsageError) { expect_usage_error(run(mdt_test::temp_dir(), {})); }

TEST(CliUsage, UnknownSubcommand) { expect_usage_error(run(mdt_test::temp_dir(), {"frobnicate"})); }

TEST(CliUsage, UnknownOption) {
  expect_usage_error(run(mdt_test::temp_dir(), {"compress", "a.nhdr", "b.mdt", "--bogus"}),
                     "--bogus");
}

TEST(CliUsage, MissingPositional) {
  expect_usage_error(run(mdt_test::temp_dir(), {"compress", "a.nhdr"}));
}

TEST(CliUsage, BadOptionValuesNameTheOption) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir);
  const std::string out = dir + "/o.mdt";
  expect_usage_error(run(dir, {"compress", vol, out, "--model", "cubic"}), "--model");
  expect_usage_error(run(dir, {"compress", vol, out, "--norm", "0.5"}), "--norm");
  expect_usage_error(run(dir, {"compress", vol, out, "--error=-1"}), "--error");
  // NaN and infinity name the option and what it needs (inf was refused against the input).
  expect_usage_error(run(dir, {"compress", vol, out, "--error", "nan"}), "--error: invalid_argument: must be a finite number");
  expect_usage_error(run(dir, {"compress", vol, out, "--error", "inf"}), "--error: invalid_argument: must be a finite number");
  expect_usage_error(run(dir, {"compress", vol, out, "--cluster", "8"}), "--cluster");
  expect_usage_error(run(dir, {"compress", vol, out, "--max-depth", "-7"}), "--max-depth");
  // A region outside the volume (the synthetic one is 16 samples a side) names the axis.
  expect_usage_error(run(dir, {"compress", vol, out, "--region", "0:4,0:99"}), "--region: invalid_argument: region y range 0:99 exceeds the extent");
  expect_usage_error(run(dir, {"compress", vol, out, "--region", "4:2"}), "--region");
  // Options of one model given with another (they used to be ignored).
  expect_usage_error(run(dir, {"compress", vol, out, "--cluster", "125"}), "--cluster: invalid_argument: applies to --model cell-linear only");
  expect_usage_error(run(dir, {"compress", vol, out, "--model", "voxel-linear", "--cluster", "27"}), "--cluster");
  expect_usage_error(run(dir, {"compress", vol, out, "--model", "cell-linear", "--inner-product", "grid-sum"}), "--inner-product");
  // Options that the other options or the input make meaningless, also ignored before.
  expect_usage_error(run(dir, {"compress", vol, out, "--format-version", "1", "--centred-tree"}), "--centred-tree: invalid_argument: needs format version 2");
  expect_usage_error(run(dir, {"compress", vol, out, "--page-height", "3", "--page-budget", "10"}), "--page-budget");
  expect_usage_error(run(dir, {"compress", vol, out, "--format-version", "1", "--region", "0:4,0:4,0:4"}), "needs format version 2");
  expect_usage_error(run(dir, {"compress", vol, out, "--format-version", "1", "--max-depth", "2"}), "needs format version 2");
  for (const std::vector<std::string>& raw : std::vector<std::vector<std::string>>{{"--dims", "4,4"}, {"--type", "u8"}, {"--endian", "big"}}) {
    std::vector<std::string> c{"compress", vol, out};
    c.insert(c.end(), raw.begin(), raw.end());
    expect_usage_error(run(dir, c), "apply to .raw inputs only");
    std::vector<std::string> i{"info", vol};
    i.insert(i.end(), raw.begin(), raw.end());
    expect_usage_error(run(dir, i), "apply to .raw inputs only");
  }
  EXPECT_EQ(run(dir, {"compress", vol, out, "--format-version", "1", "--plain-tree", "-q"}).status, 0);
  // An .mdt input is a usage error (it was a failure, status 2).
  expect_usage_error(run(dir, {"compress", out, dir + "/again.mdt"}), "is an .mdt file");
  expect_usage_error(run(dir, {"report", out}), "is an .mdt file");  // was unsupported, status 2
  // "-" is no stream: compress wrote a file named "-".
  expect_usage_error(run(dir, {"compress", vol, "-"}), "standard input and output are not supported");
  EXPECT_FALSE(mdt_cli::exists("-"));  // the tool runs in this process's directory
  expect_usage_error(run(dir, {"decompress", out, "-"}), "standard input and output are not supported");
  expect_usage_error(run(dir, {"compress", "-", dir + "/in.mdt"}), "standard input and output are not supported");
  for (const std::vector<std::string>& c : std::vector<std::vector<std::string>>{
           {"decompress", "-", dir + "/x.nhdr"}, {"check", "-"}, {"info", "-"}, {"tree", "-"}, {"compare", "-", out}})
    expect_usage_error(run(dir, c), "standard input and output are not supported");
  std::remove(out.c_str());
  expect_usage_error(run(dir, {"compress", vol, out, "--codec", "lzma"}), "--codec");
  expect_usage_error(run(dir, {"compress", vol, out, "--effort", "max"}), "--effort");
  expect_usage_error(run(dir, {"compress", vol, out, "--entropy", "huffman"}), "--entropy");
  expect_usage_error(run(dir, {"compress", vol, out, "--error", "abc"}), "--error");
  expect_usage_error(run(dir, {"compress", vol, out, "--threads", "257"}), "--threads");
  expect_usage_error(run(dir, {"compress", vol, out, "--threads", "-1"}), "--threads");
  expect_usage_error(run(dir, {"decompress", out, dir + "/d.raw", "--threads", "x"}), "--threads");
  // NaN is no threshold (it used to decode silently at the file's own bound).
  expect_usage_error(run(dir, {"decompress", out, dir + "/d.raw", "--error", "nan"}), "--error");
  // Neither is infinity, nor a depth below -1 (-2 decoded as -1 without a word).
  expect_usage_error(run(dir, {"decompress", out, dir + "/d.raw", "--error", "inf"}), "--error");
  expect_usage_error(run(dir, {"decompress", out, dir + "/d.raw", "--max-depth", "-2"}), "--max-depth");
  EXPECT_FALSE(mdt_cli::exists(dir + "/d.raw"));
  expect_usage_error(run(dir, {"synth", "teapot", dir + "/t.nhdr", "--size", "8"}), "teapot");
  expect_usage_error(run(dir, {"synth", "ramp", dir + "/t.nhdr", "--size", "8", "--type", "f16"}),
                     "--type");
  expect_usage_error(run(dir, {"tree", vol, "--model", "cubic"}), "--model");
  EXPECT_FALSE(mdt_cli::exists(out));
}

// synth constant --value must be a value of --type: 300 as u8 used to give 255, 1.5 as i16 2,
// 1e39 as f32 inf, all with status 0 (and NaN a volume compress refuses).
TEST(CliUsage, SynthConstantValueMustFitTheType) {
  const auto dir = mdt_test::temp_dir();
  const std::string out = dir + "/c.nhdr";
  for (const auto& [value, type] : std::vector<std::pair<std::string, std::string>>{
           {"300", "u8"}, {"-1", "u8"}, {"1.5", "i16"}, {"40000", "i16"}, {"1e39", "f32"}, {"nan", "f32"},
           {"inf", "f64"}, {"4294967296", "u32"}}) {
    expect_usage_error(run(dir, {"synth", "constant", out, "--size", "2", "--type", type, "--value", value}),
                       "--value");
    EXPECT_FALSE(mdt_cli::exists(out)) << value << " " << type;
  }
  for (const auto& [value, type] : std::vector<std::pair<std::string, std::string>>{
           {"255", "u8"}, {"-32768", "i16"}, {"0.1", "f32"}, {"-1e300", "f64"}, {"4294967295", "u32"}}) {
    const auto r = run(dir, {"synth", "constant", out, "--size", "2", "--type", type, "--value", value, "-q"});
    EXPECT_EQ(r.status, 0) << value << " " << type << ": " << r.err;
  }
}

// Unsigned options used to take "-1" as 2^64 - 1: a negative budget silently meant no budget,
// a negative extent a limit_exceeded failure about 18446744073709551615.
TEST(CliUsage, NegativeValuesOfUnsignedOptionsAreUsageErrors) {
  const auto dir = mdt_test::temp_dir();
  const auto vol = mdt_cli::synth_volume(dir);
  const std::string out = dir + "/o.mdt";
  expect_usage_error(run(dir, {"compress", vol, out, "--max-nodes", "-1"}), "--max-nodes");
  expect_usage_error(run(dir, {"compress", vol, out, "--max-bytes=-5"}), "--max-bytes");
  mdt_cli::write_text(dir + "/x.raw", std::string(64, '\0'));
  expect_usage_error(run(dir, {"compress", dir + "/x.raw", out, "--dims=-1,4", "--type", "u8"}), "--dims");
  expect_usage_error(run(dir, {"synth", "ramp", dir + "/t.nhdr", "--size=-4"}), "--size");
  // NaN passed CLI11's range check and met the library's "0..10 (a fraction)" message.
  const auto nan_budget = run(dir, {"compress", vol, out, "--page-budget", "nan"});
  expect_usage_error(nan_budget, "--page-budget");
  EXPECT_NE(nan_budget.err.find("percentage 0..1000"), std::string::npos) << nan_budget.err;
  EXPECT_FALSE(mdt_cli::exists(out));
  EXPECT_FALSE(mdt_cli::exists(dir + "/t.nhdr"));
}

// CLI11 drops a list's empty items: --dims 11,,17,13 read a 3-D 11x17x13 volume, --size 6,,4
// wrote a 6x4 one. Every list option refuses them, whatever the spelling.
TEST(CliUsage, EmptyListItemsAreUsageErrors) {
  const auto dir = mdt_test::temp_dir();
  mdt_cli::write_text(dir + "/x.raw", std::string(11 * 17 * 13, '\0'));
  const std::string out = dir + "/x.mdt";
  for (const std::string dims : {"11,,17,13", ",11,17,13", "11,17,13,"}) {
    expect_usage_error(run(dir, {"compress", dir + "/x.raw", out, "--dims", dims, "--type", "u8"}), "empty item");
    expect_usage_error(run(dir, {"compress", dir + "/x.raw", out, "--dims=" + dims, "--type", "u8"}), "--dims");
  }
  expect_usage_error(run(dir, {"synth", "ramp", dir + "/t.nhdr", "--size", "6,,4"}), "--size");
  expect_usage_error(run(dir, {"report", dir + "/x.raw", "--dims", "11,17,13", "--type", "u8", "--errors", "0,,0.1"}),
                     "--errors");
  EXPECT_FALSE(mdt_cli::exists(out));
  EXPECT_FALSE(mdt_cli::exists(dir + "/t.nhdr"));
  // A bare extension as the output name says so (it read as a hidden file of no extension).
  const auto bare = run(dir, {"synth", "ramp", dir + "/.nhdr", "--size", "4"});
  expect_usage_error(bare, "only an extension");
  EXPECT_FALSE(mdt_cli::exists(dir + "/.nhdr"));
  // ... also for compress's .mdt output (it wrote a hidden ".mdt").
  for (const std::string name : {"/.mdt", "/.MDT"}) {
    expect_usage_error(run(dir, {"compress", dir + "/x.raw", dir + name, "--dims", "11,17,13", "--type", "u8"}),
                       "only an extension");
    EXPECT_FALSE(mdt_cli::exists(dir + name));
  }
  // The same lists without the empty item work.
  EXPECT_EQ(run(dir, {"compress", dir + "/x.raw", out, "--dims", "11,17,13", "--type", "u8", "-q"}).status, 0);
}

TEST(CliUsage, RawInputNeedsDimsAndType) {
  const auto dir = mdt_test::temp_dir();
  mdt_cli::write_text(dir + "/x.raw", std::string(64, '\0'));
  expect_usage_error(run(dir, {"compress", dir + "/x.raw", dir + "/x.mdt"}), "--dims");
  expect_usage_error(run(dir, {"compress", dir + "/x.raw", dir + "/x.mdt", "--dims", "4,4,4"}),
                     "--type");
}

// A list option (--slice, --size, --dims, --models, --errors, --codec) takes one argument per
// occurrence: the positionals after it stay positionals, also when an option follows them
// (CLI11 would otherwise take IN and OUT as more list items and report "OUT is required").
TEST(CliUsage, ListOptionsBeforeThePositionalsTakeOneArgument) {
  const auto dir = mdt_test::temp_dir();
  auto r = run(dir, {"synth", "--size", "6,5,4,3", "blobs4d", dir + "/s.nhdr", "-q"});
  ASSERT_EQ(r.status, 0) << r.err;
  r = run(dir, {"compress", dir + "/s.nhdr", dir + "/s.mdt"});
  ASSERT_EQ(r.status, 0) << r.err;
  r = run(dir, {"decompress", "--slice", "t=2", "--slice", "z=1", dir + "/s.mdt", dir + "/d.nhdr", "--json"});
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("\"dims\""), std::string::npos) << r.out;
  mdt_cli::write_text(dir + "/x.raw", std::string(64, '\0'));
  r = run(dir, {"compress", "--dims", "4,4,4", "--type", "u8", dir + "/x.raw", dir + "/x.mdt", "--json"});
  EXPECT_EQ(r.status, 0) << r.err;
  r = run(dir, {"synth", "ramp", dir + "/r.nhdr", "--size", "6"});
  ASSERT_EQ(r.status, 0) << r.err;
  r = run(dir, {"report", "--models", "mean", "--errors", "0", "--codec", "plain", dir + "/r.nhdr", "--json"});
  EXPECT_EQ(r.status, 0) << r.err;
  // Two values after one --slice: the second is an unexpected argument, a usage error.
  expect_usage_error(run(dir, {"decompress", "--slice", "t=2", "z=1", dir + "/s.mdt", dir + "/e.nhdr"}));
  // ... which says how a list is written; and the help shows no "..." (several words) for them.
  expect_usage_error(run(dir, {"report", dir + "/r.nhdr", "--errors", "0.05", "0.1"}), "one comma-separated argument");
  // An option the subcommand does not have is named as such, not taken for a list's words.
  expect_usage_error(run(dir, {"report", dir + "/r.nhdr", "--codecs", "plain"}), "report: unknown option --codecs");
  expect_usage_error(run(dir, {"report", dir + "/r.nhdr", "--codecs=plain"}), "report: unknown option --codecs");
  expect_usage_error(run(dir, {"info", dir + "/s.mdt", "--error", "0.1"}), "info: unknown option --error");
  for (const std::string sub : {"report", "synth", "compress", "decompress"}) {
    r = run(dir, {sub, "--help"});
    for (const std::string opt : {"--dims UINT", "--size UINT", "--errors FLOAT", "--models TEXT", "--slice TEXT", "--codec TEXT"})
      if (const auto at = r.out.find(opt); at != std::string::npos) {
        const std::string line = r.out.substr(at, r.out.find('\n', at) - at);
        const std::string spec = line.substr(0, line.find("  "));  // the option, before its description
        EXPECT_EQ(spec.find(" ..."), std::string::npos) << sub << ": " << line;
      }
  }
}

TEST(CliUsage, QuietAndVerboseAreAcceptedAfterTheSubcommand) {
  const auto dir = mdt_test::temp_dir();
  auto r = run(dir, {"synth", "ramp", dir + "/a.nhdr", "--size", "4", "-q"});
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_TRUE(r.err.empty()) << r.err;
  r = run(dir, {"-q", "synth", "ramp", dir + "/b.nhdr", "--size", "4"});
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_TRUE(r.err.empty()) << r.err;
  r = run(dir, {"synth", "ramp", dir + "/c.nhdr", "--size", "4", "-v"});
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err_lines().size(), 1u) << r.err;
  // -v adds a line per stage with the time since the start (it added nothing before).
  r = run(dir, {"compress", dir + "/c.nhdr", dir + "/c.mdt", "-v"});
  EXPECT_EQ(r.status, 0) << r.err;
  const auto lines = r.err_lines();
  ASSERT_EQ(lines.size(), 5u) << r.err;
  EXPECT_NE(lines[0].find(" s  reading " + dir + "/c.nhdr"), std::string::npos) << lines[0];
  EXPECT_NE(lines[1].find(" s  encoding "), std::string::npos) << lines[1];
  EXPECT_NE(lines[2].find(" s  writing " + dir + "/c.mdt"), std::string::npos) << lines[2];
  EXPECT_NE(lines[3].find(" s  done"), std::string::npos) << lines[3];
  EXPECT_EQ(lines[4].rfind("in=", 0), 0u) << lines[4];
  r = run(dir, {"decompress", dir + "/c.mdt", dir + "/d.nhdr", "-v"});
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err_lines().size(), 4u) << r.err;
  EXPECT_TRUE(run(dir, {"compress", dir + "/c.nhdr", dir + "/c.mdt", "-q"}).err.empty());
}

// A file name's control characters never reach the terminal raw: an escape sequence in a name
// (which could retitle the terminal or colour what follows) is shown as \xHH, on stderr and
// in check's report on stdout.
TEST(CliUsage, ControlCharactersInNamesAreEscaped) {
  const auto dir = mdt_test::temp_dir();
  auto r = run(dir, {"synth", "ramp", dir + "/a.nhdr", "--size", "4", "-q"});
  ASSERT_EQ(r.status, 0) << r.err;
  const std::string evil = dir + "/e\x1b]0;pwned\x07.mdt";
  r = run(dir, {"compress", dir + "/a.nhdr", evil});
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err.find('\x1b'), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("e\\x1b]0;pwned\\x07.mdt"), std::string::npos) << r.err;
  r = run(dir, {"check", evil, "-v"});
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out.find('\x1b'), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\\x07.mdt: ok"), std::string::npos) << r.out;
  r = run(dir, {"info", evil});
  EXPECT_EQ(r.out.find('\x07'), std::string::npos) << r.out;
  r = run(dir, {"compress", dir + "/no\x1b[31m.nhdr", dir + "/x.mdt"});
  EXPECT_EQ(r.status, 2);
  EXPECT_EQ(r.err.find('\x1b'), std::string::npos) << r.err;
  ASSERT_EQ(r.err_lines().size(), 1u) << r.err;
}

}  // namespace
