// Private helpers shared by io.cpp and nrrd.cpp: byte order, gzip streams, two-step writes.
#pragma once

#include <cstdint>
#include <cstdio>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "mdt/error.hpp"
#include "mdt/io.hpp"
#include "mdt/volume.hpp"

namespace mdt::internal {

Endian host_endian() noexcept;

// Reverses the bytes of each `width`-byte sample in place (width 1: no-op).
void byte_swap_samples(uint8_t* data, std::size_t bytes, std::size_t width) noexcept;

// Whether an axis of this AxisInfo::kind is spatial where no space direction says: kind
// "space", "domain" or none (NIfTI's and TIFF's writers, mdt::axis_is_spatial).
inline bool spatial_kind(const std::string& kind) noexcept {
  return kind.empty() || kind == "space" || kind == "domain";
}

// format_keeps_frame for NIfTI and MetaImage (the writers' own test of the frame).
bool nifti_keeps_frame(const Volume& v) noexcept;
bool metaimage_keeps_frame(const Volume& v) noexcept;

// A gzip stream (RFC 1952) of `in`.
Result<std::vector<uint8_t>> gzip_bytes(std::span<const uint8_t> in);
// The same over the concatenation of parts (a header, then the samples), without copying them.
Result<std::vector<uint8_t>> gzip_bytes(std::span<const std::span<const uint8_t>> parts);

// The volume's samples in the requested byte order (a copy).
std::vector<uint8_t> samples_in_order(const Volume& v, Endian endian);
// The volume's samples little-endian without a copy on a little-endian host (else a swapped
// copy in `scratch`): for writers that would otherwise hold the volume three times.
std::span<const uint8_t> samples_little_endian(const Volume& v, std::vector<uint8_t>& scratch);

// "message (strerror)" for errno `err`.
std::string errno_text(int err);

// open(path, O_RDONLY) that never waits: a FIFO without a writer (or a device that blocks on
// open) returns at once, for the caller's regular-file check to reject. O_NONBLOCK is
// cleared again on what was opened. -1 with errno on failure.
int open_read_nowait(const std::string& path) noexcept;

// open_read_nowait, then the regular-file check: the descriptor, or io_open naming `path`
// ("cannot open P: reason" or "cannot read P: not a regular file"); its size in *size if given.
Result<int> open_regular_nowait(const std::string& path, uint64_t* size = nullptr);

// A stdio stream closed on destruction, opened by open_regular_file: open_regular_nowait, then
// fdopen (io_open naming `path` on failure).
struct FileCloser {
  void operator()(std::FILE* f) const noexcept { std::fclose(f); }
};
using File = std::unique_ptr<std::FILE, FileCloser>;
Result<File> open_regular_file(const std::string& path);

// A file read through zlib's gz interface, which also reads an uncompressed file as it is
// (gzip is recognised by its magic, not by the name). Opened like a data file (regular files
// only, never waiting on a FIFO). `what` names it in messages.
class GzReader {
 public:
  static Result<GzReader> open(const std::string& path, const std::string& what);
  GzReader(GzReader&& o) noexcept;
  GzReader& operator=(GzReader&&) = delete;
  GzReader(const GzReader&) = delete;
  ~GzReader();
  // Exactly n bytes into dst: short_data when the (decompressed) file ends first, naming
  // `part` ("the header", "the samples") and how many bytes there were; corrupt_data for a
  // damaged gzip stream; io_read on a read error.
  Status read(uint8_t* dst, uint64_t n, const std::string& part) { return read_part(dst, n, part, 0, n); }
  Status skip(uint64_t n, const std::string& part);  // reads and drops n bytes
  // The bytes left in a file that is not gzip data (zlib reads it as it is), to check a
  // declared size before allocating for it; nullopt for gzip data (its size is unknown).
  std::optional<uint64_t> plain_bytes_left() const;

 private:
  GzReader(void* gz, std::string what, uint64_t file_size) : gz_(gz), what_(std::move(what)), file_size_(file_size) {}
  // read() of bytes [before, before + n) of a part of `total` bytes (skip's chunks): a short
  // part says how many of the total were there.
  Status read_part(uint8_t* dst, uint64_t n, const std::string& part, uint64_t before, uint64_t total);
  void* gz_ = nullptr;  // gzFile
  std::string what_;
  uint64_t file_size_ = 0;
};

// write_file_atomic in two steps, so that a writer of two files (a detached NRRD header and
// its data) can write both before replacing either. write_temp_file: the same checks on
// `path`, then the bytes in a new fsynced temporary file beside it (removed on failure);
// returns its name. commit_temp_file: renames it over `path` (removing it on failure).
Result<std::string> write_temp_file(const std::string& path, std::span<const uint8_t> bytes);
// The same for a file made of parts written one after the other (a header, then the samples),
// so that a writer need not first copy a whole volume into one buffer.
Result<std::string> write_temp_file(const std::string& path, std::span<const std::span<const uint8_t>> parts);
Status write_file_atomic(const std::string& path, std::span<const std::span<const uint8_t>> parts);
Status commit_temp_file(const std::string& tmp, const std::string& path);
// Commits a data file and then its header (a detached NRRD or MetaImage pair) with SIGINT,
// SIGTERM, SIGHUP, SIGPIPE and SIGQUIT held between the two renames, so that a signal cannot
// leave the new data beside the old header. On failure the temporaries not yet renamed are
// removed. (A power cut or SIGKILL between the renames still can.)
Status commit_temp_pair(const std::string& tmp_data, const std::string& data, const std::string& tmp_head,
                        const std::string& head);
// Removes a temporary file of write_temp_file that will not be committed.
void discard_temp_file(const std::string& tmp) noexcept;

}  // namespace mdt::internal
