// Runs ddm-decode under rlimits (fork, setrlimit, exec: only async-signal-safe calls between
// fork and exec) and turns every way it can end into a status. A decoder built with ASan or TSan
// (the sanitizer presets) gets its memory limit as the sanitizer's RSS limit instead of RLIMIT_AS.
#include "decoder.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <climits>
#include <cstring>
#include <fstream>
#include <map>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/synchronization/mutex.h"
#include "decoded_volume.h"

extern char** environ;

namespace ddm::server {
namespace {

// Whether `binary` is built with AddressSanitizer or ThreadSanitizer (it imports their runtime's
// init function). Such a decoder cannot run under RLIMIT_AS: the sanitizers reserve terabytes of
// address space for their shadow memory. Cached per path (a server has one decoder).
bool IsSanitizedBinary(const std::string& binary) {
  static absl::Mutex mu(absl::kConstInit);
  static auto* cache = new std::map<std::string, bool>();
  absl::MutexLock lock(&mu);
  if (auto it = cache->find(binary); it != cache->end()) return it->second;
  bool found = false;
  std::ifstream in(binary, std::ios::binary);
  static constexpr const char* kNeedles[] = {"__asan_init", "__tsan_init"};
  std::string window, block(1 << 20, '\0');
  while (!found && in.read(block.data(), static_cast<std::streamsize>(block.size())).gcount() > 0) {
    window.append(block.data(), static_cast<size_t>(in.gcount()));
    for (const char* n : kNeedles) found = found || window.find(n) != std::string::npos;
    window.erase(0, window.size() > 16 ? window.size() - 16 : 0);  // Keeps a needle's overlap.
  }
  (*cache)[binary] = found;
  return found;
}

// The decoder's environment: the server's, and for a sanitized decoder the memory limit as the
// sanitizers' RSS limits: soft, where allocations start failing, and hard at twice it, where the
// process stops (appended to any ASAN_OPTIONS / TSAN_OPTIONS already set).
std::vector<std::string> DecoderEnvironment(int64_t memory_mib, bool sanitized) {
  std::vector<std::string> env;
  bool asan = false, tsan = false;
  const std::string limit =
      absl::StrCat("soft_rss_limit_mb=", memory_mib, ":hard_rss_limit_mb=", 2 * memory_mib,
                   ":allocator_may_return_null=1");
  for (char** e = environ; e != nullptr && *e != nullptr; ++e) {
    std::string var = *e;
    if (sanitized && var.rfind("ASAN_OPTIONS=", 0) == 0) {
      absl::StrAppend(&var, ":", limit);
      asan = true;
    } else if (sanitized && var.rfind("TSAN_OPTIONS=", 0) == 0) {
      absl::StrAppend(&var, ":", limit);
      tsan = true;
    }
    env.push_back(std::move(var));
  }
  if (sanitized && !asan) env.push_back(absl::StrCat("ASAN_OPTIONS=", limit));
  if (sanitized && !tsan) env.push_back(absl::StrCat("TSAN_OPTIONS=", limit));
  return env;
}

std::string BesideExecutable(const std::string& name) {
  char self[PATH_MAX];
  const ssize_t n = ::readlink("/proc/self/exe", self, sizeof(self) - 1);
  if (n <= 0) return name;
  std::string path(self, static_cast<size_t>(n));
  const size_t slash = path.rfind('/');
  return slash == std::string::npos ? name : path.substr(0, slash + 1) + name;
}

const char* FormatArg(volume::FileFormat f) {
  switch (f) {
    case volume::FileFormat::kNifti:
      return "nifti";
    case volume::FileFormat::kNrrd:
      return "nrrd";
    case volume::FileFormat::kMetaImage:
      return "metaimage";
  }
  return "?";
}

std::string SignalName(int sig) {
  const char* d = ::sigdescr_np(sig);
  const char* n = ::sigabbrev_np(sig);
  return absl::StrCat("signal ", sig, n ? absl::StrCat(" SIG", n) : "",
                      d ? absl::StrCat(": ", d) : "");
}

// The first line of the decoder's stderr, cut short.
std::string FirstLine(const std::string& err) {
  std::string line = err.substr(0, err.find('\n'));
  if (line.size() > 300) line = line.substr(0, 300) + "...";
  return line;
}

}  // namespace

std::string DescribeLimits(const DecoderOptions& o) {
  return absl::StrFormat("%d MiB of memory, %d s of CPU, %d open files, %.0f s of wall time",
                         o.memory_mib, o.cpu_seconds, o.max_open_files, o.wall_seconds);
}

absl::StatusOr<volume::Volume> DecodeIsolated(const DecoderOptions& options,
                                              volume::FileFormat format, const std::string& input,
                                              const std::string& scratch, int64_t max_dim,
                                              int64_t max_voxels) {
  const std::string binary =
      options.binary.empty() ? BesideExecutable("ddm-decode") : options.binary;
  const std::string name = volume::FileFormatName(format);
  const std::string dim = absl::StrCat(max_dim), voxels = absl::StrCat(max_voxels);
  std::vector<const char*> argv = {binary.c_str(),  FormatArg(format), input.c_str(),
                                   scratch.c_str(), dim.c_str(),       voxels.c_str(),
                                   nullptr};
  // Everything the child needs, prepared before fork (no allocation after it).
  const bool sanitized = IsSanitizedBinary(binary);
  const std::vector<std::string> env_strings = DecoderEnvironment(options.memory_mib, sanitized);
  std::vector<const char*> envp;
  for (const std::string& e : env_strings) envp.push_back(e.c_str());
  envp.push_back(nullptr);
  const rlim_t memory = static_cast<rlim_t>(options.memory_mib) << 20;
  const rlim_t cpu = static_cast<rlim_t>(options.cpu_seconds);
  const rlim_t files = static_cast<rlim_t>(options.max_open_files);
  const rlim_t output = static_cast<rlim_t>(max_voxels) * 4 + (1 << 20);
  int pipe_fds[2];
  if (::pipe2(pipe_fds, O_CLOEXEC) != 0) {
    return absl::InternalError(absl::StrCat("pipe: ", std::strerror(errno)));
  }
  ::unlink(scratch.c_str());
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(pipe_fds[0]);
    ::close(pipe_fds[1]);
    return absl::InternalError(absl::StrCat("fork: ", std::strerror(errno)));
  }
  if (pid == 0) {
    // The child: limits, stderr to the pipe, nothing else open, then the decoder.
    const struct rlimit as {
      memory, memory
    }, cpu_limit{cpu, cpu + 2}, nofile{files, files}, fsize{output, output}, core{0, 0};
    if (!sanitized) ::setrlimit(RLIMIT_AS, &as);
    ::setrlimit(RLIMIT_CPU, &cpu_limit);
    ::setrlimit(RLIMIT_NOFILE, &nofile);
    ::setrlimit(RLIMIT_FSIZE, &fsize);
    ::setrlimit(RLIMIT_CORE, &core);
    const int null = ::open("/dev/null", O_RDWR);
    ::dup2(null, 0);
    ::dup2(null, 1);
    ::dup2(pipe_fds[1], 2);
    ::close_range(3, ~0U, 0);
    // Default dispositions and no blocked signals (the server blocks SIGTERM for sigwait).
    sigset_t none;
    sigemptyset(&none);
    ::sigprocmask(SIG_SETMASK, &none, nullptr);
    ::execve(argv[0], const_cast<char* const*>(argv.data()), const_cast<char* const*>(envp.data()));
    _exit(127);
  }
  ::close(pipe_fds[1]);
  // Read its stderr (bounded) until it closes, or the wall-time limit passes.
  std::string err;
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::milliseconds(static_cast<int64_t>(options.wall_seconds * 1e3));
  bool timed_out = false;
  while (true) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
                          deadline - std::chrono::steady_clock::now())
                          .count();
    if (left <= 0) {
      timed_out = true;
      break;
    }
    struct pollfd p {
      pipe_fds[0], POLLIN, 0
    };
    const int r = ::poll(&p, 1, static_cast<int>(std::min<int64_t>(left, 1000)));
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) continue;
    char buf[4096];
    const ssize_t n = ::read(pipe_fds[0], buf, sizeof(buf));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;  // EOF: the decoder has exited (or closed stderr).
    if (err.size() < 16384) err.append(buf, static_cast<size_t>(n));
  }
  ::close(pipe_fds[0]);
  if (timed_out) ::kill(pid, SIGKILL);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  struct Cleanup {
    const std::string& path;
    ~Cleanup() { ::unlink(path.c_str()); }
  } cleanup{scratch};
  const std::string what = absl::StrCat("chunk: the ", name, " decoder");
  if (timed_out) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s took longer than %.0f s and was stopped (limits: %s)", what,
                        options.wall_seconds, DescribeLimits(options)));
  }
  if (WIFSIGNALED(status)) {
    const int sig = WTERMSIG(status);
    if (sig == SIGXCPU) {
      return absl::InvalidArgumentError(absl::StrCat(
          what, " exceeded its CPU limit of ", options.cpu_seconds, " s (", SignalName(sig), ")"));
    }
    if (sig == SIGKILL) {
      return absl::InvalidArgumentError(
          absl::StrCat(what, " was killed (", SignalName(sig), ": past its CPU limit of ",
                       options.cpu_seconds, " s, or by the system for memory)"));
    }
    if (sig == SIGXFSZ) {
      return absl::InvalidArgumentError(
          absl::StrCat(what, " exceeded its output size limit (", SignalName(sig), ")"));
    }
    return absl::InvalidArgumentError(absl::StrCat(what, " crashed on this file (", SignalName(sig),
                                                   "); the server is unaffected"));
  }
  const int code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  const std::string reason = FirstLine(err);
  switch (code) {
    case 0:
      break;
    case 2:
      return absl::InvalidArgumentError(absl::StrCat("chunk: ", reason));
    case 3:  // Over a limit the server passed: per axis (max_volume_dim) or in all.
      return absl::ResourceExhaustedError(absl::StrCat(
          reason, absl::StrContains(reason, "per axis") ? " (the server's max_volume_dim)"
                                                        : " (the server's max_volume_voxels)"));
    case 4:
      return absl::InvalidArgumentError(
          absl::StrCat(what, " ran out of memory (limit ", options.memory_mib, " MiB)"));
    case 127:
      return absl::InternalError(absl::StrCat("cannot run the decoder ", binary));
    default:
      return absl::InvalidArgumentError(
          absl::StrCat(what, " failed (exit ", code, ")", reason.empty() ? "" : ": ", reason));
  }
  auto v = ReadDecodedVolume(scratch, max_voxels);
  if (!v.ok()) return absl::InvalidArgumentError(absl::StrCat(what, ": ", v.status().message()));
  return v;
}

}  // namespace ddm::server
