// Reading and writing volumes: NRRD (detached .nhdr + data file, attached .nrrd; raw and
// gzip encodings; either endianness) and headerless raw. Also the atomic file writer used
// by every tool: nothing is ever left half-written.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "mdt/error.hpp"
#include "mdt/volume.hpp"

namespace mdt {

enum class Endian : uint8_t { little = 0, big = 1 };

// Reads a .nhdr (with its detached data file) or an attached .nrrd. Errors: io_open,
// parse_error (malformed header line, named), unsupported (encoding other than raw/gzip,
// a type we do not keep), short_data (data file shorter than declared), limit_exceeded.
// 'spacings' give Volume::spacing(); 'space' (or 'space dimension'), 'space directions' and
// 'space origin' give Volume::frame(), and each spatial axis' spacing is its direction's
// length; 'kinds', 'labels', 'units' and 'centerings' give Volume::axes(), and "key:=value"
// lines Volume::metadata(). write_nrrd writes all of them back the same way.
Result<Volume> read_nrrd(const std::string& path, const VolumeLimits& limits = {});

// The data file a detached header names ('data file', resolved against the header's
// directory), or "" when the header holds its own data. Reads and checks the header only,
// with the errors of read_nrrd; multi-file forms (LIST, format strings) are unsupported.
Result<std::string> nrrd_data_file(const std::string& path);

struct NrrdWriteOptions {
  bool gzip = false;     // encoding: gzip instead of raw
  bool detached = true;  // .nhdr + .raw beside it; false writes an attached .nrrd
};
// Writes `path` (.nhdr or .nrrd). For a detached header the data file is path with the
// extension replaced by ".raw" (".raw.gz" when gzip). Both files written atomically (data
// first). Samples are always written little-endian, so the bytes do not depend on the host.
Status write_nrrd(const Volume& v, const std::string& path, const NrrdWriteOptions& opt = {});

// Headerless raw samples, x fastest. The file size must equal the declared size exactly.
Result<Volume> read_raw(const std::string& path, SampleType type, std::span<const uint64_t> dims,
                        Endian endian = Endian::little, const VolumeLimits& limits = {});
Status write_raw(const Volume& v, const std::string& path, Endian endian = Endian::little);

// Reads .nhdr/.nrrd by extension. (Raw needs dims and type: use read_raw.)
Result<Volume> read_volume(const std::string& path, const VolumeLimits& limits = {});

// Writes bytes to a temporary file in the target's directory, fsyncs it and renames it over
// `path`. On any failure (unwritable directory: io_write; disk full: no_space) the temporary
// is removed and `path` is untouched. A `path` that exists but is not a regular file (a
// directory, a device such as /dev/full) is refused with io_write and never replaced.
Status write_file_atomic(const std::string& path, std::span<const uint8_t> bytes);

// Reads a whole file. io_open / io_read on failure; limit_exceeded over max_bytes.
Result<std::vector<uint8_t>> read_file(const std::string& path, uint64_t max_bytes = uint64_t{1} << 40);

}  // namespace mdt
