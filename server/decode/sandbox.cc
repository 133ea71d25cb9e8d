// RestrictToFiles: a Landlock ruleset that handles every right and scope the kernel's ABI has
// (filesystem, TCP, signals, abstract sockets) and grants two: reading the input file and
// writing (and truncating) the output file.
#include "sandbox.h"

#include <fcntl.h>
#include <linux/landlock.h>
#include <sys/prctl.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "absl/strings/str_cat.h"

namespace ddm::server {
namespace {

// Rights and scopes of later ABIs than Debian 12's headers (6.1) know; the kernel may have them.
constexpr uint64_t kFsRefer = 1ULL << 13;     // ABI 2: link or rename across directories.
constexpr uint64_t kFsTruncate = 1ULL << 14;  // ABI 3: truncate(2), open(O_TRUNC).
constexpr uint64_t kFsIoctlDev = 1ULL << 15;  // ABI 5: ioctl on devices.
constexpr uint64_t kNetBindTcp = 1ULL << 0;   // ABI 4.
constexpr uint64_t kNetConnectTcp = 1ULL << 1;
constexpr uint64_t kScopeAbstractUnixSocket = 1ULL << 0;  // ABI 6.
constexpr uint64_t kScopeSignal = 1ULL << 1;

// struct landlock_ruleset_attr as of ABI 6; the kernel is given the prefix its ABI knows.
struct RulesetAttr {
  uint64_t handled_access_fs = 0;
  uint64_t handled_access_net = 0;  // ABI 4.
  uint64_t scoped = 0;              // ABI 6.
};

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr bool kSanitizerBuild = true;  // Their runtimes read /proc/self (maps, at exit).
#else
constexpr bool kSanitizerBuild = false;
#endif

// Every right of ABI 1; REFER (renames and links across directories) from ABI 2.
constexpr uint64_t kAbi1Rights =
    LANDLOCK_ACCESS_FS_EXECUTE | LANDLOCK_ACCESS_FS_WRITE_FILE | LANDLOCK_ACCESS_FS_READ_FILE |
    LANDLOCK_ACCESS_FS_READ_DIR | LANDLOCK_ACCESS_FS_REMOVE_DIR | LANDLOCK_ACCESS_FS_REMOVE_FILE |
    LANDLOCK_ACCESS_FS_MAKE_CHAR | LANDLOCK_ACCESS_FS_MAKE_DIR | LANDLOCK_ACCESS_FS_MAKE_REG |
    LANDLOCK_ACCESS_FS_MAKE_SOCK | LANDLOCK_ACCESS_FS_MAKE_FIFO | LANDLOCK_ACCESS_FS_MAKE_BLOCK |
    LANDLOCK_ACCESS_FS_MAKE_SYM;

absl::Status Errno(const std::string& what) {
  return absl::InternalError(absl::StrCat("landlock: ", what, ": ", std::strerror(errno)));
}

struct Fd {
  int fd = -1;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
};

absl::Status Allow(int ruleset, const std::string& path, uint64_t rights) {
  Fd f{::open(path.c_str(), O_PATH | O_CLOEXEC)};
  if (f.fd < 0) return Errno(absl::StrCat("open ", path));
  struct landlock_path_beneath_attr beneath = {};
  beneath.allowed_access = rights;
  beneath.parent_fd = f.fd;
  if (::syscall(__NR_landlock_add_rule, ruleset, LANDLOCK_RULE_PATH_BENEATH, &beneath, 0) != 0) {
    return Errno(absl::StrCat("add rule for ", path));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<int> LandlockAbi() {
  const long abi =
      ::syscall(__NR_landlock_create_ruleset, nullptr, 0, LANDLOCK_CREATE_RULESET_VERSION);
  if (abi < 1) {
    return absl::UnavailableError(
        absl::StrCat("Landlock is not available (", std::strerror(errno), ")"));
  }
  return static_cast<int>(abi);
}

absl::Status RestrictToFiles(const std::string& read_file, const std::string& write_file) {
  auto abi = LandlockAbi();
  if (!abi.ok()) return abi.status();
  // Everything the kernel can restrict, granted back only for the two files: no other file
  // read, written, truncated, created, removed, listed or executed; no TCP bind or connect
  // (ABI 4); no signals to processes outside the sandbox, the server included, and no abstract
  // Unix sockets (ABI 6).
  RulesetAttr attr;
  attr.handled_access_fs = kAbi1Rights | (*abi >= 2 ? kFsRefer : 0) |
                           (*abi >= 3 ? kFsTruncate : 0) | (*abi >= 5 ? kFsIoctlDev : 0);
  size_t size = sizeof(uint64_t);
  if (*abi >= 4) {
    attr.handled_access_net = kNetBindTcp | kNetConnectTcp;
    size = 2 * sizeof(uint64_t);
  }
  if (*abi >= 6) {
    attr.scoped = kScopeAbstractUnixSocket | kScopeSignal;
    size = 3 * sizeof(uint64_t);
  }
  Fd ruleset{static_cast<int>(::syscall(__NR_landlock_create_ruleset, &attr, size, 0))};
  if (ruleset.fd < 0) return Errno("create ruleset");
  if (auto s = Allow(ruleset.fd, read_file, LANDLOCK_ACCESS_FS_READ_FILE); !s.ok()) return s;
  // The output is written with fopen("wb"): O_TRUNC needs the truncate right from ABI 3.
  if (auto s = Allow(ruleset.fd, write_file,
                     LANDLOCK_ACCESS_FS_WRITE_FILE | (*abi >= 3 ? kFsTruncate : 0));
      !s.ok()) {
    return s;
  }
  if (kSanitizerBuild) {
    if (auto s = Allow(ruleset.fd, "/proc/self",
                       LANDLOCK_ACCESS_FS_READ_FILE | LANDLOCK_ACCESS_FS_READ_DIR);
        !s.ok()) {
      return s;
    }
  }
  if (::prctl(PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0) != 0) return Errno("no_new_privs");
  if (::syscall(__NR_landlock_restrict_self, ruleset.fd, 0) != 0) return Errno("restrict self");
  return absl::OkStatus();
}

}  // namespace ddm::server
