// Pieces shared by the mdtcodec subcommands: messages and exit statuses, reading and writing
// volumes by file extension, option parsing, key=value summaries, JSON helpers and the
// terminal progress line. mdtcodec is a client of the public mdt API only (STYLE.md, layout).
#pragma once

#include <CLI/CLI.hpp>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <nlohmann/json.hpp>
#include <span>
#include <string>
#include <thread>
#include <vector>

#include "mdt/mdt.hpp"

namespace mdtcodec {

// JSON objects keep the order keys were added in (the order of the reports' fields).
using Json = nlohmann::ordered_json;

// Exit statuses. `check` is the exception: it exits with the number of bad files (max 125).
inline constexpr int kExitOk = 0;
inline constexpr int kExitUsage = 1;    // bad command line or option value
inline constexpr int kExitFailure = 2;  // an input, output or library error

// -q sets 0; the default is 1; each -v adds one.
int verbosity();
void set_verbosity(int v);

// `text` with line breaks and tabs as spaces and other control characters as \xHH.
std::string printable(const std::string& text);
// `message` without a leading "<subject>: " (the library names the file in some messages).
std::string without_subject(const std::string& subject, std::string message);
// Whether the user gave an option on the command line (not just its default).
inline bool given(const CLI::Option* o) { return o && o->count() > 0; }
// "mdtcodec: <subject>: <status>" on stderr, one line, printed even with -q.
void print_error(const std::string& subject, const mdt::Status& s);
// print_error, then return the exit status: `code`, or by default 1 (usage) for
// invalid_argument, which always means a bad option or argument value, and 2 otherwise.
int fail(const std::string& subject, const mdt::Status& s, int code = -1);
// A bad option value: "mdtcodec: <option>: invalid_argument: <message>", exit status 1.
int usage_error(const std::string& option, const std::string& message);
// A message line on stderr shown when verbosity() >= level.
void note(int level, const std::string& line);

// CLI11's help, but an option that takes one comma-separated list (allow_extra_args false) is
// shown without CLI11's "..." (which reads as "several words").
class HelpFormatter : public CLI::Formatter {
 public:
  std::string make_option_opts(const CLI::Option* opt) const override;
};

// A subcommand: its CLI11 app and what to run when it was chosen. Arguments live in the
// closure, so `run` owns them.
struct Command {
  CLI::App* app = nullptr;
  std::function<int()> run;
};
Command add_compress(CLI::App& app);
Command add_decompress(CLI::App& app);
Command add_info(CLI::App& app);
Command add_check(CLI::App& app);
Command add_compare(CLI::App& app);
Command add_report(CLI::App& app);
Command add_synth(CLI::App& app);
Command add_tree(CLI::App& app);

// ---- Volumes by file extension -------------------------------------------------------------

// volume: a volume file with a header (NRRD .nhdr/.nrrd, NIfTI .nii/.nii.gz/.hdr, MetaImage
// .mha/.mhd, TIFF stacks .tif/.tiff); raw: .raw; mdt: .mdt (case-insensitive).
enum class FileKind { volume, raw, mdt, unknown };
FileKind kind_of(const std::string& path);
// The volume file names the tools read and write, for help texts and messages.
inline constexpr const char* kVolumeNames = ".nhdr, .nrrd, .nii, .nii.gz, .mha, .mhd, .tif";
// Inputs also: a NIfTI .hdr + .img pair, named by its .hdr (NIfTI is written as one file).
// "-" names no file and no stream: inputs and outputs are named files (outputs are replaced
// atomically), so main.cpp refuses "-" as any positional argument.
inline constexpr const char* kNoStdio = "standard input and output are not supported: name a file";
inline constexpr const char* kInputVolumeNames = ".nhdr, .nrrd, .nii, .nii.gz, .hdr (+ .img), .mha, .mhd, .tif";
// invalid_argument when --gzip (`gzip`) would be ignored by the output `path`: a .raw, or a
// NIfTI file (compressed by its .nii.gz name), or a NIfTI .hdr pair (not written).
mdt::Status check_output_options(const std::string& path, bool gzip);

// Options describing a headerless raw input (--dims, --type, --endian).
struct RawInput {
  std::vector<uint64_t> dims;
  std::string type;
  std::string endian = "little";
};
void add_raw_options(CLI::App* cmd, RawInput& raw);

// invalid_argument when --dims, --type or --endian were given but none of `inputs` is read as
// raw (a header-based volume or an .mdt file, whose own header they would silently lose to).
mdt::Status check_raw_options_apply(const std::vector<std::string>& inputs, const RawInput& raw);
// Reads a volume: .nhdr/.nrrd by header; .raw (or any name when --dims is given) as raw;
// .mdt by decoding the whole file when allow_mdt. Messages do not repeat the path prefix.
mdt::Result<mdt::Volume> load_volume(const std::string& path, const RawInput& raw, bool allow_mdt);

struct OutputOptions {
  mdt::Endian endian = mdt::Endian::little;  // .raw outputs
  bool gzip = false;                         // .nhdr/.nrrd outputs
};
// Writes .nhdr (detached, data beside it), .nrrd (attached) or .raw, always atomically.
mdt::Status save_volume(const mdt::Volume& v, const std::string& path, const OutputOptions& opt);
// Bytes on disk of a volume file and of the detached data file beside a .nhdr (0 if absent):
// enough to decide whether a progress line is worth drawing before reading it.
uint64_t input_size_hint(const std::string& path);
// invalid_argument when writing `out` could overwrite the input `in`: the same file, or a
// detached data file of either one (the .raw beside a .nhdr, or the file the input's
// header names in 'data file').
mdt::Status check_distinct(const std::string& in, const std::string& out);
// io_write when `out` cannot be written at all: its directory is missing or not a directory,
// or `out` is a directory or another non-regular file. Checked before the work, which could
// take minutes, rather than when the output is written.
mdt::Status check_output_path(const std::string& out);

// ---- Option values -------------------------------------------------------------------------

// "inf" (also "infinity", "max") or a number q >= 1.
mdt::Result<double> parse_norm(const std::string& text);
std::string norm_name(double q);  // "inf" or "%g"
mdt::Result<mdt::Model> parse_model_option(const std::string& text);
mdt::Result<mdt::InnerProduct> parse_inner_product(const std::string& text);  // grid-sum|integral
std::string dims_string(std::span<const uint64_t> dims);                      // "64x64x64"

// For unsigned integer options: CLI11 converts "-1" to 2^64 - 1 without complaint, so a
// value with a minus sign is refused ("Value -1: must not be negative").
CLI::Validator non_negative_integer();

// "" when `out` names a volume or .raw output; else the usage message saying why not.
std::string output_volume_problem(const std::string& out);

// CLI11 drops the empty items of a comma-separated list (--dims 11,,17,13 became 11,17,13):
// the first list option of `cmd` in argv with an empty item, as a usage message; "" if none.
std::string empty_list_item(const CLI::App& cmd, int argc, const char* const* argv);

// ---- Output helpers ------------------------------------------------------------------------

std::string fmt(double x);       // shortest of %.6g; "inf" / "nan" spelled out
Json number(double x);           // JSON has no inf or NaN: those become the strings "inf", "-inf", "nan"
void print_json(const Json& j);  // stdout, indented, newline

// One-line key=value summary, for stderr.
class Summary {
 public:
  Summary& add(const std::string& key, const std::string& value);
  Summary& add(const std::string& key, double value) { return add(key, fmt(value)); }
  Summary& add(const std::string& key, uint64_t value) { return add(key, std::to_string(value)); }
  Summary& add(const std::string& key, int value) { return add(key, std::to_string(value)); }
  // Prints on stderr unless -q.
  void print() const;
  const std::string& str() const noexcept { return line_; }

 private:
  std::string line_;
};

double seconds_since(std::chrono::steady_clock::time_point t0);

// A rate-limited progress line on stderr ("mdtcodec: encoding 4.2 s"): drawn only when stderr
// is a terminal, verbosity() >= 1 and `work_bytes` is large, at most 5 times per second and
// only after the first half second; erased by done() or when destroyed. One at a time. It
// shows the stage, the share done when the stage reports one (EncodeOptions::progress,
// DecodeOptions::progress) and the elapsed time.
class Progress {
 public:
  explicit Progress(uint64_t work_bytes);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;
  void stage(const std::string& label);  // a new stage: its share done is unknown
  void fraction(double f);               // the current stage's share done, 0..1
  // Stops drawing and erases the line (idempotent; also done by the destructor and, for the
  // live progress line, by print_error so that an error never lands mid-line).
  void done();
  static void done_active();

 private:
  void loop();
  bool enabled_ = false;
  bool verbose_ = false;   // -v: stage lines instead of the live line
  bool finished_ = false;  // the verbose "done" line was printed
  std::mutex mutex_;
  std::condition_variable wake_;
  bool stop_ = false;
  std::string label_;
  double fraction_ = -1;  // < 0: unknown
  std::chrono::steady_clock::time_point t0_;
  std::thread thread_;
};

}  // namespace mdtcodec
