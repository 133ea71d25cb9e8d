// The decoder's filesystem isolation (server/decode/sandbox.h), in a forked child that confines
// itself exactly as ddm-decode does: it reads its input and writes its output, and every other
// open, create, list or exec fails, including the server's tokens file next to the input.
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <filesystem>
#include <fstream>
#include <string>

#include "gtest/gtest.h"
#include "sandbox.h"
#include "server_test_util.h"

namespace ddm::server {
namespace {

// Runs `body` in a child after RestrictToFiles(input, output); the child's exit status.
template <typename Body>
int InSandbox(const std::string& input, const std::string& output, Body body) {
  const pid_t pid = fork();
  if (pid == 0) {
    if (!RestrictToFiles(input, output).ok()) _exit(100);
    _exit(body());
  }
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST(SandboxTest, TheDecoderReachesItsTwoFilesAndNothingElse) {
  if (!LandlockAbi().ok()) GTEST_SKIP() << "no Landlock in this kernel: " << LandlockAbi().status();
  const std::filesystem::path dir = ::ddm::server::testing::FreshTestDir("ddm_sandbox_");
  const std::string input = (dir / "upload.nii").string(), output = (dir / "out.ddmvol").string(),
                    tokens = (dir / "tokens").string();
  std::ofstream(input) << "the upload";
  std::ofstream(output) << "";
  std::ofstream(tokens) << "0123456789abcdef0123 alice\n";
  // Each probe's exit code: 0 as expected, k the k-th probe failed.
  EXPECT_EQ(InSandbox(input, output,
                      [&] {
                        char buf[16];
                        const int in = ::open(input.c_str(), O_RDONLY);
                        if (in < 0 || ::read(in, buf, sizeof(buf)) != 10) return 1;
                        const int out = ::open(output.c_str(), O_WRONLY | O_TRUNC);
                        if (out < 0 || ::write(out, "decoded", 7) != 7) return 2;
                        return 0;
                      }),
            0);
  EXPECT_EQ(std::filesystem::file_size(output), 7u);
  // What a parser bug could try.
  const std::string passwd = "/etc/passwd", created = (dir / "new").string();
  EXPECT_EQ(InSandbox(input, output,
                      [&] {
                        if (::open(tokens.c_str(), O_RDONLY) >= 0 || errno != EACCES) return 1;
                        if (::open(passwd.c_str(), O_RDONLY) >= 0) return 2;
                        if (::open(input.c_str(), O_WRONLY) >= 0) return 3;   // Read only.
                        if (::open(output.c_str(), O_RDONLY) >= 0) return 4;  // Write only.
                        if (::open(created.c_str(), O_WRONLY | O_CREAT, 0600) >= 0) return 5;
                        if (::open(dir.c_str(), O_RDONLY | O_DIRECTORY) >= 0) return 6;
                        if (::unlink(input.c_str()) == 0) return 7;
                        execl("/bin/true", "true", static_cast<char*>(nullptr));
                        return 42;  // exec failed, as it must (/bin/true would exit 0).
                      }),
            42);
  EXPECT_FALSE(std::filesystem::exists(created));
  EXPECT_TRUE(std::filesystem::exists(input));
  // Truncating another file (ABI 3), connecting to a local TCP port (ABI 4), signalling the
  // parent, i.e. the server (ABI 6): refused where the kernel's Landlock has them.
  const int abi = *LandlockAbi();
  const int listener = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr = {};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof(addr);
  ASSERT_EQ(::bind(listener, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0);
  ASSERT_EQ(::listen(listener, 1), 0);
  ASSERT_EQ(::getsockname(listener, reinterpret_cast<sockaddr*>(&addr), &len), 0);
  EXPECT_EQ(InSandbox(input, output,
                      [&] {
                        if (abi >= 3 && ::truncate(tokens.c_str(), 0) == 0) return 1;
                        if (abi >= 4) {
                          const int s = ::socket(AF_INET, SOCK_STREAM, 0);
                          if (::connect(s, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0)
                            return 2;
                        }
                        if (abi >= 6 && ::kill(::getppid(), 0) == 0) return 3;
                        return 0;
                      }),
            0);
  ::close(listener);
  EXPECT_GT(std::filesystem::file_size(tokens), 0u);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace ddm::server
