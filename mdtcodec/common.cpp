#include "common.hpp"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>

namespace mdtcodec {
namespace fs = std::filesystem;

namespace {
std::atomic<int> g_verbosity{1};

std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// The detached data file write_nrrd (.nhdr) or write_metaimage (.mhd) would write beside a
// header, and the image file of a NIfTI .hdr.
std::vector<fs::path> data_siblings(const fs::path& p) {
  const std::string ext = lower(p.extension().string());
  auto with = [&](const char* e) {
    fs::path q = p;
    q.replace_extension(e);
    return q;
  };
  if (ext == ".nhdr") return {with(".raw"), with(".raw.gz")};
  if (ext == ".mhd") return {with(".raw"), with(".zraw")};
  if (ext == ".hdr") return {with(".img"), with(".img.gz")};
  return {};
}

// The data file a detached NRRD or MetaImage header names ('data file', ElementDataFile), if
// it names one: the header alone does not say it is the .raw beside it. Best effort: a header
// the library cannot read names nothing here (reading it will report the problem).
std::vector<fs::path> named_data_file(const fs::path& p) {
  const std::string ext = lower(p.extension().string());
  mdt::Result<std::string> d = std::string{};
  if (ext == ".nhdr" || ext == ".nrrd") d = mdt::nrrd_data_file(p.string());
  else if (ext == ".mhd" || ext == ".mha") d = mdt::metaimage_data_file(p.string());
  if (!d || d->empty()) return {};
  return {fs::path(*d)};
}

bool same_file(const fs::path& a, const fs::path& b) {
  std::error_code ec;
  if (!fs::exists(a, ec) || !fs::exists(b, ec)) return false;
  const bool eq = fs::equivalent(a, b, ec);
  return !ec && eq;
}
}  // namespace

int verbosity() { return g_verbosity.load(); }
void set_verbosity(int v) { g_verbosity.store(v); }

std::string printable(const std::string& text) {
  // The library's one-line rule (mdt::Status): line breaks and tabs become spaces, other
  // control characters \xHH, so a file name cannot move the cursor or retitle the terminal.
  return mdt::Status(mdt::Error::invalid_argument, text).message();
}

std::string without_subject(const std::string& subject, std::string message) {
  if (!subject.empty() && message.size() > subject.size() + 2 && message.compare(0, subject.size(), subject) == 0 &&
      message.compare(subject.size(), 2, ": ") == 0)
    message.erase(0, subject.size() + 2);
  return message;
}

void print_error(const std::string& subject, const mdt::Status& s) {
  Progress::done_active();
  // The library names the file in its messages too: say it once ("x.nhdr: code: line 5: ...",
  // not "x.nhdr: code: x.nhdr: line 5: ...").
  const std::string msg = without_subject(subject, s.message());
  // One line, whatever the subject and message hold.
  std::cerr << printable("mdtcodec: " + subject + ": " + mdt::error_name(s.code()) + (msg.empty() ? "" : ": " + msg)) << '\n';
}

int fail(const std::string& subject, const mdt::Status& s, int code) {
  print_error(subject, s);
  if (code >= 0) return code;
  return s.code() == mdt::Error::invalid_argument ? kExitUsage : kExitFailure;
}

int usage_error(const std::string& option, const std::string& message) {
  return fail(option, mdt::Status(mdt::Error::invalid_argument, message), kExitUsage);
}

std::string HelpFormatter::make_option_opts(const CLI::Option* opt) const {
  std::string out = CLI::Formatter::make_option_opts(opt);
  if (!opt->get_allow_extra_args())
    if (const auto at = out.find(" ..."); at != std::string::npos) out.erase(at, 4);
  return out;
}

void note(int level, const std::string& line) {
  if (verbosity() >= level) std::cerr << printable("mdtcodec: " + line) << '\n';
}

// ---- Volumes ---------------------------------------------------------------------------

FileKind kind_of(const std::string& path) {
  switch (mdt::volume_format_of(path)) {
    case mdt::VolumeFormat::nrrd:
    case mdt::VolumeFormat::nifti:
    case mdt::VolumeFormat::metaimage:
    case mdt::VolumeFormat::tiff: return FileKind::volume;
    case mdt::VolumeFormat::raw: return FileKind::raw;
    default: break;
  }
  if (lower(fs::path(path).extension().string()) == ".mdt") return FileKind::mdt;
  // Any other name: an .mdt file by its magic (format-spec/mdt-format.md §5, the first 8 bytes).
  static constexpr unsigned char kMdtMagic[8] = {0x89, 'M', 'D', 'T', '\r', '\n', 0x1a, '\n'};
  unsigned char head[8] = {};
  if (std::FILE* f = std::fopen(path.c_str(), "rb")) {
    const std::size_t got = std::fread(head, 1, sizeof head, f);
    std::fclose(f);
    if (got == sizeof head && std::memcmp(head, kMdtMagic, sizeof head) == 0) return FileKind::mdt;
  }
  return FileKind::unknown;
}

void add_raw_options(CLI::App* cmd, RawInput& raw) {
  cmd->add_option("--dims", raw.dims, "Raw input: sample extents X,Y,Z[,T...] (x fastest)")
      ->delimiter(',')
      ->allow_extra_args(false)  // one argument: the positionals after it stay positionals
      ->check(non_negative_integer())
      ->group("Raw input");
  cmd->add_option("--type", raw.type, "Raw input: sample type u8|i8|u16|i16|u32|i32|f32|f64")
      ->group("Raw input");
  cmd->add_option("--endian", raw.endian, "Raw input: byte order (default little)")
      ->check(CLI::IsMember({"little", "big"}))
      ->group("Raw input");
}

mdt::Status check_raw_options_apply(const std::vector<std::string>& inputs, const RawInput& raw) {
  if (raw.dims.empty() && raw.type.empty() && raw.endian == "little") return mdt::Status::ok();
  for (const std::string& p : inputs) {
    const FileKind k = kind_of(p);
    if (k == FileKind::raw || (k == FileKind::unknown && !raw.dims.empty())) return mdt::Status::ok();
  }
  return mdt::Status(mdt::Error::invalid_argument,
                     "--dims, --type and --endian apply to .raw inputs only (a volume with a header, or an .mdt file, "
                     "is read by its own header)");
}

mdt::Result<mdt::Volume> load_volume(const std::string& path, const RawInput& raw, bool allow_mdt) {
  const FileKind kind = kind_of(path);
  if (kind == FileKind::raw || (!raw.dims.empty() && kind == FileKind::unknown)) {
    if (raw.dims.empty() || raw.type.empty())
      return mdt::Status(mdt::Error::invalid_argument,
                         "a .raw input needs --dims X,Y,Z[,...] and --type");
    const auto type = mdt::parse_sample_type(raw.type);
    if (!type)
      return mdt::Status(mdt::Error::invalid_argument, "unknown --type '" + raw.type + "'");
    const mdt::Endian e = raw.endian == "big" ? mdt::Endian::big : mdt::Endian::little;
    return mdt::read_raw(path, *type, raw.dims, e);
  }
  if (kind == FileKind::volume) return mdt::read_volume(path);
  if (kind == FileKind::mdt && allow_mdt) {
    auto reader = mdt::Reader::open(path);
    if (!reader) return reader.status();
    return reader->decode();
  }
  if (kind == FileKind::mdt)  // a mistaken argument (exit 1), as compress says of its input
    return mdt::Status(mdt::Error::invalid_argument, "is an .mdt file; this command reads a volume (" +
                                                         std::string(kInputVolumeNames) + ", .raw)");
  std::error_code ec;
  if (fs::is_directory(path, ec)) return mdt::Status(mdt::Error::io_open, "is a directory, not a volume file");
  if (!fs::exists(path, ec)) return mdt::Status(mdt::Error::io_open, "no such file");
  if (lower(fs::path(path).extension().string()) == ".img")
    return mdt::Status(mdt::Error::unsupported, "an .img file is the data of a NIfTI (or Analyze) pair: name its .hdr");
  return mdt::Status(
      mdt::Error::unsupported,
      "unknown input type '" + fs::path(path).extension().string() +
          "' (expected " + kInputVolumeNames + (allow_mdt ? ", .mdt" : "") + ", or .raw with --dims and --type)");
}

mdt::Status save_volume(const mdt::Volume& v, const std::string& path, const OutputOptions& opt) {
  const std::string ext = lower(fs::path(path).extension().string());
  const mdt::VolumeFormat format = mdt::volume_format_of(path);
  if (format == mdt::VolumeFormat::nrrd) {
    mdt::NrrdWriteOptions w;
    w.gzip = opt.gzip;
    w.detached = ext == ".nhdr";
    return mdt::write_nrrd(v, path, w);
  }
  if (format == mdt::VolumeFormat::nifti) return mdt::write_nifti(v, path);
  if (format == mdt::VolumeFormat::tiff) {
    mdt::TiffWriteOptions w;
    w.deflate = opt.gzip;
    return mdt::write_tiff(v, path, w);
  }
  if (format == mdt::VolumeFormat::metaimage) {
    mdt::MetaImageWriteOptions w;
    w.compress = opt.gzip;
    return mdt::write_metaimage(v, path, w);
  }
  if (ext == ".raw") return mdt::write_raw(v, path, opt.endian);
  return {mdt::Error::unsupported, "unknown output type '" + fs::path(path).extension().string() +
                                       "' (expected " + kVolumeNames + " or .raw)"};
}

mdt::Status check_output_options(const std::string& path, bool gzip) {
  const std::string ext = lower(fs::path(path).extension().string());
  if (mdt::volume_format_of(path) == mdt::VolumeFormat::nifti && ext == ".hdr")
    return {mdt::Error::invalid_argument, "NIfTI output is a single file: name it .nii or .nii.gz, not .hdr"};
  if (!gzip) return {};
  if (kind_of(path) == FileKind::raw)
    return {mdt::Error::invalid_argument, "applies to volume files with a header; a .raw output is written uncompressed"};
  if (mdt::volume_format_of(path) == mdt::VolumeFormat::nifti)
    return {mdt::Error::invalid_argument, ext == ".gz" ? "a .nii.gz output is gzipped already" : "a NIfTI output is gzipped by its name: write .nii.gz"};
  return {};
}

uint64_t input_size_hint(const std::string& path) {
  uint64_t total = 0;
  std::vector<fs::path> files{path};
  for (auto& p : data_siblings(path)) files.push_back(p);
  for (const auto& f : files) {
    std::error_code ec;
    const auto n = fs::file_size(f, ec);
    if (!ec) total += n;
  }
  return total;
}

mdt::Status check_distinct(const std::string& in, const std::string& out) {
  std::vector<fs::path> ins{in}, outs{out};
  for (auto& p : data_siblings(in)) ins.push_back(p);
  for (auto& p : named_data_file(in)) ins.push_back(p);
  for (auto& p : data_siblings(out)) outs.push_back(p);
  for (const auto& a : ins)
    for (const auto& b : outs)
      if (same_file(a, b))
        return {mdt::Error::invalid_argument,
                "writing " + b.string() + " would overwrite the input " + a.string()};
  return {};
}

mdt::Status check_output_path(const std::string& out) {
  std::error_code ec;
  const auto st = fs::status(out, ec);
  if (fs::exists(st) && fs::is_directory(st)) return {mdt::Error::io_write, "is a directory"};
  if (fs::exists(st) && !fs::is_regular_file(st)) return {mdt::Error::io_write, "not a regular file"};
  fs::path dir = fs::path(out).parent_path();
  if (dir.empty()) dir = ".";
  if (!fs::is_directory(dir, ec))
    return {mdt::Error::io_write,
            fs::exists(dir, ec) ? dir.string() + " is not a directory" : "no such directory " + dir.string()};
  return {};
}

// ---- Option values ---------------------------------------------------------------------

mdt::Result<double> parse_norm(const std::string& text) {
  const std::string t = lower(text);
  if (t == "inf" || t == "+inf" || t == "infinity" || t == "+infinity" || t == "max") return std::numeric_limits<double>::infinity();
  try {
    std::size_t used = 0;
    const double q = std::stod(t, &used);
    if (used == t.size() && q >= 1 && std::isfinite(q)) return q;
  } catch (const std::exception&) {
  }
  return mdt::Status(mdt::Error::invalid_argument, "'" + text + "' is not 'inf' or a number >= 1");
}

std::string norm_name(double q) { return std::isinf(q) ? "inf" : fmt(q); }

mdt::Result<mdt::Model> parse_model_option(const std::string& text) {
  if (auto m = mdt::parse_model(text)) return *m;
  return mdt::Status(mdt::Error::invalid_argument,
                     "unknown model '" + text + "' (expected mean, voxel-linear or cell-linear)");
}

mdt::Result<mdt::InnerProduct> parse_inner_product(const std::string& text) {
  const std::string t = lower(text);
  if (t == "grid-sum" || t == "grid_sum") return mdt::InnerProduct::grid_sum;
  if (t == "integral") return mdt::InnerProduct::integral;
  return mdt::Status(mdt::Error::invalid_argument,
                     "unknown inner product '" + text + "' (expected grid-sum or integral)");
}

std::string dims_string(std::span<const uint64_t> dims) {
  std::string s;
  for (std::size_t j = 0; j < dims.size(); ++j) s += (j ? "x" : "") + std::to_string(dims[j]);
  return s;
}

CLI::Validator non_negative_integer() {
  return CLI::Validator(
      [](std::string& v) -> std::string {
        const auto b = v.find_first_not_of(" \t");
        if (b != std::string::npos && v[b] == '-') return "Value " + v + ": must not be negative";
        // Past 2^64 - 1 the parser saturated (2^64 became 18446744073709551615, silently).
        const auto e = v.find_last_not_of(" \t");
        uint64_t x = 0;
        const char* first = b == std::string::npos ? v.data() : v.data() + b;
        const char* last = e == std::string::npos ? v.data() : v.data() + e + 1;
        if (*first == '+') ++first;
        const auto [end, ec] = std::from_chars(first, last, x);
        if (ec == std::errc::result_out_of_range) return "Value " + v + ": above the largest, 18446744073709551615";
        if (ec != std::errc() || end != last) return "Value " + v + ": must be a whole number";
        return {};
      },
      "");
}

std::string output_volume_problem(const std::string& out) {
  if (kind_of(out) == FileKind::volume || kind_of(out) == FileKind::raw) return {};
  // ".nhdr" alone is read as a hidden file without an extension: say so.
  const std::string name = std::filesystem::path(out).filename().string();
  if (!name.empty() && name[0] == '.' && (kind_of("x" + name) == FileKind::volume || kind_of("x" + name) == FileKind::raw))
    return "the output name is only an extension: give it a name before " + name + " (out" + name + ")";
  return "the output must be " + std::string(kVolumeNames) + " or .raw";
}

std::string empty_list_item(const CLI::App& cmd, int argc, const char* const* argv) {
  for (const CLI::Option* opt : cmd.get_options()) {
    if (opt->get_delimiter() != ',') continue;
    for (const std::string& name : opt->get_lnames()) {
      const std::string flag = "--" + name;
      for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        if (a == "--") break;  // the rest are positionals
        std::string v;
        if (a == flag && i + 1 < argc) v = argv[++i];
        else if (a.rfind(flag + "=", 0) == 0) v = a.substr(flag.size() + 1);
        else continue;
        if (v.empty() || v.front() == ',' || v.back() == ',' || v.find(",,") != std::string::npos)
          return flag + ": the list '" + v + "' has an empty item";
      }
    }
  }
  return {};
}

// ---- Output helpers --------------------------------------------------------------------

std::string fmt(double x) {
  if (std::isnan(x)) return "nan";
  if (std::isinf(x)) return x > 0 ? "inf" : "-inf";
  if (x == 0) x = 0.0;  // no "-0" in a space direction or an origin
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.6g", x);
  return buf;
}

Json number(double x) {
  if (std::isnan(x)) return "nan";
  if (std::isinf(x)) return x > 0 ? "inf" : "-inf";
  return x;
}

void print_json(const Json& j) {
  // Text from files (names, NRRD content, NIfTI descrip) need not be UTF-8: invalid bytes
  // print as U+FFFD rather than throwing.
  std::cout << j.dump(2, ' ', false, Json::error_handler_t::replace) << '\n' << std::flush;
}

Summary& Summary::add(const std::string& key, const std::string& value) {
  if (!line_.empty()) line_ += ' ';
  line_ += key + '=' + printable(value);
  return *this;
}

void Summary::print() const {
  if (verbosity() >= 1) std::cerr << line_ << '\n';
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// ---- Progress --------------------------------------------------------------------------

namespace {
constexpr uint64_t kProgressMinBytes = uint64_t{64} << 20;  // "large": 64 MiB of samples
std::atomic<Progress*> g_active_progress{nullptr};
}  // namespace

Progress::Progress(uint64_t work_bytes) : t0_(std::chrono::steady_clock::now()) {
  // -v: a line per stage with the time since the start, instead of the live line.
  verbose_ = verbosity() >= 2;
  enabled_ = !verbose_ && work_bytes >= kProgressMinBytes && verbosity() >= 1 && ::isatty(STDERR_FILENO) == 1;
  if (!enabled_) return;
  g_active_progress.store(this);
  thread_ = std::thread([this] { loop(); });
}

Progress::~Progress() { done(); }

void Progress::done() {
  if (verbose_ && !finished_) {
    finished_ = true;
    std::fprintf(stderr, "mdtcodec: %7.3f s  done\n", seconds_since(t0_));
  }
  if (!enabled_) return;
  Progress* self = this;
  g_active_progress.compare_exchange_strong(self, nullptr);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void Progress::done_active() {
  if (Progress* p = g_active_progress.load()) p->done();
}

void Progress::stage(const std::string& label) {
  if (verbose_) std::fprintf(stderr, "mdtcodec: %7.3f s  %s\n", seconds_since(t0_), printable(label).c_str());
  if (!enabled_) return;
  std::lock_guard<std::mutex> lock(mutex_);
  label_ = label;
  fraction_ = -1;
}

void Progress::fraction(double f) {
  if (!enabled_) return;
  std::lock_guard<std::mutex> lock(mutex_);
  fraction_ = f;
}

void Progress::loop() {
  static constexpr char kSpin[] = {'|', '/', '-', '\\'};
  bool drawn = false;
  unsigned tick = 0;
  std::unique_lock<std::mutex> lock(mutex_);
  while (!wake_.wait_for(lock, std::chrono::milliseconds(200), [this] { return stop_; })) {
    const double t = seconds_since(t0_);
    if (t < 0.5) continue;
    char buf[200];
    if (fraction_ >= 0)
      std::snprintf(buf, sizeof buf, "\rmdtcodec: %s %3.0f %% %.1f s\033[K", label_.c_str(), 100 * fraction_, t);
    else
      std::snprintf(buf, sizeof buf, "\rmdtcodec: %s %c %.1f s\033[K", label_.c_str(), kSpin[tick++ % 4], t);
    std::fputs(buf, stderr);
    std::fflush(stderr);
    drawn = true;
  }
  if (drawn) {
    std::fputs("\r\033[K", stderr);
    std::fflush(stderr);
  }
}

}  // namespace mdtcodec
