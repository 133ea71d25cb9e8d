// The SHA-256 of files the client uploaded, by what identifies a file's content on disk (device,
// inode, size, modification and status-change times, path): the next upload of an unchanged
// file sends its digest first, and a server that holds those bytes answers without them.
// One small text file; a missing or unwritable cache directory just means no cache.
#ifndef DDM_CLIENT_SRC_DIGEST_CACHE_H_
#define DDM_CLIENT_SRC_DIGEST_CACHE_H_

#include <cstdint>
#include <optional>
#include <string>

namespace ddm::client::internal {

// What stat() says of a file; a change of content changes the status-change time (which no
// user can set), so an unchanged key means unchanged bytes.
struct FileKey {
  std::string path;  // Absolute.
  uint64_t device = 0, inode = 0, size = 0;
  int64_t mtime_ns = 0, ctime_ns = 0;
};

// The key of the regular file open as `fd` (named `path`), or nullopt.
std::optional<FileKey> KeyOf(int fd, const std::string& path);
// Whether a file's key may be recorded now: its modification time is more than two seconds old
// (a file written within the same clock tick as its key was taken could change again unseen —
// git's "racy" rule).
bool SettledAt(const FileKey& key, int64_t now_ns);

class DigestCache {
 public:
  // The cache in `dir` ("": none).
  explicit DigestCache(std::string dir);
  // $DDM_CACHE_DIR, else $XDG_CACHE_HOME/ddm, else $HOME/.cache/ddm.
  static DigestCache Default();

  // The 32-byte digest recorded for `key`, if any.
  std::optional<std::string> Find(const FileKey& key) const;
  // Records `digest` (32 bytes) for `key`, replacing the path's older entries; keeps the last
  // kMaxEntries. Failures are ignored (a cache).
  void Put(const FileKey& key, const std::string& digest) const;
  // Forgets the path.
  void Erase(const FileKey& key) const;

  static constexpr int kMaxEntries = 1000;

 private:
  std::string File() const;
  const std::string dir_;
};

}  // namespace ddm::client::internal

#endif  // DDM_CLIENT_SRC_DIGEST_CACHE_H_
