// Isolation of ddm-decode (Landlock): after it, the process can read its input file and write its
// output file and nothing else on any filesystem (no other reads, writes, truncations, new
// files, listings or exec), and, where the kernel's Landlock has them, no TCP and no signals to
// the server. Not covered by Landlock (a seccomp filter would be next): chmod/chown/utimes and
// xattrs of files the server's user owns, and connecting to existing named Unix sockets.
#ifndef DDM_SERVER_DECODE_SANDBOX_H_
#define DDM_SERVER_DECODE_SANDBOX_H_

#include <string>

#include "absl/status/statusor.h"

namespace ddm::server {

// The Landlock ABI version of the running kernel; Unavailable when it has none (or it is off).
absl::StatusOr<int> LandlockAbi();

// Restricts this process (and what it would start) to reading `read_file` and writing
// `write_file`, which must both exist. Irreversible. Unavailable without Landlock (nothing is
// restricted then); Internal if a step fails.
absl::Status RestrictToFiles(const std::string& read_file, const std::string& write_file);

}  // namespace ddm::server

#endif  // DDM_SERVER_DECODE_SANDBOX_H_
