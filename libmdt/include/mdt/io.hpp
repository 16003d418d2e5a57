// Reading and writing volumes: NRRD (detached .nhdr + data file, attached .nrrd; raw and
// gzip encodings; either endianness), NIfTI-1 and -2, MetaImage and headerless raw. Also the atomic file writer used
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
// Data past what 'sizes' needs is not read and is no error (a data file holding one more time
// step than sizes say reads as the steps it declares), as NRRD readers generally do; read_raw,
// which has no header, refuses a file of the wrong size instead.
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
// invalid_argument for what read_nrrd could not give back: a metadata key starting with '#'
// (a comment line to NRRD) or a header line of 65535 bytes or more (a long value or content).
Status write_nrrd(const Volume& v, const std::string& path, const NrrdWriteOptions& opt = {});

// NIfTI-1 and NIfTI-2 (.nii, .nii.gz; a .hdr + .img pair, either gzipped): scalar u8, i8,
// u16, i16, u32, i32, f32 and f64 samples, either byte order, 1-7 axes (trailing extents of
// 1 past the third axis are dropped). The sform (else the qform; sform_code or qform_code >
// 0, any code: 5, a template space, and later ones too) gives Volume::frame() in
// "right-anterior-superior" space for the first three axes, and their spacings; otherwise
// pixdim gives the spacing (0 reads as 1). Axes 0-2 get kind "space", axis 3 kind "time";
// xyzt_units give the units, descrip SampleInfo::content. Metadata (the samples are kept as
// stored): "nifti.scl_slope" and "nifti.scl_inter" for a non-trivial scaling (a valid slope
// beside a non-finite intercept: intercept 0, as nifti1_io reads it), "nifti.intent_code",
// "nifti.intent_p1".."p3" (those not 0), "nifti.intent_name", "nifti.xform_code" (the code of
// the transform read when it is not 1, the scanner's: 2 aligned, 3 Talairach, 4 MNI-152, 5
// template), "nifti.cal_min" and "nifti.cal_max", "nifti.toffset" (of a file without a time
// axis: a series' toffset is its time axis' AxisInfo::min, which region decodes move and
// write_nifti writes back), "nifti.aux_file"; reals
// with 9 significant digits from NIfTI-1 (a float exactly), the shortest exact text from
// NIfTI-2. Extensions are skipped. Errors: io_open, parse_error (not NIfTI: bad sizeof_hdr or
// magic), unsupported (complex, RGB or 64-bit integer datatypes), corrupt_data (bad dim,
// bitpix, vox_offset, transform, a negative xform code), short_data, limit_exceeded.
Result<Volume> read_nifti(const std::string& path, const VolumeLimits& limits = {});
// Writes a single-file NIfTI (.nii, or gzipped .nii.gz by the name): NIfTI-1, or NIfTI-2
// when an extent exceeds 32767; little-endian, no extensions. NIfTI's dim[1..3] are space and
// dim[4] time: the spatial axes (those with a space direction; without a frame, of kind
// "space", "domain" or none) come first, and fewer than three of them before another axis are
// padded with extents of 1 (x, y, t is written as x, y, 1, t; the samples do not move). A 3-D
// RAS or LPS frame of those axes is written, converted to RAS, as the sform (sform_code 1, or
// "nifti.xform_code") and also as the qform (a missing third direction is the unit normal of
// the others; a sheared frame's qform is its nearest rotation, as nifti1_io writes it); other frames are not expressible
// (nifti_keeps_frame) and only the spacings (pixdim) are kept. Metadata keys of read_nifti are
// written back. Errors: invalid_argument (another name), unsupported (more than 7 axes with
// the padding; a spatial axis after a non-spatial one, as in a DWI NRRD with its gradient axis
// first, which NIfTI cannot hold without moving samples: write NRRD), and those of
// write_file_atomic.
Status write_nifti(const Volume& v, const std::string& path);

// MetaImage (ITK MetaIO: .mha with ElementDataFile = LOCAL, .mhd naming a data file beside
// it; HeaderSize honoured as MetaIO does, for LOCAL data too: the byte of the file where the
// data start, -1 = the data end the file): ElementType MET_UCHAR, MET_CHAR,
// MET_USHORT, MET_SHORT, MET_UINT, MET_INT, MET_FLOAT, MET_DOUBLE, one channel, binary,
// either byte order, raw or zlib CompressedData. Offset and TransformMatrix (row j: axis j's
// direction; aliases Origin, Position, Rotation, Orientation) with ElementSpacing (without
// it, ElementSize, as MetaIO) give
// Volume::frame() (3-D: "left-posterior-superior", ITK's world space; otherwise an unnamed
// space of the volume's rank); fields it does not interpret (Modality, Comment, ...) become
// metadata, but for the derived ones it drops (CompressedDataSize, ElementMin, ElementMax,
// CenterOfRotation, AnatomicalOrientation). Errors: io_open, parse_error (malformed or missing field, named with its line),
// unsupported (LIST or numbered data files, ASCII data, other element types, several
// channels), corrupt_data (damaged compressed data), short_data, limit_exceeded.
Result<Volume> read_metaimage(const std::string& path, const VolumeLimits& limits = {});
// The data file a .mhd header names (resolved against its directory), or "" for LOCAL data.
Result<std::string> metaimage_data_file(const std::string& path);

struct MetaImageWriteOptions {
  bool compress = false;  // CompressedData = True (zlib)
};
// Writes .mha (data inside) or .mhd with its data beside it (name.raw, or name.zraw when
// compressed), little-endian, both files atomically (data first). A frame whose space has
// the volume's rank and gives every axis a direction is written as Offset and
// TransformMatrix (3-D RAS converted to LPS); otherwise only ElementSpacing. Metadata whose
// keys are plain words (letters, digits, '_', '.', '-') are written as fields.
Status write_metaimage(const Volume& v, const std::string& path, const MetaImageWriteOptions& opt = {});

// TIFF stacks (.tif, .tiff; libtiff: any compression it decodes, strips or tiles, either
// byte order, BigTIFF): every page one z slice of the same size, one sample per pixel of 8-,
// 16- or 32-bit integers or 32- or 64-bit floats. One page is a 2-D volume; an ImageJ
// hyperstack description with frames=F > 1 (and one channel) makes x, y, z, t. Spacing: 1 /
// XResolution and 1 / YResolution, ImageJ's spacing= (z) and finterval= (t); the unit
// (ImageJ's unit=, else the ResolutionUnit) is the spatial axes' AxisInfo::unit, ImageJ's
// tunit= the time axis'. Placement
// in space is not part of TIFF. The Orientation tag is not applied (the samples stay in stored
// order, as ImageJ and tifffile read them); a value other than 1 becomes the metadata entry
// "tiff.orientation", which write_tiff writes back. libtiff's messages are never printed: its first error is
// part of ours. Errors: io_open, parse_error (not TIFF), unsupported (RGB or multi-channel
// pages, other sample formats, pages of different sizes), corrupt_data, short_data,
// limit_exceeded.
Result<Volume> read_tiff(const std::string& path, const VolumeLimits& limits = {});
struct TiffWriteOptions {
  bool deflate = false;  // Compression = Adobe Deflate (else none)
};
// Writes a 2-D, 3-D (pages along z) or 4-D (an ImageJ hyperstack, frames along t) volume as
// a TIFF stack (BigTIFF past 4 GB) with an ImageJ description giving the shape, z spacing and
// unit, atomically. read_tiff gives back the samples exactly, but not always the same shape or
// spacing: trailing axes of extent 1 are dropped (x, y, 1 reads as x, y; x, y, z, 1 as x, y, z),
// and the x and y spacings pass through TIFF's resolution tags, which libtiff takes as
// float32 (1.5 reads as 1.4999999552965178). With axis descriptions the axes must be x, y
// (and z) spatial (kind space, domain or none), then at most one other, written as frames
// with its unit as tunit=: a 2-D + time volume (x, y, t) is frames of one slice and reads
// back as x, y, 1, t. Errors: unsupported (1 or more than 4 axes, or axes in another order,
// such as a list axis first, in 3-D and 4-D: NRRD keeps any order), those of
// write_file_atomic.
Status write_tiff(const Volume& v, const std::string& path, const TiffWriteOptions& opt = {});

// Headerless raw samples, x fastest. The file size must equal the declared size exactly: a
// file of any other size, smaller or larger, is invalid_argument (the dims or type are wrong).
Result<Volume> read_raw(const std::string& path, SampleType type, std::span<const uint64_t> dims,
                        Endian endian = Endian::little, const VolumeLimits& limits = {});
Status write_raw(const Volume& v, const std::string& path, Endian endian = Endian::little);

// Volume file formats, told by the file name (case-insensitive).
enum class VolumeFormat : uint8_t {
  unknown = 0,
  nrrd,       // .nhdr, .nrrd
  nifti,      // .nii, .nii.gz, .hdr (+ .img)
  metaimage,  // .mha, .mhd
  tiff,       // .tif, .tiff
  raw,        // .raw (headerless: needs dims and type)
};
VolumeFormat volume_format_of(const std::string& path) noexcept;

// Whether a write in `format` keeps v's space frame (true for a volume without one). NRRD keeps
// any frame; NIfTI a 3-D RAS or LPS frame of its one to three spatial axes, which come first;
// MetaImage a frame of every axis in a space of the volume's rank (3-D: RAS or LPS); TIFF and
// raw none. Where it is false the writer keeps only the spacings: a tool can say so.
bool format_keeps_frame(const Volume& v, VolumeFormat format) noexcept;

// Reads a NRRD, NIfTI, MetaImage or TIFF file by its name. (Raw needs dims and type: use read_raw.)
Result<Volume> read_volume(const std::string& path, const VolumeLimits& limits = {});

// Writes bytes to a temporary file in the target's directory, fsyncs it and renames it over
// `path`. On any failure (unwritable directory: io_write; disk full: no_space) the temporary
// is removed and `path` is untouched. A `path` that exists but is not a regular file (a
// directory, a device such as /dev/full) is refused with io_write and never replaced. A
// symbolic link is followed: the file it points to (through links in turn; created if
// missing) is replaced, in its own directory, and the link stays.
Status write_file_atomic(const std::string& path, std::span<const uint8_t> bytes);

// Removes the temporary files of every write of this process still in progress (up to 64 at
// a time are tracked; a path over 4095 bytes is not), so that a signal handler can clean up
// before the process ends: async-signal-safe (only unlink(2)), never throws. The outputs
// themselves are untouched: each still holds its old content, or does not exist.
void remove_temporary_files() noexcept;
// For programs (the tools call it first thing): SIGINT, SIGTERM, SIGHUP and SIGPIPE, ending
// the process as by default (status 128 + N), call remove_temporary_files() first. A library
// never calls it for you: signal dispositions belong to the program.
void remove_temporary_files_on_signals() noexcept;

// Reads a whole file. io_open / io_read on failure; limit_exceeded over max_bytes.
Result<std::vector<uint8_t>> read_file(const std::string& path, uint64_t max_bytes = uint64_t{1} << 40);

}  // namespace mdt
