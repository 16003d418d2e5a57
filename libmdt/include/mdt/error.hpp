// mdt error values. The library never throws on bad input and never prints: every fallible
// call returns a Status or a Result<T> that carries a stable code and a one-line message.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <variant>

namespace mdt {

// Stable error codes. Values are part of the API and never reused.
enum class Error : int {
  ok = 0,
  invalid_argument = 1,    // a caller-supplied parameter is out of range
  io_open = 2,             // a file could not be opened
  io_read = 3,             // a read failed
  io_write = 4,            // a write failed (includes an unwritable directory)
  no_space = 5,            // the device is full (ENOSPC / EDQUOT)
  truncated = 6,           // the input ends before a declared structure does
  bad_magic = 7,           // the file does not start with the .mdt magic
  unsupported_version = 8, // a format version this library cannot read
  reserved_bits = 9,       // a reserved field or bit is non-zero
  checksum_mismatch = 10,  // a stored checksum does not match the covered bytes
  bad_link = 11,           // a child link points backwards or outside its table
  size_overflow = 12,      // a declared size overflows 64-bit arithmetic
  limit_exceeded = 13,     // a declared size exceeds a DecodeLimits bound
  corrupt_data = 14,       // a structure is internally inconsistent
  non_finite_sample = 15,  // a NaN or Inf sample in the input volume
  parse_error = 16,        // a text header (NRRD, transfer function) is malformed
  unsupported = 17,        // a valid but unsupported feature (encoding, type, ...)
  short_data = 18,         // a data file holds fewer bytes than its header declares
  bound_violated = 19,     // internal guarantee failed (a bug; never expected)
};

// Symbolic name ("checksum_mismatch") and a fixed English description of a code.
const char* error_name(Error e) noexcept;
const char* error_description(Error e) noexcept;

// The outcome of an operation: a code plus a one-line, human-readable message that names
// the problem (for example "truncated: page 3 ends at byte 9120 but the file has 9000").
class [[nodiscard]] Status {
 public:
  Status() = default;
  // The message is kept to one printable line: a message quoting a damaged file's bytes gets
  // its line breaks and tabs as spaces and its other control characters as \xNN escapes.
  Status(Error code, std::string message) : code_(code), message_(std::move(message)) { make_one_line(message_); }
  static Status ok() { return {}; }

  bool is_ok() const noexcept { return code_ == Error::ok; }
  explicit operator bool() const noexcept { return is_ok(); }
  Error code() const noexcept { return code_; }
  // "name: message", one line, no trailing newline.
  std::string to_string() const;
  const std::string& message() const noexcept { return message_; }

 private:
  static void make_one_line(std::string& m);
  Error code_ = Error::ok;
  std::string message_;
};

// A value or an error. Access value() only when is_ok().
template <class T>
class [[nodiscard]] Result {
 public:
  Result(T value) : v_(std::move(value)) {}                    // NOLINT(implicit)
  // An ok Status carries no value: the Result it makes is an error (invalid_argument) that
  // says so, never one that is neither a value nor an error.
  Result(Status status)                                          // NOLINT(implicit)
      : v_(status.is_ok() ? Status(Error::invalid_argument, "a Result was made from an ok Status, which holds no value")
                          : std::move(status)) {}
  Result(Error code, std::string message) : v_(Status(code, std::move(message))) {}

  bool is_ok() const noexcept { return std::holds_alternative<T>(v_); }
  explicit operator bool() const noexcept { return is_ok(); }
  T& value() & { return std::get<T>(v_); }
  const T& value() const& { return std::get<T>(v_); }
  T&& value() && { return std::get<T>(std::move(v_)); }
  T* operator->() { return &std::get<T>(v_); }
  const T* operator->() const { return &std::get<T>(v_); }
  T& operator*() & { return std::get<T>(v_); }
  const T& operator*() const& { return std::get<T>(v_); }
  T&& operator*() && { return std::get<T>(std::move(v_)); }
  Status status() const { return is_ok() ? Status::ok() : std::get<Status>(v_); }
  Error code() const { return is_ok() ? Error::ok : std::get<Status>(v_).code(); }

 private:
  std::variant<T, Status> v_;
};

}  // namespace mdt
