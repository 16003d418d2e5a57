// NRRD reader and writer (http://teem.sourceforge.net/nrrd/format.html): the subset a
// scalar volume needs, and its description: placement in space (space, space directions,
// space origin), per-axis kinds, labels, units and centerings, and key:=value lines.
// Detached (.nhdr + data file) and attached (.nrrd) headers, raw and gzip encodings, either
// byte order. Anything else is refused with a named error.
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <tuple>
#include <vector>

#include "internal/text.hpp"
#include "internal/volume_io.hpp"
#include "mdt/io.hpp"
#include "mdt/version.hpp"

namespace mdt {
namespace {

namespace fs = std::filesystem;

constexpr std::size_t kMaxLineBytes = 1 << 16;
constexpr std::size_t kMaxHeaderLines = 1 << 16;

using internal::File;
using internal::lower;
using internal::shortest;
using internal::split_ws;
using internal::trim;

// Opens a NRRD header (or attached-data .nrrd) for reading. Like a data file, it must be a
// regular file: a FIFO is refused at once rather than waited on.
Result<File> open_header(const std::string& path) { return internal::open_regular_file(path); }

// Lower case, runs of white space collapsed to one space: "Unsigned  Char" -> "unsigned char".
std::string normalize(std::string_view s) {
  std::string r;
  for (char c : trim(s)) {
    if (std::isspace(static_cast<unsigned char>(c))) {
      if (!r.empty() && r.back() != ' ') r += ' ';
    } else {
      r += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    }
  }
  return r;
}

template <class T>
bool parse_int(std::string_view s, T& out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  const auto* end = s.data() + s.size();
  const auto r = std::from_chars(s.data(), end, out);
  return r.ec == std::errc() && r.ptr == end && !s.empty();
}

bool parse_double(std::string_view s, double& out) {
  const std::string l = lower(s);
  if (l == "nan") {
    out = std::numeric_limits<double>::quiet_NaN();
    return true;
  }
  const auto* end = s.data() + s.size();
  const auto r = std::from_chars(s.data(), end, out);
  return r.ec == std::errc() && r.ptr == end && !s.empty();
}

Status parse_err(std::size_t line, const std::string& what) {
  return {Error::parse_error, "line " + std::to_string(line) + ": " + what};
}

// NRRD per-axis strings: "x" "y" "z", with \" and \\ escapes inside the quotes.
Status parse_quoted(std::string_view v, std::size_t line, const char* what, std::vector<std::string>& out) {
  std::size_t i = 0;
  while (true) {
    while (i < v.size() && std::isspace(static_cast<unsigned char>(v[i]))) ++i;
    if (i == v.size()) break;
    if (v[i] != '"') return parse_err(line, std::string(what) + ": expected a quoted string");
    std::string t;
    for (++i;; ++i) {
      if (i == v.size()) return parse_err(line, std::string(what) + ": a string has no closing quote");
      if (v[i] == '\\' && i + 1 < v.size()) t += v[++i];
      else if (v[i] == '"') break;
      else t += v[i];
    }
    ++i;
    out.push_back(std::move(t));
  }
  return Status::ok();
}

// NRRD vectors: "(x,y,z)" (white space allowed around the numbers), and with allow_none the
// word "none" for an axis without one. Every value must be finite.
Status parse_vectors(std::string_view v, std::size_t line, const char* what, bool allow_none,
                     std::vector<std::vector<double>>& out) {
  std::size_t i = 0;
  auto skip_ws = [&] { while (i < v.size() && std::isspace(static_cast<unsigned char>(v[i]))) ++i; };
  for (skip_ws(); i < v.size(); skip_ws()) {
    if (v[i] != '(') {
      const std::size_t b = i;
      while (i < v.size() && !std::isspace(static_cast<unsigned char>(v[i]))) ++i;
      const std::string tok = lower(v.substr(b, i - b));
      if (allow_none && tok == "none") {
        out.emplace_back();
        continue;
      }
      return parse_err(line, std::string(what) + ": expected '(' or 'none', got '" + tok.substr(0, 32) + "'");
    }
    const std::size_t close = v.find(')', i);
    if (close == std::string_view::npos) return parse_err(line, std::string(what) + ": a vector has no ')'");
    std::vector<double> vec;
    std::string_view body = v.substr(i + 1, close - i - 1);
    for (std::size_t b = 0;;) {
      const std::size_t comma = body.find(',', b);
      const std::string_view tok = trim(body.substr(b, comma == std::string_view::npos ? std::string_view::npos : comma - b));
      double d = 0;
      if (!parse_double(tok, d)) return parse_err(line, std::string(what) + ": '" + std::string(tok.substr(0, 32)) + "' is not a number");
      if (!std::isfinite(d)) return parse_err(line, std::string(what) + ": '" + std::string(tok.substr(0, 32)) + "' is not finite");
      vec.push_back(d);
      if (comma == std::string_view::npos) break;
      b = comma + 1;
    }
    out.push_back(std::move(vec));
    i = close + 1;
  }
  if (out.empty()) return parse_err(line, std::string(what) + " has no values");
  return Status::ok();
}

enum class Encoding { raw, gzip };

struct Header {
  std::optional<SampleType> type;
  int dimension = 0;
  std::size_t dimension_line = 0;
  std::vector<uint64_t> sizes;
  std::size_t sizes_line = 0;
  std::vector<double> spacings;
  std::size_t spacings_line = 0;
  std::string space;  // canonical name
  int space_dimension = 0;
  std::size_t space_line = 0, space_dimension_line = 0;
  std::vector<std::vector<double>> directions;  // per axis; empty = "none"
  std::vector<double> origin;
  std::size_t directions_line = 0, origin_line = 0;
  std::vector<std::vector<double>> measurement_frame;
  std::size_t measurement_line = 0;
  std::vector<std::pair<std::string, std::string>> key_values;  // "key:=value" lines
  std::vector<std::string> kinds, labels, units, centers;        // per axis; "" = not given
  std::size_t kinds_line = 0, labels_line = 0, units_line = 0, centers_line = 0;
  std::vector<double> axis_mins, thicknesses;  // per axis; NaN = not given
  std::size_t axis_mins_line = 0, thicknesses_line = 0;
  std::vector<std::string> space_units;  // per space axis
  std::size_t space_units_line = 0;
  SampleInfo sample;  // sample units, content, old min / max
  std::size_t sample_units_line = 0, content_line = 0, old_min_line = 0, old_max_line = 0;
  std::optional<Endian> endian;
  std::optional<Encoding> encoding;
  std::string data_file;
  int64_t byte_skip = 0;
  uint64_t line_skip = 0;
  std::size_t type_line = 0, encoding_line = 0, data_file_line = 0, byte_skip_line = 0,
              line_skip_line = 0, endian_line = 0;
  std::string type_text;  // the header's own spelling of the type, for messages
};

// Field names teem knows (nrrdField with its "equivalent" spellings) that carry nothing a
// scalar volume needs here.
bool is_ignored_field(const std::string& f) {
  static constexpr std::string_view kIgnored[] = {
      "number", "block size", "blocksize", "axis maxs", "axismaxs", "min", "max"};
  return std::find(std::begin(kIgnored), std::end(kIgnored), f) != std::end(kIgnored);
}

Status parse_type(std::string_view value, std::size_t line, Header& h) {
  const std::string t = normalize(value);
  static constexpr std::string_view k64[] = {
      "long long", "long long int", "signed long long", "signed long long int", "int64",
      "int64_t", "ulonglong", "unsigned long long", "unsigned long long int", "uint64",
      "uint64_t"};
  if (std::find(std::begin(k64), std::end(k64), t) != std::end(k64))
    return {Error::unsupported, "line " + std::to_string(line) + ": type '" + t +
                                    "' (64-bit integer) is not supported; convert to int32 or double"};
  if (t == "block") return {Error::unsupported, "line " + std::to_string(line) + ": type 'block' is not supported"};
  const auto st = parse_sample_type(t);
  // Only NRRD spellings: our short names ("u8") are not NRRD and are refused here.
  if (!st || t == sample_type_name(*st)) return parse_err(line, "unknown type '" + t + "'");
  h.type = st;
  h.type_line = line;
  h.type_text = t;
  return Status::ok();
}

Status parse_field(const std::string& field, std::string_view value, std::size_t line, Header& h) {
  auto dup = [&](std::size_t seen) { return seen != 0; };
  if (field == "type") {
    if (dup(h.type_line)) return parse_err(line, "duplicate field 'type'");
    return parse_type(value, line, h);
  }
  if (field == "dimension") {
    if (dup(h.dimension_line)) return parse_err(line, "duplicate field 'dimension'");
    int d = 0;
    if (!parse_int(value, d) || d < 1) return parse_err(line, "dimension '" + std::string(value) + "' is not a positive integer");
    if (d > kMaxDims)
      return {Error::unsupported, "line " + std::to_string(line) + ": dimension " + std::to_string(d) +
                                      " exceeds the " + std::to_string(kMaxDims) + " this library supports"};
    h.dimension = d;
    h.dimension_line = line;
    return Status::ok();
  }
  if (field == "sizes") {
    if (dup(h.sizes_line)) return parse_err(line, "duplicate field 'sizes'");
    for (auto tok : split_ws(value)) {
      uint64_t n = 0;
      if (!parse_int(tok, n)) return parse_err(line, "size '" + std::string(tok) + "' is not a non-negative integer");
      if (n == 0) return parse_err(line, "a size of 0 is not allowed");
      h.sizes.push_back(n);
    }
    if (h.sizes.empty()) return parse_err(line, "sizes has no values");
    h.sizes_line = line;
    return Status::ok();
  }
  if (field == "spacings") {
    if (dup(h.spacings_line)) return parse_err(line, "duplicate field 'spacings'");
    for (auto tok : split_ws(value)) {
      double d = 0;
      if (!parse_double(tok, d)) return parse_err(line, "spacing '" + std::string(tok) + "' is not a number");
      // "nan" is NRRD's "unknown" (read as 1); a zero or infinite spacing is no spacing at all
      // (it was replaced by 1 without a word).
      if (d == 0 || std::isinf(d)) return parse_err(line, "spacing '" + std::string(tok) + "' is zero or infinite");
      h.spacings.push_back(d);
    }
    h.spacings_line = line;
    return Status::ok();
  }
  if (field == "endian") {
    if (dup(h.endian_line)) return parse_err(line, "duplicate field 'endian'");
    const std::string e = normalize(value);
    if (e == "little") h.endian = Endian::little;
    else if (e == "big") h.endian = Endian::big;
    else return parse_err(line, "endian '" + e + "' is neither little nor big");
    h.endian_line = line;
    return Status::ok();
  }
  if (field == "encoding") {
    if (dup(h.encoding_line)) return parse_err(line, "duplicate field 'encoding'");
    const std::string e = normalize(value);
    if (e == "raw") h.encoding = Encoding::raw;
    else if (e == "gzip" || e == "gz") h.encoding = Encoding::gzip;
    else if (e == "ascii" || e == "text" || e == "txt" || e == "hex" || e == "bzip2" || e == "bz2" || e == "zrl")
      return {Error::unsupported, "line " + std::to_string(line) + ": encoding '" + e +
                                      "' is not supported (use raw or gzip)"};
    else return parse_err(line, "unknown encoding '" + e + "'");
    h.encoding_line = line;
    return Status::ok();
  }
  if (field == "data file" || field == "datafile") {
    if (dup(h.data_file_line)) return parse_err(line, "duplicate field 'data file'");
    const std::string_view v = trim(value);
    if (v.empty()) return parse_err(line, "data file is empty");
    const auto toks = split_ws(v);
    if (toks[0] == "LIST" || (v.find('%') != std::string_view::npos && toks.size() >= 4))
      return {Error::unsupported, "line " + std::to_string(line) +
                                      ": multi-file data (LIST or a format string) is not supported"};
    h.data_file = std::string(v);
    h.data_file_line = line;
    return Status::ok();
  }
  if (field == "byte skip" || field == "byteskip") {
    if (dup(h.byte_skip_line)) return parse_err(line, "duplicate field 'byte skip'");
    int64_t b = 0;
    if (!parse_int(trim(value), b) || b < -1) return parse_err(line, "byte skip '" + std::string(trim(value)) + "' is not an integer >= -1");
    h.byte_skip = b;
    h.byte_skip_line = line;
    return Status::ok();
  }
  if (field == "line skip" || field == "lineskip") {
    if (dup(h.line_skip_line)) return parse_err(line, "duplicate field 'line skip'");
    uint64_t n = 0;
    if (!parse_int(trim(value), n)) return parse_err(line, "line skip '" + std::string(trim(value)) + "' is not a non-negative integer");
    h.line_skip = n;
    h.line_skip_line = line;
    return Status::ok();
  }
  if (field == "space") {
    if (dup(h.space_line)) return parse_err(line, "duplicate field 'space'");
    const auto c = canonical_space(normalize(value));
    if (!c) return {Error::unsupported, "line " + std::to_string(line) + ": unknown space '" + std::string(value.substr(0, 64)) + "'"};
    h.space = c->first;
    h.space_dimension = c->second;
    h.space_line = line;
    return Status::ok();
  }
  if (field == "space dimension" || field == "spacedimension") {
    if (dup(h.space_dimension_line)) return parse_err(line, "duplicate field 'space dimension'");
    int d = 0;
    if (!parse_int(trim(value), d) || d < 1 || d > kMaxDims)
      return parse_err(line, "space dimension '" + std::string(trim(value)) + "' is not an integer 1..8");
    h.space_dimension = d;
    h.space_dimension_line = line;
    return Status::ok();
  }
  if (field == "space directions" || field == "spacedirections") {
    if (dup(h.directions_line)) return parse_err(line, "duplicate field 'space directions'");
    h.directions_line = line;
    return parse_vectors(value, line, "space directions", true, h.directions);
  }
  if (field == "space origin" || field == "spaceorigin") {
    if (dup(h.origin_line)) return parse_err(line, "duplicate field 'space origin'");
    std::vector<std::vector<double>> o;
    if (auto st = parse_vectors(value, line, "space origin", false, o); !st) return st;
    if (o.size() != 1) return parse_err(line, "space origin has " + std::to_string(o.size()) + " vectors, not one");
    h.origin = std::move(o[0]);
    h.origin_line = line;
    return Status::ok();
  }
  if (field == "measurement frame" || field == "measurementframe") {
    if (dup(h.measurement_line)) return parse_err(line, "duplicate field 'measurement frame'");
    h.measurement_line = line;
    return parse_vectors(value, line, "measurement frame", false, h.measurement_frame);
  }
  if (field == "kinds" || field == "centers" || field == "centerings") {
    const bool kinds = field == "kinds";
    std::size_t& at = kinds ? h.kinds_line : h.centers_line;
    if (dup(at)) return parse_err(line, "duplicate field '" + field + "'");
    at = line;
    std::vector<std::string>& out = kinds ? h.kinds : h.centers;
    for (auto tok : split_ws(value)) {
      std::string t(tok);
      if (t == "???" || t == "none") t.clear();
      if (!kinds) {
        t = lower(t);
        if (!t.empty() && t != "cell" && t != "node") return parse_err(line, "centering '" + t.substr(0, 32) + "' is neither cell nor node");
      }
      out.push_back(std::move(t));
    }
    return Status::ok();
  }
  if (field == "labels" || field == "units") {
    const bool labels = field == "labels";
    std::size_t& at = labels ? h.labels_line : h.units_line;
    if (dup(at)) return parse_err(line, "duplicate field '" + field + "'");
    at = line;
    return parse_quoted(value, line, labels ? "labels" : "units", labels ? h.labels : h.units);
  }
  if (field == "sample units" || field == "sampleunits" || field == "content") {
    const bool units = field != "content";
    std::size_t& at = units ? h.sample_units_line : h.content_line;
    if (dup(at)) return parse_err(line, "duplicate field '" + std::string(units ? "sample units" : "content") + "'");
    at = line;
    if (value.find_first_of(std::string_view("\r\0", 2)) != std::string_view::npos)
      return parse_err(line, std::string(units ? "sample units" : "content") + " holds a carriage return or NUL");
    (units ? h.sample.units : h.sample.content) = std::string(value);
    return Status::ok();
  }
  if (field == "old min" || field == "oldmin" || field == "old max" || field == "oldmax") {
    const bool mn = field == "old min" || field == "oldmin";
    std::size_t& at = mn ? h.old_min_line : h.old_max_line;
    if (dup(at)) return parse_err(line, "duplicate field '" + std::string(mn ? "old min" : "old max") + "'");
    at = line;
    double x = 0;
    if (!parse_double(value, x) || std::isinf(x))
      return parse_err(line, std::string(mn ? "old min" : "old max") + " '" + std::string(value).substr(0, 32) + "' is not a finite number or nan");
    if (!std::isnan(x)) (mn ? h.sample.old_min : h.sample.old_max) = x;
    return Status::ok();
  }
  if (field == "space units" || field == "spaceunits") {
    if (dup(h.space_units_line)) return parse_err(line, "duplicate field 'space units'");
    h.space_units_line = line;
    return parse_quoted(value, line, "space units", h.space_units);
  }
  if (field == "axis mins" || field == "axismins" || field == "thicknesses") {
    const bool mins = field != "thicknesses";
    std::size_t& at = mins ? h.axis_mins_line : h.thicknesses_line;
    if (dup(at)) return parse_err(line, "duplicate field '" + std::string(mins ? "axis mins" : "thicknesses") + "'");
    at = line;
    for (auto tok : split_ws(value)) {
      double x = 0;
      if (!parse_double(tok, x) || std::isinf(x))
        return parse_err(line, std::string(mins ? "axis min" : "thickness") + " '" + std::string(tok).substr(0, 32) + "' is not a finite number or nan");
      (mins ? h.axis_mins : h.thicknesses).push_back(x);
    }
    return Status::ok();
  }
  if (is_ignored_field(field)) return Status::ok();
  return parse_err(line, "unknown field '" + field + "'");
}

// Reads one line (without '\n' or a trailing '\r'). False at end of file with nothing read.
Result<bool> read_line(std::FILE* f, std::string& line, std::size_t line_no, const std::string& path) {
  line.clear();
  int c;
  bool any = false;
  while ((c = std::fgetc(f)) != EOF) {
    any = true;
    if (c == '\n') break;
    if (line.size() >= kMaxLineBytes) {
      // A comment of any length is skipped (the format sets no limit); other lines are kept
      // and so bounded.
      if (line[0] == '#') {
        while ((c = std::fgetc(f)) != EOF && c != '\n') {}
        line = "#";
        if (std::ferror(f)) return {Error::io_read, "cannot read " + path};
        return true;
      }
      return parse_err(line_no, "line is longer than " + std::to_string(kMaxLineBytes) + " bytes");
    }
    line += static_cast<char>(c);
  }
  if (std::ferror(f)) return {Error::io_read, "cannot read " + path};
  if (!line.empty() && line.back() == '\r') line.pop_back();
  return any;
}

Status parse_header(std::FILE* f, const std::string& path, Header& h) {
  std::string line;
  auto first = read_line(f, line, 1, path);
  if (!first) return first.status();
  if (!first.value()) return parse_err(1, "empty file, expected the NRRD magic");
  // A UTF-8 byte-order mark (an editor's) before the magic: name it, it is invisible when quoted.
  if (line.compare(0, 3, "\xEF\xBB\xBF") == 0)
    return parse_err(1, "the file starts with a UTF-8 byte-order mark before '" + line.substr(3, 32) +
                            "' (a NRRD header is ASCII and starts with its magic: remove the mark)");
  if (line.size() != 8 || line.compare(0, 7, "NRRD000") != 0)
    return parse_err(1, "'" + line.substr(0, 32) + "' is not a NRRD magic (NRRD0001..NRRD0005)");
  if (line[7] < '1' || line[7] > '5')
    return {Error::unsupported, "line 1: NRRD version " + line.substr(4) + " is not supported (up to NRRD0005)"};
  for (std::size_t n = 2;; ++n) {
    if (n > kMaxHeaderLines) return parse_err(n, "header has more than " + std::to_string(kMaxHeaderLines) + " lines");
    auto got = read_line(f, line, n, path);
    if (!got) return got.status();
    if (!got.value()) break;     // end of file: a detached header without a blank line
    if (line.empty()) break;     // blank line: end of header (attached data follows)
    if (line[0] == '#') continue;
    // "key:=value" (a key may hold ':' but not ":="), unless a "field: " comes first.
    const std::size_t kv = line.find(":=");
    if (kv != std::string::npos && kv > 0 && line.substr(0, kv).find(": ") == std::string::npos) {
      // A carriage return or NUL inside the line (one ending it is gone already) can be kept
      // neither here nor in an .mdt file: a malformed header, not a usage error later.
      if (line.find_first_of(std::string("\r\0", 2)) != std::string::npos)
        return parse_err(n, "key/value '" + line.substr(0, std::min<std::size_t>(kv, 32)) + "' holds a carriage return or NUL");
      h.key_values.emplace_back(line.substr(0, kv), line.substr(kv + 2));
      continue;
    }
    const std::size_t colon = line.find(':');
    if (colon == std::string::npos) return parse_err(n, "expected 'field: value', got '" + line.substr(0, 64) + "'");
    const std::string field = normalize(std::string_view(line).substr(0, colon));
    const std::string_view value = trim(std::string_view(line).substr(colon + 1));
    if (auto st = parse_field(field, value, n, h); !st) return st;
  }
  // Required fields and their consistency.
  if (!h.type) return parse_err(1, "header has no 'type' field");
  if (h.dimension == 0) return parse_err(1, "header has no 'dimension' field");
  if (h.sizes_line == 0) return parse_err(1, "header has no 'sizes' field");
  if (!h.encoding) return parse_err(1, "header has no 'encoding' field");
  if (h.sizes.size() != static_cast<std::size_t>(h.dimension))
    return parse_err(h.sizes_line, "sizes has " + std::to_string(h.sizes.size()) + " values but dimension is " +
                                       std::to_string(h.dimension));
  if (h.spacings_line != 0 && h.spacings.size() != static_cast<std::size_t>(h.dimension))
    return parse_err(h.spacings_line, "spacings has " + std::to_string(h.spacings.size()) +
                                          " values but dimension is " + std::to_string(h.dimension));
  // Per-axis fields: one value per axis.
  for (auto [count, at, name] : {std::make_tuple(h.kinds.size(), h.kinds_line, "kinds"),
                                  std::make_tuple(h.labels.size(), h.labels_line, "labels"),
                                  std::make_tuple(h.units.size(), h.units_line, "units"),
                                  std::make_tuple(h.centers.size(), h.centers_line, "centerings"),
                                  std::make_tuple(h.axis_mins.size(), h.axis_mins_line, "axis mins"),
                                  std::make_tuple(h.thicknesses.size(), h.thicknesses_line, "thicknesses")})
    if (at != 0 && count != static_cast<std::size_t>(h.dimension))
      return parse_err(at, std::string(name) + " has " + std::to_string(count) + " values but dimension is " +
                               std::to_string(h.dimension));
  // Colour and complex axes (NRRD kinds): their samples are channels of one value, not a
  // spatial axis; modelled as one they would mix the channels in every node and bound.
  for (std::size_t j = 0; j < h.kinds.size(); ++j) {
    const std::string k = lower(h.kinds[j]);
    if (k == "complex" || k == "3-color" || k == "rgb-color" || k == "hsv-color" || k == "xyz-color" ||
        k == "4-color" || k == "rgba-color")
      return {Error::unsupported, "line " + std::to_string(h.kinds_line) + ": axis " + std::to_string(j) + " has kind '" +
                                      h.kinds[j] + "': colour and complex samples are not a scalar volume (split the "
                                                   "channels into files of their own, e.g. with unu slice)"};
  }
  // The space fields (NRRD: 'space' or 'space dimension' first, then per-axis directions).
  if (h.space_line != 0 && h.space_dimension_line != 0)
    return parse_err(h.space_dimension_line, "'space' and 'space dimension' are both given");
  std::size_t space_at = std::max(h.space_line, h.space_dimension_line);
  if (space_at == 0 && h.directions_line != 0) {
    // No 'space' or 'space dimension' (teem requires one): the vectors' length is the dimension.
    for (const auto& d : h.directions)
      if (!d.empty()) { h.space_dimension = static_cast<int>(d.size()); break; }
    if (h.space_dimension < 1 || h.space_dimension > kMaxDims)
      return parse_err(h.directions_line, "space directions have " + std::to_string(h.space_dimension) + " components, not 1..8");
    space_at = h.directions_line;
  }
  if (space_at == 0 && h.origin_line != 0) return parse_err(h.origin_line, "space origin without 'space directions'");
  // Space units without a space (teem refuses them; other writers emit them) have no frame to
  // belong to: they are ignored.
  if (space_at == 0 && h.measurement_line != 0)
    return parse_err(h.measurement_line, "measurement frame without 'space directions'");
  if (space_at != 0) {
    const auto sd = static_cast<std::size_t>(h.space_dimension);
    if (h.directions_line == 0) return parse_err(space_at, "a space is given without 'space directions'");
    if (h.directions.size() != static_cast<std::size_t>(h.dimension))
      return parse_err(h.directions_line, "space directions has " + std::to_string(h.directions.size()) +
                                              " entries but dimension is " + std::to_string(h.dimension));
    bool any = false;
    for (std::size_t j = 0; j < h.directions.size(); ++j) {
      const auto& d = h.directions[j];
      if (d.empty()) continue;
      any = true;
      if (d.size() != sd)
        return parse_err(h.directions_line, "direction of axis " + std::to_string(j) + " has " + std::to_string(d.size()) +
                                                " values but the space dimension is " + std::to_string(sd));
      if (std::all_of(d.begin(), d.end(), [](double x) { return x == 0; }))
        return parse_err(h.directions_line, "direction of axis " + std::to_string(j) + " is zero");
      // Its length is the axis' spacing, which must be finite (Volume::set_spacing).
      if (!std::isfinite(direction_length(d)))
        return parse_err(h.directions_line, "direction of axis " + std::to_string(j) + " is longer than the largest double");
      if (h.spacings_line != 0 && std::isfinite(h.spacings[j]))
        return parse_err(h.spacings_line, "axis " + std::to_string(j) + " has both a spacing and a space direction");
      if (h.axis_mins_line != 0 && !std::isnan(h.axis_mins[j]))  // as teem: the origin places it
        return parse_err(h.axis_mins_line, "axis " + std::to_string(j) + " has both an axis min and a space direction");
    }
    if (!any) return parse_err(h.directions_line, "space directions are all 'none'");
    if (h.space_units_line != 0 && h.space_units.size() != sd)
      return parse_err(h.space_units_line, "space units has " + std::to_string(h.space_units.size()) +
                                               " values but the space dimension is " + std::to_string(sd));
    if (h.origin_line != 0 && h.origin.size() != sd)
      return parse_err(h.origin_line, "space origin has " + std::to_string(h.origin.size()) +
                                          " values but the space dimension is " + std::to_string(sd));
    if (h.measurement_line != 0) {
      if (h.measurement_frame.size() != sd)
        return parse_err(h.measurement_line, "measurement frame has " + std::to_string(h.measurement_frame.size()) +
                                                 " vectors but the space dimension is " + std::to_string(sd));
      for (const auto& m : h.measurement_frame)
        if (m.size() != sd)
          return parse_err(h.measurement_line, "a measurement frame vector has " + std::to_string(m.size()) +
                                                   " values but the space dimension is " + std::to_string(sd));
    }
  }
  if (!h.endian && sample_size(*h.type) > 1)
    return parse_err(h.type_line, "type '" + h.type_text +
                                      "' has more than one byte but the header has no 'endian' field");
  if (h.byte_skip == -1 && *h.encoding != Encoding::raw)
    return {Error::unsupported, "line " + std::to_string(h.byte_skip_line) + ": byte skip -1 needs raw encoding"};
  return Status::ok();
}

Status skip_lines(std::FILE* f, uint64_t n, const std::string& what) {
  for (uint64_t i = 0; i < n; ++i) {
    int c;
    while ((c = std::fgetc(f)) != EOF && c != '\n') {}
    if (c == EOF) {
      if (std::ferror(f)) return {Error::io_read, "cannot read " + what};
      return {Error::short_data, what + " ends after " + std::to_string(i) + " of " + std::to_string(n) +
                                     " skipped lines"};
    }
  }
  return Status::ok();
}

Status skip_bytes(std::FILE* f, uint64_t n, const std::string& what) {
  uint8_t buf[1 << 14];
  uint64_t done = 0;
  while (done < n) {
    const std::size_t want = static_cast<std::size_t>(std::min<uint64_t>(n - done, sizeof buf));
    const std::size_t got = std::fread(buf, 1, want, f);
    done += got;
    if (got < want) {
      if (std::ferror(f)) return {Error::io_read, "cannot read " + what};
      return {Error::short_data, what + " ends after " + std::to_string(done) + " of " + std::to_string(n) +
                                     " skipped bytes"};
    }
  }
  return Status::ok();
}

Status read_raw_data(std::FILE* f, const Header& h, Volume& v, const std::string& what) {
  const uint64_t need = v.byte_size();
  if (h.byte_skip == -1) {
    // The data are the last `need` bytes of the file.
    struct stat st{};
    if (::fstat(::fileno(f), &st) != 0) return {Error::io_read, "cannot stat " + what};
    const auto size = static_cast<uint64_t>(st.st_size);
    const long pos = std::ftell(f);
    const uint64_t here = pos < 0 ? 0 : static_cast<uint64_t>(pos);
    if (size < here || size - here < need)
      return {Error::short_data, what + " holds " + std::to_string(size < here ? 0 : size - here) +
                                     " data bytes but " + std::to_string(need) + " are expected"};
    if (fseeko(f, static_cast<off_t>(size - need), SEEK_SET) != 0) return {Error::io_read, "cannot seek in " + what};
  } else if (auto st = skip_bytes(f, static_cast<uint64_t>(h.byte_skip), what); !st) {
    return st;
  }
  const std::size_t got = std::fread(v.data(), 1, static_cast<std::size_t>(need), f);
  if (got < need) {
    if (std::ferror(f)) return {Error::io_read, "cannot read " + what};
    return {Error::short_data, what + " holds " + std::to_string(got) + " data bytes but " + std::to_string(need) +
                                   " are expected (" + std::to_string(v.sample_count()) + " " +
                                   sample_type_name(v.type()) + " samples)"};
  }
  return Status::ok();
}

// Streams the rest of `f` through inflate: the first byte_skip decompressed bytes are
// discarded (teem applies byte skip to decompressed data), then the volume is filled.
// Concatenated gzip members are followed; bytes after the data are ignored.
Status read_gzip_data(std::FILE* f, const Header& h, Volume& v, const std::string& what) {
  z_stream zs{};
  // 16 + MAX_WBITS: gzip wrapper; +32 instead would also take zlib, which teem never writes.
  if (inflateInit2(&zs, 16 + MAX_WBITS) != Z_OK) return {Error::corrupt_data, "zlib inflateInit2 failed"};
  struct Guard {
    z_stream* z;
    ~Guard() { inflateEnd(z); }
  } guard{&zs};
  const uint64_t skip = static_cast<uint64_t>(h.byte_skip);
  const uint64_t need = v.byte_size();
  uint64_t produced = 0;  // decompressed bytes so far, skipped ones included
  std::vector<uint8_t> in(1 << 16);
  uint8_t discard[1 << 14];
  bool stream_end = false, any_input = false;
  while (produced < skip + need) {
    if (zs.avail_in == 0) {
      const std::size_t got = std::fread(in.data(), 1, in.size(), f);
      if (got == 0) {
        if (std::ferror(f)) return {Error::io_read, "cannot read " + what};
        break;
      }
      any_input = true;
      zs.next_in = in.data();
      zs.avail_in = static_cast<uInt>(got);
    }
    if (stream_end) {
      // Another gzip member may follow; anything else ends the data.
      if (zs.avail_in < 2 && !std::feof(f)) {
        // Rare: refill so that the magic check sees two bytes.
        std::memmove(in.data(), zs.next_in, zs.avail_in);
        const std::size_t got = std::fread(in.data() + zs.avail_in, 1, in.size() - zs.avail_in, f);
        zs.avail_in += static_cast<uInt>(got);
        zs.next_in = in.data();
      }
      if (zs.avail_in < 2 || zs.next_in[0] != 0x1f || zs.next_in[1] != 0x8b) break;
      if (inflateReset(&zs) != Z_OK) return {Error::corrupt_data, "zlib inflateReset failed"};
      stream_end = false;
    }
    uint8_t* out;
    uint64_t room;
    if (produced < skip) {
      out = discard;
      room = std::min<uint64_t>(skip - produced, sizeof discard);
    } else {
      out = v.data() + (produced - skip);
      room = std::min<uint64_t>(skip + need - produced, uint64_t{1} << 30);
    }
    zs.next_out = out;
    zs.avail_out = static_cast<uInt>(room);
    const int rc = inflate(&zs, Z_NO_FLUSH);
    produced += room - zs.avail_out;
    if (rc == Z_STREAM_END) {
      stream_end = true;
    } else if (rc == Z_DATA_ERROR || rc == Z_NEED_DICT) {
      return {Error::corrupt_data, what + ": gzip data is corrupt (" + std::string(zs.msg ? zs.msg : "inflate error") + ")"};
    } else if (rc == Z_MEM_ERROR) {
      return {Error::corrupt_data, what + ": zlib ran out of memory"};
    } else if (rc == Z_BUF_ERROR && zs.avail_in != 0) {
      return {Error::corrupt_data, what + ": gzip stream made no progress"};
    }
  }
  if (!any_input && need > 0) return {Error::short_data, what + " holds no gzip data but " + std::to_string(need) + " bytes are expected"};
  if (produced < skip + need) {
    const uint64_t data = produced > skip ? produced - skip : 0;
    return {Error::short_data, what + " decompresses to " + std::to_string(data) + " data bytes but " +
                                   std::to_string(need) + " are expected" +
                                   (stream_end ? "" : " (the gzip stream is truncated)")};
  }
  return Status::ok();
}

// The data file a header names, relative to the header's directory unless absolute.
std::string data_file_path(const Header& h, const std::string& header_path) {
  fs::path dp(h.data_file);
  if (dp.is_relative()) dp = fs::path(header_path).parent_path() / dp;
  return dp.string();
}

}  // namespace

Result<std::string> nrrd_data_file(const std::string& path) {
  auto opened = open_header(path);
  if (!opened) return opened.status();
  File hf = std::move(opened.value());
  Header h;
  if (auto st = parse_header(hf.get(), path, h); !st) return Status(st.code(), path + ": " + st.message());
  return h.data_file.empty() ? std::string() : data_file_path(h, path);
}

Result<Volume> read_nrrd(const std::string& path, const VolumeLimits& limits) {
  auto opened = open_header(path);
  if (!opened) return opened.status();
  File hf = std::move(opened.value());
  Header h;
  if (auto st = parse_header(hf.get(), path, h); !st) return Status(st.code(), path + ": " + st.message());

  // Bound the bytes skipped (and, for gzip, decompressed and thrown away) like the data.
  const uint64_t max_skip = limits.max_samples > (uint64_t{1} << 60) ? uint64_t{1} << 63 : limits.max_samples * 8;
  if (h.byte_skip > 0 && static_cast<uint64_t>(h.byte_skip) > max_skip)
    return {Error::limit_exceeded, path + ": line " + std::to_string(h.byte_skip_line) + ": byte skip " +
                                       std::to_string(h.byte_skip) + " exceeds the limit of " + std::to_string(max_skip)};
  File df;
  std::FILE* f = hf.get();
  std::string what = path;
  if (!h.data_file.empty()) {
    what = data_file_path(h, path);
    // A header is untrusted: it must not point the reader at a FIFO or device that blocks,
    // on open (hence no waiting there) or on read.
    const int fd = internal::open_read_nowait(what);
    if (fd < 0) return {Error::io_open, "cannot open data file " + what + " named by " + path + ": " + internal::errno_text(errno)};
    struct stat st{};
    if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
      ::close(fd);
      return {Error::io_open, "data file " + what + " named by " + path + " is not a regular file"};
    }
    df.reset(::fdopen(fd, "rb"));
    if (!df) {
      const int err = errno;
      ::close(fd);
      return {Error::io_open, "cannot open data file " + what + " named by " + path + ": " + internal::errno_text(err)};
    }
    f = df.get();
  }
  if (auto st = skip_lines(f, h.line_skip, what); !st) return st;
  // Raw data of a regular file: too few bytes for the declared samples is said before the
  // volume is allocated (a 120-byte file declaring 512 x 512 x 1024 shorts took 530 MB first).
  // Limits are checked before the data are read or the volume allocated.
  auto need = volume_byte_size(*h.type, h.sizes, limits);
  if (!need) return Status(need.code(), path + ": " + need.status().message());
  struct stat fst{};
  const off_t pos = ftello(f);
  if (*h.encoding == Encoding::raw && pos >= 0 && ::fstat(::fileno(f), &fst) == 0 && S_ISREG(fst.st_mode)) {
    const auto size = static_cast<uint64_t>(fst.st_size), here = static_cast<uint64_t>(pos);
    uint64_t avail = size > here ? size - here : 0;
    if (h.byte_skip > 0) avail -= std::min(avail, static_cast<uint64_t>(h.byte_skip));
    if (avail < need.value())
      return {Error::short_data, what + " holds " + std::to_string(avail) + " data bytes but " + std::to_string(need.value()) +
                                     " are expected (" + std::to_string(need.value() / sample_size(*h.type)) + " " +
                                     sample_type_name(*h.type) + " samples)"};
  }
  auto vol = Volume::create(*h.type, h.sizes, limits);
  if (!vol) return Status(vol.code(), path + ": " + vol.status().message());
  Volume& v = vol.value();
  if (!h.spacings.empty() || !h.directions.empty()) {
    // An axis without a spacing ("nan": unknown, or no 'spacings' field) gets 1; a negative
    // one (the axis runs backwards) its size. Zero and infinite spacings, and directions whose
    // length overflows, were refused by parse_header.
    std::vector<double> sp = h.spacings;
    sp.resize(static_cast<std::size_t>(h.dimension), 1.0);
    for (auto& s : sp) s = std::isnan(s) ? 1.0 : std::fabs(s);
    for (std::size_t j = 0; j < h.directions.size(); ++j)
      if (!h.directions[j].empty()) sp[j] = direction_length(h.directions[j]);
    if (auto st = v.set_spacing(std::move(sp)); !st) return Status(Error::parse_error, path + ": " + st.message());
  }
  v.set_metadata(std::move(h.key_values));
  // Units and content were checked per line: only the old range (the later of its lines) is left.
  if (auto st = check_sample_info(h.sample); !st)
    return {Error::parse_error, path + ": line " + std::to_string(std::max(h.old_min_line, h.old_max_line)) + ": " + st.message()};
  v.set_sample_info(std::move(h.sample));
  if (h.kinds_line || h.labels_line || h.units_line || h.centers_line || h.axis_mins_line || h.thicknesses_line) {
    std::vector<AxisInfo> axes(static_cast<std::size_t>(h.dimension));
    for (std::size_t j = 0; j < axes.size(); ++j) {
      if (h.kinds_line) axes[j].kind = h.kinds[j];
      if (h.labels_line) axes[j].label = h.labels[j];
      if (h.units_line) axes[j].unit = h.units[j];
      if (h.centers_line) axes[j].center = h.centers[j];
      if (h.axis_mins_line && !std::isnan(h.axis_mins[j])) axes[j].min = h.axis_mins[j];
      if (h.thicknesses_line && !std::isnan(h.thicknesses[j])) axes[j].thickness = h.thicknesses[j];
    }
    if (auto st = check_axis_info(axes, h.dimension); !st) return {Error::parse_error, path + ": " + st.message()};
    v.set_axes(std::move(axes));
  }
  if (!h.directions.empty()) {
    SpaceFrame fr;
    fr.space = h.space;
    fr.dimension = h.space_dimension;
    fr.origin = h.origin;
    fr.directions = h.directions;
    fr.measurement_frame = h.measurement_frame;
    // All-empty units say nothing: kept as none, so a frame compares equal after a round trip.
    if (std::any_of(h.space_units.begin(), h.space_units.end(), [](const std::string& u) { return !u.empty(); }))
      fr.units = h.space_units;
    if (auto st = check_space_frame(fr, h.dimension); !st) return {Error::parse_error, path + ": " + st.message()};
    v.set_frame(std::move(fr));
  }

  Status st = *h.encoding == Encoding::raw ? read_raw_data(f, h, v, what) : read_gzip_data(f, h, v, what);
  if (!st) return st;
  const Endian file_endian = h.endian.value_or(internal::host_endian());
  if (file_endian != internal::host_endian())
    internal::byte_swap_samples(v.data(), v.byte_size(), sample_size(v.type()));
  return vol;
}

namespace {

const char* nrrd_type_name(SampleType t) {
  switch (t) {
    case SampleType::u8: return "unsigned char";
    case SampleType::i8: return "signed char";
    case SampleType::u16: return "unsigned short";
    case SampleType::i16: return "short";
    case SampleType::u32: return "unsigned int";
    case SampleType::i32: return "int";
    case SampleType::f32: return "float";
    case SampleType::f64: return "double";
  }
  return "unknown";
}

}  // namespace

Status write_nrrd(const Volume& v, const std::string& path, const NrrdWriteOptions& opt) {
  if (v.rank() == 0) return {Error::invalid_argument, "cannot write an empty volume"};
  // Files are always little-endian so the bytes do not depend on the machine.
  const Endian endian = Endian::little;
  std::vector<uint8_t> payload;
  std::span<const uint8_t> data(v.data(), v.byte_size());
  if (endian != internal::host_endian()) {
    payload = internal::samples_in_order(v, endian);
    data = payload;
  }
  if (opt.gzip) {
    auto z = internal::gzip_bytes(data);
    if (!z) return z.status();
    payload = std::move(z.value());
    data = payload;
  }

  auto quoted = [](const std::string& t) {
    std::string r = "\"";
    for (char c : t) {
      if (c == '"' || c == '\\') r += '\\';
      r += c;
    }
    return r + "\"";
  };
  std::string hdr = "NRRD0004\n";
  hdr += "# Complete NRRD file format specification at:\n";
  hdr += "# http://teem.sourceforge.net/nrrd/format.html\n";
  hdr += std::string("# written by mdt ") + version_string() + "\n";
  hdr += std::string("type: ") + nrrd_type_name(v.type()) + "\n";
  hdr += "dimension: ";
  hdr += std::to_string(v.rank());
  hdr += "\nsizes:";
  for (auto d : v.dims()) {
    hdr += ' ';
    hdr += std::to_string(d);
  }
  const auto& sp = v.spacing();
  const std::optional<SpaceFrame>& fr = v.frame();
  if (fr) {
    if (auto st = check_space_frame(*fr, v.rank()); !st) return st;
  }
  const bool framed = fr.has_value();
  auto vec = [](const std::vector<double>& x) {
    std::string r = "(";
    for (std::size_t i = 0; i < x.size(); ++i) {
      if (i) r += ',';
      r += shortest(x[i]);
    }
    return r + ")";
  };
  bool any_none = !framed;
  if (framed) {
    hdr += fr->space.empty() ? "\nspace dimension: " + std::to_string(fr->dimension) : "\nspace: " + fr->space;
    hdr += "\nspace directions:";
    for (const auto& d : fr->directions) {
      hdr += ' ';
      hdr += d.empty() ? std::string("none") : vec(d);
      any_none = any_none || d.empty();
    }
    if (!fr->origin.empty()) hdr += "\nspace origin: " + vec(fr->origin);
    if (!fr->measurement_frame.empty()) {
      hdr += "\nmeasurement frame:";
      for (const auto& m : fr->measurement_frame) hdr += " " + vec(m);
    }
    if (!fr->units.empty()) {
      hdr += "\nspace units:";
      for (const auto& u : fr->units) hdr += " " + quoted(u);
    }
  }
  if (any_none) {  // NRRD: an axis with a space direction has no spacing ("nan")
    hdr += "\nspacings:";
    for (std::size_t j = 0; j < static_cast<std::size_t>(v.rank()); ++j) {
      hdr += ' ';
      hdr += framed && !fr->directions[j].empty() ? std::string("nan") : shortest(j < sp.size() ? sp[j] : 1.0);
    }
  }
  hdr += "\n";
  if (sample_size(v.type()) > 1) hdr += "endian: little\n";
  hdr += opt.gzip ? "encoding: gzip\n" : "encoding: raw\n";
  if (auto st = check_metadata(v.metadata()); !st) return st;
  if (auto st = check_axis_info(v.axes(), v.rank()); !st) return st;
  for (std::size_t j = 0; j < v.axes().size(); ++j)  // teem refuses both on one axis
    if (v.axes()[j].min && fr && !fr->directions[j].empty())
      return {Error::invalid_argument, "axis " + std::to_string(j) + " has both an axis min and a space direction"};
  const std::vector<AxisInfo>& ax = v.axes();
  auto any = [&](std::string AxisInfo::*f) {
    return std::any_of(ax.begin(), ax.end(), [&](const AxisInfo& a) { return !(a.*f).empty(); });
  };
  auto put = [&](const char* name, std::string AxisInfo::*f, bool quote) {
    if (!any(f)) return;
    hdr += name;
    hdr += ':';
    for (const AxisInfo& a : ax) {
      hdr += ' ';
      hdr += quote ? quoted(a.*f) : ((a.*f).empty() ? std::string("???") : a.*f);
    }
    hdr += '\n';
  };
  put("kinds", &AxisInfo::kind, false);
  put("centerings", &AxisInfo::center, false);
  put("labels", &AxisInfo::label, true);
  put("units", &AxisInfo::unit, true);
  auto put_number = [&](const char* name, std::optional<double> AxisInfo::*f) {
    if (std::none_of(ax.begin(), ax.end(), [&](const AxisInfo& a) { return (a.*f).has_value(); })) return;
    hdr += name;
    hdr += ':';
    for (const AxisInfo& a : ax) hdr += ' ' + ((a.*f) ? shortest(*(a.*f)) : std::string("nan"));
    hdr += '\n';
  };
  put_number("axis mins", &AxisInfo::min);
  put_number("thicknesses", &AxisInfo::thickness);
  if (auto st = check_sample_info(v.sample_info()); !st) return st;
  const SampleInfo& si = v.sample_info();
  if (!si.content.empty()) hdr += "content: " + si.content + "\n";
  if (!si.units.empty()) hdr += "sample units: " + si.units + "\n";
  if (si.old_min) hdr += "old min: " + shortest(*si.old_min) + "\n";
  if (si.old_max) hdr += "old max: " + shortest(*si.old_max) + "\n";
  for (const auto& [key, value] : v.metadata()) {
    if (key.starts_with('#'))  // it would be a comment line, dropped on reading
      return {Error::invalid_argument, "metadata key '" + key + "' starts with '#', which NRRD reads as a comment line"};
    hdr += key + ":=" + value + "\n";
  }
  // Every line within what a reader (this one: kMaxLineBytes) takes: a 70 KB value was
  // written, then refused by read_nrrd.
  for (std::size_t at = 0, line = 1; at < hdr.size(); ++line) {
    const std::size_t end = hdr.find('\n', at);
    if (end - at >= kMaxLineBytes - 1)
      return {Error::invalid_argument, "NRRD header line " + std::to_string(line) + " would be " + std::to_string(end - at) +
                                           " bytes; readers take lines of at most " + std::to_string(kMaxLineBytes - 2)};
    at = end + 1;
  }

  if (opt.detached) {
    fs::path dp(path);
    dp.replace_extension(opt.gzip ? ".raw.gz" : ".raw");
    if (dp == fs::path(path))
      return {Error::invalid_argument, "detached header " + path + " would overwrite its own data file"};
    if (dp.filename().string().find_first_of(std::string("\n\r\0", 3)) != std::string::npos)
      return {Error::invalid_argument, "the data file name " + dp.filename().string() +
                                           " holds a line break: the header's 'data file' line could not name it"};
    hdr += "data file: " + dp.filename().string() + "\n";
    // Both files are written to temporaries before either is replaced, so a failure (a
    // header path that is a directory, a full disk) leaves neither file behind and an old
    // pair as it was. Data renamed first: a header never names a data file not there yet.
    auto data_tmp = internal::write_temp_file(dp.string(), data);
    if (!data_tmp) return data_tmp.status();
    auto hdr_tmp = internal::write_temp_file(
        path, std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(hdr.data()), hdr.size()));
    if (!hdr_tmp) {
      internal::discard_temp_file(data_tmp.value());
      return hdr_tmp.status();
    }
    return internal::commit_temp_pair(data_tmp.value(), dp.string(), hdr_tmp.value(), path);
  }
  hdr += "\n";
  // Header and samples written one after the other: no copy of the volume into one buffer.
  const std::span<const uint8_t> parts[2] = {
      std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(hdr.data()), hdr.size()), data};
  return internal::write_file_atomic(path, parts);
}

}  // namespace mdt
