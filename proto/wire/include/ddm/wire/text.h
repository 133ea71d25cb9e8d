// Text a client sends that the server stores and shows again (names of sessions, volumes and
// labels): what the wire accepts, checked alike on both sides.
#ifndef DDM_WIRE_TEXT_H_
#define DDM_WIRE_TEXT_H_

#include <cstddef>
#include <cstdint>

#include "absl/strings/string_view.h"

namespace ddm::wire {

// The length (1 to 4 bytes) of the well-formed UTF-8 sequence that starts at s[i], its code
// point in `*cp`; 0 when none does (a stray, truncated or overlong sequence, a surrogate, a code
// point past U+10FFFF).
int Utf8SequenceAt(absl::string_view s, size_t i, uint32_t* cp);

// Whether `s` is well-formed UTF-8 (no overlong forms, surrogates or code points past U+10FFFF).
bool IsUtf8(absl::string_view s);

// Whether `s` is UTF-8 that displays as written: no C0 or C1 control characters (U+0000..U+001F,
// U+007F..U+009F: terminal escapes) and no bidirectional overrides or isolates (U+202A..U+202E,
// U+2066..U+2069: text that reads other than it is).
bool IsDisplaySafe(absl::string_view s);

}  // namespace ddm::wire

#endif  // DDM_WIRE_TEXT_H_
