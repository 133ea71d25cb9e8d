// Client strings quoted in error messages are cut short: an 8 KiB id must not come back as an
// 8 KiB message (which also pushed a response over the client's metadata limit).
#ifndef DDM_SERVER_CORE_ECHO_H_
#define DDM_SERVER_CORE_ECHO_H_

#include <cctype>
#include <cstdint>
#include <string>

#include "absl/strings/string_view.h"

namespace ddm::server {

// At most 40 printable characters of `s`, then "..." when it was longer.
inline std::string Echo(absl::string_view s) {
  constexpr size_t kMax = 40;
  std::string out;
  for (const char c : s.substr(0, kMax)) {
    out += std::isprint(static_cast<unsigned char>(c)) ? c : '?';
  }
  if (s.size() > kMax) out += "...";
  return out;
}

// Whether a client's name has control characters (terminal escapes, newlines in logs).
inline bool HasControlCharacters(absl::string_view s) {
  for (const char c : s) {
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) return true;
  }
  return false;
}

// Whether `s` is well-formed UTF-8 (no overlong forms, surrogates or code points past U+10FFFF).
// Protobuf checks proto3 strings as it parses them; this holds for strings from elsewhere too.
inline bool IsUtf8(absl::string_view s) {
  size_t i = 0;
  while (i < s.size()) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    int n = 0;
    uint32_t cp = 0;
    if (c < 0x80) {
      ++i;
      continue;
    } else if ((c & 0xE0) == 0xC0) {
      n = 1;
      cp = c & 0x1F;
    } else if ((c & 0xF0) == 0xE0) {
      n = 2;
      cp = c & 0x0F;
    } else if ((c & 0xF8) == 0xF0) {
      n = 3;
      cp = c & 0x07;
    } else {
      return false;
    }
    for (int k = 1; k <= n; ++k) {
      if (i + k >= s.size()) return false;
      const unsigned char d = static_cast<unsigned char>(s[i + k]);
      if ((d & 0xC0) != 0x80) return false;
      cp = cp << 6 | (d & 0x3F);
    }
    static constexpr uint32_t kMin[4] = {0, 0x80, 0x800, 0x10000};
    if (cp < kMin[n] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return false;
    i += n + 1;
  }
  return true;
}

// Whether `s` is UTF-8 that displays as written: no C0 or C1 control characters (U+0000..U+001F,
// U+007F..U+009F: terminal escapes) and no bidirectional overrides or isolates (U+202A..U+202E,
// U+2066..U+2069: text that reads other than it is).
inline bool IsDisplaySafe(absl::string_view s) {
  if (!IsUtf8(s)) return false;
  for (size_t i = 0; i < s.size();) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if (c < 0x20 || c == 0x7f) return false;
    if (c < 0x80) {
      ++i;
      continue;
    }
    const int n = (c & 0xE0) == 0xC0 ? 1 : (c & 0xF0) == 0xE0 ? 2 : 3;
    uint32_t cp = c & (n == 1 ? 0x1F : n == 2 ? 0x0F : 0x07);
    for (int k = 1; k <= n; ++k) cp = cp << 6 | (static_cast<unsigned char>(s[i + k]) & 0x3F);
    if ((cp >= 0x80 && cp <= 0x9F) || (cp >= 0x202A && cp <= 0x202E) ||
        (cp >= 0x2066 && cp <= 0x2069)) {
      return false;
    }
    i += n + 1;
  }
  return true;
}

}  // namespace ddm::server

#endif  // DDM_SERVER_CORE_ECHO_H_
