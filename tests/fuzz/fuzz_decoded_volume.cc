// Fuzzes the server's reading of the file ddm-decode hands back (ReadDecodedVolume): the server
// trusts a decoder that has just parsed hostile bytes no more than it must, so a corrupt file
// must be an error, never a crash or an allocation beyond max_voxels.
#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "decoded_volume.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = [] {
    const char* tmp = std::getenv("TMPDIR");
    const std::string dir =
        std::string(tmp ? tmp : "/tmp") + "/ddm-fuzz-" + std::to_string(getpid());
    mkdir(dir.c_str(), 0700);
    return dir + "/decoded.ddmvol";
  }();
  FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) std::abort();
  if (size > 0 && std::fwrite(data, 1, size, f) != size) std::abort();
  std::fclose(f);
  constexpr int64_t kMaxVoxels = int64_t{1} << 20;
  auto v = ddm::server::ReadDecodedVolume(path, kMaxVoxels);
  if (v.ok()) {
    if (v->voxels.size() != v->frame.num_voxels() ||
        static_cast<int64_t>(v->voxels.size()) > kMaxVoxels || !v->frame.Validate("v").ok()) {
      std::abort();
    }
    for (float x : v->voxels) {
      if (!std::isfinite(x)) std::abort();
    }
  }
  return 0;
}
