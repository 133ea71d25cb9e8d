// Client strings quoted in error messages are cut short: an 8 KiB id must not come back as an
// 8 KiB message (which also pushed a response over the client's metadata limit).
#ifndef DDM_SERVER_CORE_ECHO_H_
#define DDM_SERVER_CORE_ECHO_H_

#include <cctype>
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

}  // namespace ddm::server

#endif  // DDM_SERVER_CORE_ECHO_H_
