// Small filesystem helpers for the server's data directory: atomic writes (temp file, fsync,
// rename, fsync of the directory), whole-file reads and recursive removal.
#ifndef DDM_SERVER_CORE_FILES_H_
#define DDM_SERVER_CORE_FILES_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace ddm::server {

// Writes `data` to `path` so that a crash leaves either the old file or the new one whole.
absl::Status AtomicWriteFile(const std::string& path, absl::string_view data);
// Renames `from` onto `to` (same filesystem) and syncs the parent directory of `to`.
absl::Status AtomicRename(const std::string& from, const std::string& to);
absl::StatusOr<std::string> ReadFile(const std::string& path);
// Creates the directory and its parents (like mkdir -p).
absl::Status MakeDirs(const std::string& path);
// Removes a file or a directory tree; a missing path is not an error.
absl::Status RemoveAll(const std::string& path);
// Fsyncs a file or directory.
absl::Status SyncPath(const std::string& path);
// 16 random bytes as 32 hex digits (ids and temp names).
std::string RandomHex(int bytes = 8);

}  // namespace ddm::server

#endif  // DDM_SERVER_CORE_FILES_H_
