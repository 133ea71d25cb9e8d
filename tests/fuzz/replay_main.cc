// The driver of the fuzz targets in builds without libFuzzer (GCC): runs LLVMFuzzerTestOneInput
// on every file given, or in the directories given, so that the seed corpus and every crash ever
// found are regression tests of the ordinary suite (and of its ASan + UBSan run).
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace {

int RunOne(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) {
    std::fprintf(stderr, "cannot read %s\n", p.c_str());
    return 1;
  }
  const std::string bytes((std::istreambuf_iterator<char>(in)), {});
  LLVMFuzzerTestOneInput(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  int failures = 0, inputs = 0;
  for (int i = 1; i < argc; ++i) {
    const std::filesystem::path arg = argv[i];
    std::vector<std::filesystem::path> files;
    if (std::filesystem::is_directory(arg)) {
      for (const auto& e : std::filesystem::recursive_directory_iterator(arg)) {
        if (e.is_regular_file()) files.push_back(e.path());
      }
    } else {
      files.push_back(arg);
    }
    for (const auto& f : files) {
      failures += RunOne(f);
      ++inputs;
    }
  }
  std::printf("%d inputs, %d unreadable\n", inputs, failures);
  // No inputs at all is a mistake (a wrong path), not a pass.
  return inputs == 0 || failures > 0 ? 1 : 0;
}
