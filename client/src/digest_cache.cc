// The uploads' digest cache: "hex dev ino size mtime ctime path" lines.
#include "digest_cache.h"

#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"

namespace ddm::client::internal {
namespace {

struct Entry {
  std::string hex;
  FileKey key;
};

std::vector<Entry> Read(const std::string& file) {
  std::vector<Entry> out;
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream s(line);
    Entry e;
    if (!(s >> e.hex >> e.key.device >> e.key.inode >> e.key.size >> e.key.mtime_ns >>
          e.key.ctime_ns) ||
        e.hex.size() != 64) {
      continue;
    }
    s.get();  // The one space before the path (which may hold spaces).
    std::getline(s, e.key.path);
    if (!e.key.path.empty()) out.push_back(std::move(e));
  }
  return out;
}

bool Same(const FileKey& a, const FileKey& b) {
  return a.path == b.path && a.device == b.device && a.inode == b.inode && a.size == b.size &&
         a.mtime_ns == b.mtime_ns && a.ctime_ns == b.ctime_ns;
}

void Write(const std::string& dir, const std::string& file, const std::vector<Entry>& entries) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return;
  const std::string tmp = absl::StrCat(file, ".tmp.", getpid());
  {
    std::ofstream out(tmp);
    for (const Entry& e : entries) {
      out << e.hex << ' ' << e.key.device << ' ' << e.key.inode << ' ' << e.key.size << ' '
          << e.key.mtime_ns << ' ' << e.key.ctime_ns << ' ' << e.key.path << '\n';
    }
    if (!out) {
      std::remove(tmp.c_str());
      return;
    }
  }
  if (std::rename(tmp.c_str(), file.c_str()) != 0) std::remove(tmp.c_str());
}

}  // namespace

bool SettledAt(const FileKey& key, int64_t now_ns) {
  return now_ns - key.mtime_ns > int64_t{2000000000} && now_ns - key.ctime_ns > int64_t{2000000000};
}

std::optional<FileKey> KeyOf(int fd, const std::string& path) {
  struct stat st;
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) return std::nullopt;
  std::error_code ec;
  FileKey k;
  k.path = std::filesystem::absolute(path, ec).lexically_normal().string();
  if (ec || k.path.find('\n') != std::string::npos) return std::nullopt;
  k.device = st.st_dev;
  k.inode = st.st_ino;
  k.size = static_cast<uint64_t>(st.st_size);
  k.mtime_ns = int64_t{st.st_mtim.tv_sec} * 1000000000 + st.st_mtim.tv_nsec;
  k.ctime_ns = int64_t{st.st_ctim.tv_sec} * 1000000000 + st.st_ctim.tv_nsec;
  return k;
}

DigestCache::DigestCache(std::string dir) : dir_(std::move(dir)) {}

DigestCache DigestCache::Default() {
  if (const char* d = std::getenv("DDM_CACHE_DIR"); d != nullptr) return DigestCache(d);
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x != nullptr && *x == '/') {
    return DigestCache(absl::StrCat(x, "/ddm"));
  }
  if (const char* h = std::getenv("HOME"); h != nullptr && *h == '/') {
    return DigestCache(absl::StrCat(h, "/.cache/ddm"));
  }
  return DigestCache("");
}

std::string DigestCache::File() const { return dir_.empty() ? "" : dir_ + "/upload_digests"; }

std::optional<std::string> DigestCache::Find(const FileKey& key) const {
  if (dir_.empty()) return std::nullopt;
  for (const Entry& e : Read(File())) {
    if (Same(e.key, key)) {
      std::string digest = absl::HexStringToBytes(e.hex);
      if (digest.size() == 32) return digest;
    }
  }
  return std::nullopt;
}

void DigestCache::Put(const FileKey& key, const std::string& digest) const {
  if (dir_.empty() || digest.size() != 32) return;
  std::vector<Entry> kept;
  for (Entry& e : Read(File())) {
    if (e.key.path != key.path) kept.push_back(std::move(e));
  }
  kept.push_back({absl::BytesToHexString(digest), key});
  if (kept.size() > static_cast<size_t>(kMaxEntries)) {
    kept.erase(kept.begin(), kept.end() - kMaxEntries);
  }
  Write(dir_, File(), kept);
}

void DigestCache::Erase(const FileKey& key) const {
  if (dir_.empty()) return;
  std::vector<Entry> kept;
  for (Entry& e : Read(File())) {
    if (e.key.path != key.path) kept.push_back(std::move(e));
  }
  Write(dir_, File(), kept);
}

}  // namespace ddm::client::internal
