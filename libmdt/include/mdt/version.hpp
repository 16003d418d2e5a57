// Library version (semantic) and the .mdt format version, which is separate.
#pragma once
#include <cstdint>

namespace mdt {
inline constexpr int kVersionMajor = 0;
inline constexpr int kVersionMinor = 1;
inline constexpr int kVersionPatch = 0;
const char* version_string() noexcept;  // "0.1.0"
// The .mdt format version this library writes; it reads versions 1..kFormatVersion.
inline constexpr uint16_t kFormatVersion = 2;
}  // namespace mdt
