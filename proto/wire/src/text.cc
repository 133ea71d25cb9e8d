// UTF-8 decoding for the names' checks.
#include "ddm/wire/text.h"

namespace ddm::wire {

int Utf8SequenceAt(absl::string_view s, size_t i, uint32_t* cp) {
  if (i >= s.size()) return 0;
  const unsigned char c = static_cast<unsigned char>(s[i]);
  int n = 0;
  if (c < 0x80) {
    *cp = c;
  } else if ((c & 0xE0) == 0xC0) {
    n = 1, *cp = c & 0x1F;
  } else if ((c & 0xF0) == 0xE0) {
    n = 2, *cp = c & 0x0F;
  } else if ((c & 0xF8) == 0xF0) {
    n = 3, *cp = c & 0x07;
  } else {
    return 0;
  }
  for (int k = 1; k <= n; ++k) {
    if (i + k >= s.size()) return 0;
    const unsigned char d = static_cast<unsigned char>(s[i + k]);
    if ((d & 0xC0) != 0x80) return 0;
    *cp = *cp << 6 | (d & 0x3F);
  }
  static constexpr uint32_t kMin[4] = {0, 0x80, 0x800, 0x10000};
  if (*cp < kMin[n] || *cp > 0x10FFFF || (*cp >= 0xD800 && *cp <= 0xDFFF)) return 0;
  return n + 1;
}

namespace {

// Calls `f(code_point)` for each code point of `s`; false (without calling on) at the first
// malformed sequence.
template <typename F>
bool ForEachCodePoint(absl::string_view s, F&& f) {
  for (size_t i = 0; i < s.size();) {
    uint32_t cp = 0;
    const int n = Utf8SequenceAt(s, i, &cp);
    if (n == 0 || !f(cp)) return false;
    i += n;
  }
  return true;
}

}  // namespace

bool IsUtf8(absl::string_view s) {
  return ForEachCodePoint(s, [](uint32_t) { return true; });
}

bool IsDisplaySafe(absl::string_view s) {
  return ForEachCodePoint(s, [](uint32_t cp) {
    return !(cp < 0x20 || (cp >= 0x7F && cp <= 0x9F) || (cp >= 0x202A && cp <= 0x202E) ||
             (cp >= 0x2066 && cp <= 0x2069));
  });
}

}  // namespace ddm::wire
