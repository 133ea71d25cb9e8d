// A stand-in for ddm-decode that misbehaves on purpose, chosen by the input file's content
// ("abort", "segv", "memory", "cpu", "hang", "files", "output"), to test that ddm-server survives
// each way a decoder can fail and answers INVALID_ARGUMENT for that upload only.
#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <new>
#include <sstream>
#include <string>
#include <vector>

int main(int argc, char** argv) {
  if (argc < 4) return 1;
  std::ifstream in(argv[2]);
  std::stringstream s;
  s << in.rdbuf();
  const std::string mode = s.str().substr(0, s.str().find('\n'));
  if (mode.find("abort") != std::string::npos) std::abort();
  if (mode.find("segv") != std::string::npos) {
    volatile int* p = nullptr;
    *p = 1;
  }
  if (mode.find("memory") != std::string::npos) {
    try {
      std::vector<char*> blocks;
      for (int i = 0; i < 1 << 20; ++i) {  // Up to 64 TiB: the address-space limit stops it.
        char* b = new char[64 << 20];
        std::memset(b, 1, 64 << 20);
        blocks.push_back(b);
      }
    } catch (const std::bad_alloc&) {
      std::fprintf(stderr, "out of memory\n");
      return 4;
    }
  }
  if (mode.find("cpu") != std::string::npos) {
    volatile uint64_t x = 0;
    while (true) x = x + 1;
  }
  if (mode.find("hang") != std::string::npos) {
    while (true) pause();
  }
  if (mode.find("files") != std::string::npos) {
    for (int i = 0; i < 100000; ++i) {
      if (open("/dev/null", O_RDONLY) < 0) {
        std::fprintf(stderr, "open #%d: %s\n", i, std::strerror(errno));
        return 5;
      }
    }
  }
  if (mode.find("output") != std::string::npos) {
    signal(SIGXFSZ, SIG_DFL);
    FILE* f = std::fopen(argv[3], "wb");
    std::vector<char> block(1 << 20, 'x');
    for (int i = 0; i < 1 << 16; ++i) std::fwrite(block.data(), 1, block.size(), f);
  }
  std::fprintf(stderr, "misbehaving_decoder: no mode\n");
  return 1;
}
