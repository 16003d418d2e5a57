// File I/O: the atomic writer, whole-file reads, headerless raw volumes, and the private
// byte-order / gzip helpers shared with nrrd.cpp.
#include "mdt/io.hpp"

#include <fcntl.h>
#include <pthread.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cctype>
#include <cerrno>
#include <climits>
#include <cstring>
#include <filesystem>
#include <limits>

#include "internal/text.hpp"
#include "internal/volume_io.hpp"

namespace mdt {
namespace internal {

Endian host_endian() noexcept {
  return std::endian::native == std::endian::big ? Endian::big : Endian::little;
}

void byte_swap_samples(uint8_t* data, std::size_t bytes, std::size_t width) noexcept {
  if (width <= 1) return;
  for (std::size_t off = 0; off + width <= bytes; off += width) std::reverse(data + off, data + off + width);
}

std::vector<uint8_t> samples_in_order(const Volume& v, Endian endian) {
  std::vector<uint8_t> out(v.data(), v.data() + v.byte_size());
  if (endian != host_endian()) byte_swap_samples(out.data(), out.size(), sample_size(v.type()));
  return out;
}

std::span<const uint8_t> samples_little_endian(const Volume& v, std::vector<uint8_t>& scratch) {
  if (host_endian() == Endian::little) return {v.data(), v.byte_size()};
  scratch = samples_in_order(v, Endian::little);
  return scratch;
}

std::string errno_text(int err) { return std::strerror(err); }

Result<std::vector<uint8_t>> gzip_bytes(std::span<const uint8_t> in) {
  const std::span<const uint8_t> parts[1] = {in};
  return gzip_bytes(std::span<const std::span<const uint8_t>>(parts));
}

Result<std::vector<uint8_t>> gzip_bytes(std::span<const std::span<const uint8_t>> parts) {
  z_stream zs{};
  // windowBits 15 + 16: a gzip (RFC 1952) wrapper rather than zlib's.
  if (deflateInit2(&zs, Z_DEFAULT_COMPRESSION, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY) != Z_OK)
    return {Error::invalid_argument, "zlib deflateInit2 failed"};
  std::vector<uint8_t> out;
  std::size_t part = 0, pos = 0;  // the next input byte: parts[part][pos]
  auto skip_done = [&] {
    while (part < parts.size() && pos == parts[part].size()) {
      ++part;
      pos = 0;
    }
  };
  skip_done();
  uint8_t chunk[1 << 16];
  int rc = Z_OK;
  do {
    if (zs.avail_in == 0 && part < parts.size()) {
      const std::span<const uint8_t> in = parts[part];
      const std::size_t n = std::min<std::size_t>(in.size() - pos, std::size_t{1} << 30);
      zs.next_in = const_cast<Bytef*>(in.data() + pos);
      zs.avail_in = static_cast<uInt>(n);
      pos += n;
      skip_done();
    }
    const int flush = part == parts.size() ? Z_FINISH : Z_NO_FLUSH;
    zs.next_out = chunk;
    zs.avail_out = sizeof chunk;
    rc = deflate(&zs, flush);
    if (rc == Z_STREAM_ERROR) break;
    out.insert(out.end(), chunk, chunk + (sizeof chunk - zs.avail_out));
  } while (rc != Z_STREAM_END);
  deflateEnd(&zs);
  if (rc != Z_STREAM_END) return {Error::invalid_argument, "zlib deflate failed"};
  return out;
}

Result<File> open_regular_file(const std::string& path) {
  auto opened = open_regular_nowait(path);
  if (!opened) return opened.status();
  File f(::fdopen(opened.value(), "rb"));
  if (!f) {
    const int err = errno;
    ::close(opened.value());
    return {Error::io_open, "cannot open " + path + ": " + errno_text(err)};
  }
  return f;
}

Result<GzReader> GzReader::open(const std::string& path, const std::string& what) {
  uint64_t size = 0;
  auto opened = open_regular_nowait(path, &size);
  if (!opened) return opened.status();
  gzFile gz = ::gzdopen(opened.value(), "rb");
  if (!gz) {
    ::close(opened.value());
    return {Error::io_open, "cannot open " + path + ": zlib could not start reading it"};
  }
  ::gzbuffer(gz, 1 << 17);
  return GzReader(gz, what, size);
}

GzReader::GzReader(GzReader&& o) noexcept : gz_(o.gz_), what_(std::move(o.what_)), file_size_(o.file_size_) {
  o.gz_ = nullptr;
}

std::optional<uint64_t> GzReader::plain_bytes_left() const {
  gzFile gz = static_cast<gzFile>(gz_);
  // gzdirect looks at the first bytes if nothing was read yet (it consumes none).
  if (!gz || ::gzdirect(gz) != 1) return std::nullopt;
  const z_off_t at = ::gztell(gz);
  if (at < 0) return std::nullopt;
  return file_size_ - std::min(file_size_, static_cast<uint64_t>(at));
}

GzReader::~GzReader() {
  if (gz_) ::gzclose_r(static_cast<gzFile>(gz_));
}

Status GzReader::read_part(uint8_t* dst, uint64_t n, const std::string& part, uint64_t before, uint64_t total) {
  gzFile gz = static_cast<gzFile>(gz_);
  uint64_t done = 0;
  while (done < n) {
    const unsigned chunk = static_cast<unsigned>(std::min<uint64_t>(n - done, uint64_t{1} << 30));
    const int got = ::gzread(gz, dst + done, chunk);
    if (got < 0) {
      int err = 0;
      const char* msg = ::gzerror(gz, &err);
      if (err == Z_ERRNO) return {Error::io_read, "cannot read " + what_ + ": " + errno_text(errno)};
      return {Error::corrupt_data, what_ + ": gzip data is corrupt (" + std::string(msg ? msg : "inflate error") + ")"};
    }
    if (got == 0) {
      int err = 0;
      const char* msg = ::gzerror(gz, &err);
      if (err == Z_BUF_ERROR || (err != Z_OK && err != Z_STREAM_END))
        return {Error::short_data, what_ + ": the gzip stream ends early, in " + part + " (" +
                                       std::string(msg ? msg : "unexpected end") + ")"};
      return {Error::short_data, what_ + " ends in " + part + ": " + std::to_string(before + done) + " of " +
                                     std::to_string(total) + " bytes are there"};
    }
    done += static_cast<uint64_t>(got);
  }
  return Status::ok();
}

Status GzReader::skip(uint64_t n, const std::string& part) {
  uint8_t buf[1 << 14];
  for (uint64_t done = 0; done < n;) {
    const uint64_t m = std::min<uint64_t>(n - done, sizeof buf);
    if (auto st = read_part(buf, m, part, done, n); !st) return st;
    done += m;
  }
  return Status::ok();
}

}  // namespace internal

namespace {

// The temporary files in progress, for remove_temporary_files() in a signal handler: fixed
// slots (no allocation), a slot's state 0 free, 1 being filled, 2 live.
constexpr int kTempSlots = 64;
struct TempSlot {
  std::atomic<int> state{0};
  char path[4096];
};
TempSlot g_temps[kTempSlots];

void track_temp(const std::string& p) noexcept {
  if (p.size() >= sizeof(TempSlot::path)) return;
  for (TempSlot& s : g_temps) {
    int expect = 0;
    if (!s.state.compare_exchange_strong(expect, 1, std::memory_order_acq_rel)) continue;
    std::memcpy(s.path, p.c_str(), p.size() + 1);
    s.state.store(2, std::memory_order_release);
    return;
  }
}
void untrack_temp(const std::string& p) noexcept {
  for (TempSlot& s : g_temps)
    if (s.state.load(std::memory_order_acquire) == 2 && p == s.path) {
      s.state.store(0, std::memory_order_release);
      return;
    }
}

Status write_error(int err, const std::string& what, const std::string& path) {
  // EFBIG: past the process's file size limit (ulimit -f) or the file system's largest file.
  const Error code = (err == ENOSPC || err == EDQUOT || err == EFBIG) ? Error::no_space : Error::io_write;
  return {code, what + " " + path + ": " + internal::errno_text(err)};
}

}  // namespace

Result<std::string> internal::write_temp_file(const std::string& path, std::span<const uint8_t> bytes) {
  const std::span<const uint8_t> parts[1] = {bytes};
  return write_temp_file(path, std::span<const std::span<const uint8_t>>(parts));
}

namespace {
// The file an output path names. A symbolic link is followed to the file it points to (through
// links in turn, dangling or not), which the rename then replaces, keeping the link: renaming
// over the link itself put the output in its place, so a link to /proc/self/fd/1, /dev/stdout
// among them (run as root), became a regular file while the data never reached the stream.
std::string output_target(const std::string& path) {
  namespace fs = std::filesystem;
  fs::path p(path);
  for (int depth = 0; depth < 40; ++depth) {
    struct stat lst{};
    if (::lstat(p.c_str(), &lst) != 0 || !S_ISLNK(lst.st_mode)) break;
    std::error_code ec;
    const fs::path to = fs::read_symlink(p, ec);
    if (ec) break;
    p = to.is_absolute() ? to : p.parent_path() / to;
  }
  return p.string();
}
}  // namespace

Result<std::string> internal::write_temp_file(const std::string& path,
                                              std::span<const std::span<const uint8_t>> parts) {
  namespace fs = std::filesystem;
  if (path.empty()) return Status{Error::invalid_argument, "empty output path"};
  // Refuse to rename over a device, FIFO or directory (e.g. /dev/full as root, or a link to a
  // pipe's or terminal's /proc/self/fd entry).
  struct stat st{};
  const bool replaces = ::stat(path.c_str(), &st) == 0;
  if (replaces && !S_ISREG(st.st_mode))
    return Status{Error::io_write, "cannot write " + path + (S_ISDIR(st.st_mode) ? ": is a directory" : ": not a regular file")};
  // The temporary goes beside the file a link points to (messages name the path as given).
  const fs::path target(output_target(path));
  fs::path dir = target.parent_path();
  if (dir.empty()) dir = ".";
  static std::atomic<unsigned> counter{0};
  std::string tmp;
  int fd = -1;
  for (int attempt = 0; attempt < 100 && fd < 0; ++attempt) {
    std::string name(1, '.');
    name += target.filename().string();
    name += ".tmp-";
    name += std::to_string(::getpid());
    name += '-';
    name += std::to_string(counter.fetch_add(1));
    tmp = (dir / name).string();
    // O_EXCL + mode 0666 lets the umask decide the final permissions, like a plain create.
    fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd < 0 && errno != EEXIST) return write_error(errno, "cannot create a temporary file for", path);
  }
  if (fd < 0) return Status{Error::io_write, "cannot create a unique temporary file for " + path};
  track_temp(tmp);
  // A file replaced keeps its permissions and, where the owner may set it, its group (as
  // sed -i and editors do): a 0600 volume of patient data must not become world-readable.
  // Before any byte is written; set-id bits are not carried over.
  if (replaces) {
    (void)::fchown(fd, static_cast<uid_t>(-1), st.st_gid);
    (void)::fchmod(fd, st.st_mode & 0777);
  }

  auto fail = [&](int err, const char* what) {
    if (fd >= 0) ::close(fd);
    ::unlink(tmp.c_str());
    untrack_temp(tmp);
    return write_error(err, what, path);
  };
  for (const std::span<const uint8_t> bytes : parts) {
    std::size_t done = 0;
    while (done < bytes.size()) {
      const std::size_t n = std::min<std::size_t>(bytes.size() - done, std::size_t{1} << 30);
      const ssize_t w = ::write(fd, bytes.data() + done, n);
      if (w < 0) {
        if (errno == EINTR) continue;
        return fail(errno, "cannot write");
      }
      if (w == 0) return fail(ENOSPC, "cannot write");
      done += static_cast<std::size_t>(w);
    }
  }
  if (::fsync(fd) != 0) return fail(errno, "cannot fsync");
  const int rc = ::close(fd);
  fd = -1;
  if (rc != 0) return fail(errno, "cannot close");
  return tmp;
}

namespace {
// Best effort: make a rename durable.
void sync_dir_of(const std::string& path) {
  std::filesystem::path dir = std::filesystem::path(path).parent_path();
  if (dir.empty()) dir = ".";
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    (void)::fsync(dfd);
    ::close(dfd);
  }
}
// Renames tmp over `target` (the file `path` names, output_target); messages name `path`.
Status rename_temp(const std::string& tmp, const std::string& target, const std::string& path) {
  if (::rename(tmp.c_str(), target.c_str()) != 0) {
    const int err = errno;
    internal::discard_temp_file(tmp);
    return write_error(err, "cannot rename a temporary file to", path);
  }
  untrack_temp(tmp);
  return Status::ok();
}
}  // namespace

Status internal::commit_temp_file(const std::string& tmp, const std::string& path) {
  const std::string target = output_target(path);
  if (Status st = rename_temp(tmp, target, path); !st) return st;
  sync_dir_of(target);
  return Status::ok();
}

Status internal::commit_temp_pair(const std::string& tmp_data, const std::string& data, const std::string& tmp_head,
                                  const std::string& head) {
  // The two renames back to back with the ending signals held: a Ctrl-C between them left the
  // new data file beside the old header (a header describing other data). The signal arrives
  // once both are renamed (the tools' handler then has no temporary to remove).
  sigset_t hold, old;
  sigemptyset(&hold);
  for (int sig : {SIGINT, SIGTERM, SIGHUP, SIGPIPE, SIGQUIT}) sigaddset(&hold, sig);
  const std::string data_target = output_target(data), head_target = output_target(head);
  const bool held = ::pthread_sigmask(SIG_BLOCK, &hold, &old) == 0;
  Status st = rename_temp(tmp_data, data_target, data);
  if (st) st = rename_temp(tmp_head, head_target, head);
  else discard_temp_file(tmp_head);
  if (held) ::pthread_sigmask(SIG_SETMASK, &old, nullptr);
  if (!st) return st;
  sync_dir_of(head_target);
  if (std::filesystem::path(data_target).parent_path() != std::filesystem::path(head_target).parent_path())
    sync_dir_of(data_target);
  return Status::ok();
}

void internal::discard_temp_file(const std::string& tmp) noexcept {
  ::unlink(tmp.c_str());
  untrack_temp(tmp);
}

void remove_temporary_files() noexcept {
  for (TempSlot& s : g_temps)
    if (s.state.load(std::memory_order_acquire) == 2) ::unlink(s.path);
}

namespace {
void remove_and_end(int sig) {
  remove_temporary_files();
  ::signal(sig, SIG_DFL);
  ::raise(sig);
}
}  // namespace

void remove_temporary_files_on_signals() noexcept {
  for (int sig : {SIGINT, SIGTERM, SIGHUP, SIGPIPE}) ::signal(sig, remove_and_end);
}

Status write_file_atomic(const std::string& path, std::span<const uint8_t> bytes) {
  auto tmp = internal::write_temp_file(path, bytes);
  if (!tmp) return tmp.status();
  return internal::commit_temp_file(tmp.value(), path);
}

Status internal::write_file_atomic(const std::string& path, std::span<const std::span<const uint8_t>> parts) {
  auto tmp = write_temp_file(path, parts);
  if (!tmp) return tmp.status();
  return commit_temp_file(tmp.value(), path);
}

int internal::open_read_nowait(const std::string& path) noexcept {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
  if (fd < 0) return -1;
  const int fl = ::fcntl(fd, F_GETFL);
  if (fl != -1) (void)::fcntl(fd, F_SETFL, fl & ~O_NONBLOCK);
  return fd;
}

Result<int> internal::open_regular_nowait(const std::string& path, uint64_t* size) {
  const int fd = open_read_nowait(path);
  if (fd < 0) return {Error::io_open, "cannot open " + path + ": " + errno_text(errno)};
  struct stat st{};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    return {Error::io_open, "cannot read " + path + ": not a regular file"};
  }
  if (size) *size = static_cast<uint64_t>(st.st_size);
  return fd;
}

Result<std::vector<uint8_t>> read_file(const std::string& path, uint64_t max_bytes) {
  // Not waiting on open: a FIFO with no writer reads as empty at once; a pipe with one (a shell's
  // <(...)) reads to its end.
  const int fd = internal::open_read_nowait(path);
  if (fd < 0) return {Error::io_open, "cannot open " + path + ": " + internal::errno_text(errno)};
  struct stat st{};
  if (::fstat(fd, &st) != 0) {
    const int err = errno;
    ::close(fd);
    return {Error::io_read, "cannot stat " + path + ": " + internal::errno_text(err)};
  }
  if (S_ISDIR(st.st_mode)) {
    ::close(fd);
    return {Error::io_open, "cannot read " + path + ": is a directory"};
  }
  if (S_ISREG(st.st_mode) && static_cast<uint64_t>(st.st_size) > max_bytes) {
    ::close(fd);
    return {Error::limit_exceeded, path + " holds " + std::to_string(st.st_size) +
                                       " bytes, over the limit of " + std::to_string(max_bytes)};
  }
  std::vector<uint8_t> out;
  if (S_ISREG(st.st_mode)) out.reserve(static_cast<std::size_t>(st.st_size));
  uint8_t chunk[1 << 16];
  for (;;) {
    const ssize_t r = ::read(fd, chunk, sizeof chunk);
    if (r < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      ::close(fd);
      return {Error::io_read, "cannot read " + path + ": " + internal::errno_text(err)};
    }
    if (r == 0) break;
    if (out.size() + static_cast<uint64_t>(r) > max_bytes) {
      ::close(fd);
      return {Error::limit_exceeded, path + " is longer than the limit of " + std::to_string(max_bytes) + " bytes"};
    }
    out.insert(out.end(), chunk, chunk + r);
  }
  ::close(fd);
  return out;
}

Result<Volume> read_raw(const std::string& path, SampleType type, std::span<const uint64_t> dims,
                        Endian endian, const VolumeLimits& limits) {
  uint64_t size = 0;
  auto opened = internal::open_regular_nowait(path, &size);
  if (!opened) return opened.status();
  const int fd = opened.value();
  // The dims against the limits (and overflow), then against the file's size, both before the
  // volume is allocated: dims of 65536 x 65536 x 4 f64 for a 1000-byte file said "cannot
  // allocate 137438953472 bytes". A raw file has no header: the dims and type are the
  // caller's, and a file of any other size says they are wrong, whichever way (it was
  // short_data when the file was smaller).
  auto need = volume_byte_size(type, dims, limits);
  if (!need) {
    ::close(fd);
    return need.status();
  }
  if (size != need.value()) {
    ::close(fd);
    return {Error::invalid_argument, path + " holds " + std::to_string(size) + " bytes but " +
                                         std::to_string(need.value() / sample_size(type)) + " " +
                                         sample_type_name(type) + " samples need " + std::to_string(need.value()) +
                                         " (check the dimensions and sample type)"};
  }
  auto vol = Volume::create(type, dims, limits);
  if (!vol) {
    ::close(fd);
    return vol.status();
  }
  Volume& v = vol.value();
  std::size_t done = 0;
  while (done < v.byte_size()) {
    const std::size_t n = std::min<std::size_t>(v.byte_size() - done, std::size_t{1} << 30);
    const ssize_t r = ::read(fd, v.data() + done, n);
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) {
      const int err = r < 0 ? errno : 0;
      ::close(fd);
      if (r == 0)
        return {Error::short_data, path + " ended after " + std::to_string(done) + " of " +
                                       std::to_string(v.byte_size()) + " bytes"};
      return {Error::io_read, "cannot read " + path + ": " + internal::errno_text(err)};
    }
    done += static_cast<std::size_t>(r);
  }
  ::close(fd);
  if (endian != internal::host_endian()) internal::byte_swap_samples(v.data(), v.byte_size(), sample_size(type));
  return vol;
}

Status write_raw(const Volume& v, const std::string& path, Endian endian) {
  if (v.rank() == 0) return {Error::invalid_argument, "cannot write an empty volume"};
  if (endian == internal::host_endian())
    return write_file_atomic(path, std::span<const uint8_t>(v.data(), v.byte_size()));
  const auto bytes = internal::samples_in_order(v, endian);
  return write_file_atomic(path, bytes);
}

bool format_keeps_frame(const Volume& v, VolumeFormat format) noexcept {
  if (!v.frame()) return true;
  switch (format) {
    case VolumeFormat::nrrd: return true;
    case VolumeFormat::nifti: return internal::nifti_keeps_frame(v);
    case VolumeFormat::metaimage: return internal::metaimage_keeps_frame(v);
    default: return false;
  }
}

VolumeFormat volume_format_of(const std::string& path) noexcept {
  std::string name;
  try {
    name = std::filesystem::path(path).filename().string();
  } catch (...) {
    return VolumeFormat::unknown;
  }
  name = internal::lower(name);
  auto ends = [&](std::string_view s) { return name.size() > s.size() && name.ends_with(s); };
  if (ends(".nhdr") || ends(".nrrd")) return VolumeFormat::nrrd;
  if (ends(".nii") || ends(".nii.gz") || ends(".hdr") || ends(".hdr.gz")) return VolumeFormat::nifti;
  if (ends(".mha") || ends(".mhd")) return VolumeFormat::metaimage;
  if (ends(".tif") || ends(".tiff")) return VolumeFormat::tiff;
  if (ends(".raw")) return VolumeFormat::raw;
  return VolumeFormat::unknown;
}

Result<Volume> read_volume(const std::string& path, const VolumeLimits& limits) {
  switch (volume_format_of(path)) {
    case VolumeFormat::nrrd: return read_nrrd(path, limits);
    case VolumeFormat::nifti: return read_nifti(path, limits);
    case VolumeFormat::metaimage: return read_metaimage(path, limits);
    case VolumeFormat::tiff: return read_tiff(path, limits);
    default: break;
  }
  return {Error::unsupported, "cannot tell the format of " + path +
                                  " from its name (expected .nhdr, .nrrd, .nii, .nii.gz, .hdr, .mha, .mhd, .tif or .tiff; use "
                                  "read_raw for headerless data)"};
}

}  // namespace mdt
