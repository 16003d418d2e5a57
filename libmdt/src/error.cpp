#include "mdt/error.hpp"

#include <algorithm>

#include "mdt/version.hpp"

namespace mdt {

void Status::make_one_line(std::string& m) {
  // C0 controls and DEL; in UTF-8 also the C1 controls U+0080..U+009F (C2 80..C2 9F: U+009B
  // is CSI, which moves the cursor as ESC [ does) and the line and paragraph separators
  // U+2028, U+2029 (E2 80 A8, E2 80 A9); and every byte that is not part of well-formed UTF-8
  // (RFC 3629: no overlong forms, surrogates or values past U+10FFFF), since a lone 0x9B is
  // CSI itself to a terminal in 8-bit mode, and a Latin-1 name is not text the terminal reads.
  auto control = [](unsigned char c) { return c < 0x20 || c == 0x7f; };
  auto at = [&](std::size_t i) -> unsigned char { return i < m.size() ? static_cast<unsigned char>(m[i]) : 0; };
  auto cont = [&](std::size_t i) { return (at(i) & 0xc0) == 0x80; };
  // The length of the well-formed UTF-8 sequence at i (1 for ASCII), 0 if there is none.
  auto utf8_at = [&](std::size_t i) -> std::size_t {
    const unsigned c = at(i), d = at(i + 1);
    if (c < 0x80) return 1;
    if (c >= 0xc2 && c <= 0xdf) return cont(i + 1) ? 2 : 0;
    if (c >= 0xe0 && c <= 0xef) {
      const bool ok2 = c == 0xe0 ? d >= 0xa0 && d <= 0xbf : c == 0xed ? d >= 0x80 && d <= 0x9f : cont(i + 1);
      return ok2 && cont(i + 2) ? 3 : 0;
    }
    if (c >= 0xf0 && c <= 0xf4) {
      const bool ok2 = c == 0xf0 ? d >= 0x90 && d <= 0xbf : c == 0xf4 ? d >= 0x80 && d <= 0x8f : cont(i + 1);
      return ok2 && cont(i + 2) && cont(i + 3) ? 4 : 0;
    }
    return 0;
  };
  auto c1_at = [&](std::size_t i) { return at(i) == 0xc2 && at(i + 1) >= 0x80 && at(i + 1) <= 0x9f; };
  auto separator_at = [&](std::size_t i) {
    return at(i) == 0xe2 && at(i + 1) == 0x80 && (at(i + 2) == 0xa8 || at(i + 2) == 0xa9);
  };
  bool any = false;
  for (std::size_t i = 0; i < m.size() && !any;) {
    const std::size_t n = utf8_at(i);
    any = n == 0 || control(at(i)) || c1_at(i) || separator_at(i);
    i += n;
  }
  if (!any) return;
  static constexpr char kHex[] = "0123456789abcdef";
  auto hex = [](std::string& out, unsigned char c) {
    out += "\\x";
    out += kHex[c >> 4];
    out += kHex[c & 15];
  };
  std::string out;
  out.reserve(m.size() + 16);
  for (std::size_t i = 0; i < m.size();) {
    const auto c = static_cast<unsigned char>(m[i]);
    const std::size_t n = utf8_at(i);
    if (c == '\n' || c == '\r' || c == '\t') {
      out += ' ';
    } else if (n == 0 || control(c)) {
      hex(out, c);
    } else if (c1_at(i)) {
      hex(out, c);
      hex(out, at(i + 1));
    } else if (separator_at(i)) {
      out += ' ';
    } else {
      out.append(m, i, n);
    }
    i += n == 0 ? 1 : n;
  }
  m = std::move(out);
}

const char* error_name(Error e) noexcept {
  switch (e) {
    case Error::ok: return "ok";
    case Error::invalid_argument: return "invalid_argument";
    case Error::io_open: return "io_open";
    case Error::io_read: return "io_read";
    case Error::io_write: return "io_write";
    case Error::no_space: return "no_space";
    case Error::truncated: return "truncated";
    case Error::bad_magic: return "bad_magic";
    case Error::unsupported_version: return "unsupported_version";
    case Error::reserved_bits: return "reserved_bits";
    case Error::checksum_mismatch: return "checksum_mismatch";
    case Error::bad_link: return "bad_link";
    case Error::size_overflow: return "size_overflow";
    case Error::limit_exceeded: return "limit_exceeded";
    case Error::corrupt_data: return "corrupt_data";
    case Error::non_finite_sample: return "non_finite_sample";
    case Error::parse_error: return "parse_error";
    case Error::unsupported: return "unsupported";
    case Error::short_data: return "short_data";
    case Error::bound_violated: return "bound_violated";
  }
  return "unknown_error";
}

const char* error_description(Error e) noexcept {
  switch (e) {
    case Error::ok: return "no error";
    case Error::invalid_argument: return "a parameter is out of range";
    case Error::io_open: return "a file could not be opened";
    case Error::io_read: return "a read failed";
    case Error::io_write: return "a write failed";
    case Error::no_space: return "no space left on the device";
    case Error::truncated: return "the input ends early";
    case Error::bad_magic: return "not an .mdt file";
    case Error::unsupported_version: return "unsupported format version";
    case Error::reserved_bits: return "a reserved field is non-zero";
    case Error::checksum_mismatch: return "a checksum does not match";
    case Error::bad_link: return "a tree link is out of range";
    case Error::size_overflow: return "a declared size overflows";
    case Error::limit_exceeded: return "a declared size exceeds the decode limits";
    case Error::corrupt_data: return "the data is inconsistent";
    case Error::non_finite_sample: return "a sample is NaN or infinite";
    case Error::parse_error: return "a text header is malformed";
    case Error::unsupported: return "an unsupported feature";
    case Error::short_data: return "a data file is shorter than declared";
    case Error::bound_violated: return "an internal error bound was violated";
  }
  return "unknown error";
}

std::string Status::to_string() const {
  if (message_.empty()) return error_name(code_);
  return std::string(error_name(code_)) + ": " + message_;
}

const char* version_string() noexcept { return MDT_VERSION_STRING; }

}  // namespace mdt
