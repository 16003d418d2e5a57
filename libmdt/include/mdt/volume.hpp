// Volume: a k-dimensional regular grid of samples (k = 1..8), kept at native width,
// x (dimension 0) varying fastest, host byte order.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <new>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "mdt/error.hpp"

namespace mdt {

inline constexpr int kMaxDims = 8;

// Sample types. Numeric values are stored in .mdt headers and never change.
enum class SampleType : uint8_t { u8 = 1, i8 = 2, u16 = 3, i16 = 4, u32 = 5, i32 = 6, f32 = 7, f64 = 8 };

std::size_t sample_size(SampleType t) noexcept;        // bytes per sample
bool is_float(SampleType t) noexcept;
const char* sample_type_name(SampleType t) noexcept;   // "u8", "i16", "f32", ...
// Accepts our names and the NRRD spellings teem writes ("uchar", "unsigned char", "short",
// "int16", "float", "double", ...). Returns nullopt for anything else.
std::optional<SampleType> parse_sample_type(std::string_view name) noexcept;
// Smallest and largest representable value of an integer type (for floats: -/+max finite).
double sample_type_min(SampleType t) noexcept;
double sample_type_max(SampleType t) noexcept;

// Default size limits applied when creating or reading volumes.
struct VolumeLimits {
  uint64_t max_samples = uint64_t{1} << 34;   // 16 Gi samples
  uint64_t max_extent = uint64_t{1} << 31;    // per dimension
};

// The bytes Volume::create(type, dims, limits) would allocate, or the error it would give,
// without allocating: for a caller (a reader, a tool) that checks dims before any work.
Result<uint64_t> volume_byte_size(SampleType type, std::span<const uint64_t> dims, const VolumeLimits& limits = {});

// Where the grid lies in physical space: NRRD's "space" (or "space dimension"), "space
// origin" and "space directions". Sample (i_0, ..., i_{k-1}) sits at
// origin + sum_j i_j * directions[j] (axes without a direction do not move it).
struct SpaceFrame {
  std::string space;   // a NRRD space name in full ("left-posterior-superior", "3D-right-handed",
                       // "scanner-xyz-time", ...), or empty when only the dimension is known
  int dimension = 0;   // space dimension s, 1..8
  std::vector<double> origin;                   // s values, or empty when none was given
  std::vector<std::vector<double>> directions;  // one per volume axis: s values, or empty for
                                                // an axis that is not spatial (time, ...)
  // NRRD's "measurement frame" (the frame of vector or tensor sample values, e.g. diffusion
  // gradients): empty, or s vectors of s finite values.
  std::vector<std::vector<double>> measurement_frame;
  // NRRD's "space units": empty, or s strings ("mm", ...; an empty string: not given).
  std::vector<std::string> units;
  bool operator==(const SpaceFrame&) const = default;
};

// The length of a direction vector (the spacing along its axis): sqrt of the sum of squares,
// summed in order, in double.
double direction_length(std::span<const double> d) noexcept;
// The full NRRD name and space dimension of a space name or its abbreviation ("LPS", "RAS",
// "left-posterior-superior", "3D-left-handed-time", ...; case-insensitive); nullopt if unknown.
std::optional<std::pair<std::string, int>> canonical_space(std::string_view name);
// invalid_argument unless the frame fits a volume of this rank: 1 <= dimension <= 8, space
// empty or a known name of that dimension, origin empty or of s finite values, one direction
// entry per axis, each empty or of s finite values, not all zero, and at least one direction;
// units empty or s strings without line breaks or NUL.
Status check_space_frame(const SpaceFrame& f, int rank);

// Per-axis descriptions (NRRD's "kinds", "labels", "units", "centerings", "axis mins",
// "thicknesses"); empty = not given.
struct AxisInfo {
  std::string kind;    // "domain", "space", "time", "list", "RGB-color", ... (one word)
  std::string label;   // free text
  std::string unit;    // free text ("mm", "s", ...)
  std::string center;  // "cell" or "node"
  // Position of the axis' first sample (NRRD "axis mins"; for axes without a space direction).
  // A region decode moves it to the region's first sample: min + lo * spacing.
  std::optional<double> min;
  std::optional<double> thickness;  // slice thickness (NRRD "thicknesses")
  bool operator==(const AxisInfo&) const = default;
};
// invalid_argument unless `axes` is empty or has one entry per axis, with no line break or
// NUL in any string, no white space in kinds, centers empty, "cell" or "node", and every
// given min and thickness finite.
Status check_axis_info(const std::vector<AxisInfo>& axes, int rank);

// What the sample values are (NRRD's "sample units", "content", "old min", "old max");
// empty = not given.
struct SampleInfo {
  std::string units;    // free text ("HU", "mm^2/s", ...)
  std::string content;  // free text: what the volume shows or how it was made
  // The range the values had before a quantization (finite; old_min <= old_max when both).
  std::optional<double> old_min, old_max;
  bool empty() const noexcept { return units.empty() && content.empty() && !old_min && !old_max; }
  bool operator==(const SampleInfo&) const = default;
};
// invalid_argument unless no string holds a line break or NUL, the old range is finite and
// old_min <= old_max when both are given.
Status check_sample_info(const SampleInfo& s);

// invalid_argument naming the first bad entry of Volume::metadata() (see there).
Status check_metadata(const std::vector<std::pair<std::string, std::string>>& m);

namespace detail {
// Zeroed storage from calloc, whose value-initialisation is a no-op: a large volume's pages are
// taken from the system untouched (calloc skips the memset of fresh pages) and cost memory only
// once written, so a hostile header declaring gigabytes of gzip data costs next to nothing
// before the data run out. Byte types only (calloc's zeros are their value-initialisation).
template <class T>
struct ZeroedAllocator {
  using value_type = T;
  ZeroedAllocator() noexcept = default;
  template <class U> ZeroedAllocator(const ZeroedAllocator<U>&) noexcept {}
  T* allocate(std::size_t n) {
    void* p = std::calloc(n, sizeof(T));
    if (p == nullptr) throw std::bad_alloc();
    return static_cast<T*>(p);
  }
  void deallocate(T* p, std::size_t) noexcept { std::free(p); }
  template <class U, class... A> void construct(U* p, A&&... a) {
    if constexpr (sizeof...(A) != 0) ::new (static_cast<void*>(p)) U(std::forward<A>(a)...);
  }
  friend bool operator==(const ZeroedAllocator&, const ZeroedAllocator&) noexcept { return true; }
};
}  // namespace detail

class Volume {
 public:
  Volume() = default;
  Volume(const Volume&) = default;
  Volume& operator=(const Volume&) = default;
  // A moved-from volume is empty, as a default one (rank 0, no samples): the defaulted moves
  // left its sample count behind with no storage, and compute_stats or check_finite on it read
  // past the end (Result<Volume>::value() && moves out so).
  Volume(Volume&& o) noexcept { take(o); }
  Volume& operator=(Volume&& o) noexcept {
    if (this != &o) take(o);
    return *this;
  }

  // A zero-filled volume. Fails with invalid_argument for k outside 1..8 or a zero extent,
  // size_overflow if the sample count or byte size overflows, limit_exceeded over `limits`.
  static Result<Volume> create(SampleType type, std::span<const uint64_t> dims,
                               const VolumeLimits& limits = {});

  int rank() const noexcept { return static_cast<int>(dims_.size()); }
  const std::vector<uint64_t>& dims() const noexcept { return dims_; }
  uint64_t dim(int j) const noexcept { return dims_[static_cast<std::size_t>(j)]; }
  uint64_t sample_count() const noexcept { return count_; }
  std::size_t byte_size() const noexcept { return bytes_.size(); }
  SampleType type() const noexcept { return type_; }

  // Physical spacing per axis (defaults to 1). Size equals rank(); every value is positive
  // and finite.
  const std::vector<double>& spacing() const noexcept { return spacing_; }
  // Replaces the spacing, or fails with invalid_argument (naming the count or the first bad
  // value) and keeps the old one: `s` needs rank() values, each positive and finite. Nothing
  // is replaced by 1: a reader of a header without spacings decides what it stores.
  Status set_spacing(std::vector<double> s);
  // Placement in physical space, when known (read from NRRD space fields, kept in .mdt
  // files). The caller keeps spacing() consistent: the length of each axis' direction.
  const std::optional<SpaceFrame>& frame() const noexcept { return frame_; }
  void set_frame(std::optional<SpaceFrame> f) { frame_ = std::move(f); }
  // Key/value metadata in order (NRRD "key:=value" lines: modality, DWI gradients, ...),
  // kept in .mdt files. Keys are nonempty; neither keys nor values hold '\n', '\r' or NUL,
  // and keys do not hold ":=" (check_metadata).
  const std::vector<std::pair<std::string, std::string>>& metadata() const noexcept { return metadata_; }
  void set_metadata(std::vector<std::pair<std::string, std::string>> m) { metadata_ = std::move(m); }
  // Per-axis descriptions, empty or one per axis (check_axis_info), kept in .mdt files.
  const std::vector<AxisInfo>& axes() const noexcept { return axes_; }
  void set_axes(std::vector<AxisInfo> a) { axes_ = std::move(a); }
  // What the samples are (check_sample_info), kept in .mdt files and by every decode.
  const SampleInfo& sample_info() const noexcept { return sample_info_; }
  void set_sample_info(SampleInfo s) { sample_info_ = std::move(s); }

  uint8_t* data() noexcept { return bytes_.data(); }
  const uint8_t* data() const noexcept { return bytes_.data(); }
  template <class T> T* as() noexcept { return reinterpret_cast<T*>(bytes_.data()); }
  template <class T> const T* as() const noexcept { return reinterpret_cast<const T*>(bytes_.data()); }

  // Sample at linear index i as double (exact for every type but u32/i32 > 2^53: none).
  // Precondition of get and set: i < sample_count(), unchecked (as std::vector's operator[]).
  double get(uint64_t i) const noexcept;
  // Stores v rounded to nearest (ties away from zero) and clamped to the type's range for
  // integer types (NaN stores 0); converted for float types.
  void set(uint64_t i, double v) noexcept;

  // Linear index of a k-D coordinate (x fastest).
  uint64_t index(std::span<const uint64_t> coord) const noexcept;

 private:
  void take(Volume& o) noexcept {  // each member moved out, o's left as a default volume's
    type_ = std::exchange(o.type_, SampleType::u8);
    dims_ = std::exchange(o.dims_, {});
    spacing_ = std::exchange(o.spacing_, {});
    frame_ = std::exchange(o.frame_, std::nullopt);
    metadata_ = std::exchange(o.metadata_, {});
    axes_ = std::exchange(o.axes_, {});
    sample_info_ = std::exchange(o.sample_info_, {});
    count_ = std::exchange(o.count_, 0);
    bytes_ = std::exchange(o.bytes_, {});
  }

  SampleType type_ = SampleType::u8;
  std::vector<uint64_t> dims_;
  std::vector<double> spacing_;
  std::optional<SpaceFrame> frame_;
  std::vector<std::pair<std::string, std::string>> metadata_;
  std::vector<AxisInfo> axes_;
  SampleInfo sample_info_;
  uint64_t count_ = 0;
  std::vector<uint8_t, detail::ZeroedAllocator<uint8_t>> bytes_;
};

// Population statistics over all samples, computed in one stable pass: 8- and 16-bit
// integers from exact integer sums of the samples shifted by the first one (mean and
// stddev rounded once); other types by blockwise two-pass moments merged pairwise in long
// double (no naive sum of squares): within a few ulps of the exact value.
struct VolumeStats {
  double min = 0, max = 0, mean = 0, stddev = 0;  // stddev: population (ddof = 0)
  uint64_t count = 0;
};
VolumeStats compute_stats(const Volume& v) noexcept;

// non_finite_sample naming the first NaN/Inf sample by index and coordinate, e.g.
// "non_finite_sample: sample 1234 at (2, 18, 0) is NaN". Integer volumes always pass.
Status check_finite(const Volume& v);

}  // namespace mdt
