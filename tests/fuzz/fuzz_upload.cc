// Fuzzes the decoding of one uploaded file, exactly as ddm-decode runs it (DecodeUpload: ddm's
// header check, ITK's read, the checks of the result), for the format DDM_FUZZ_FORMAT (nifti,
// nrrd or metaimage; one binary per format). Any status is fine; a crash, a sanitizer report, a
// leak or a volume that breaks DecodeUpload's promises is a bug.
#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "ddm/volume/format_check.h"
#include "decode_upload.h"

namespace {

using ddm::volume::FileFormat;

constexpr FileFormat kFormat = FileFormat::DDM_FUZZ_FORMAT;

// The input goes to a file of the format's usual name in a directory of this process's own (the
// decoder reads files, as the server hands it one).
const std::string& InputPath() {
  static const std::string path = [] {
    const char* tmp = std::getenv("TMPDIR");
    const std::string dir =
        std::string(tmp ? tmp : "/tmp") + "/ddm-fuzz-" + std::to_string(getpid());
    mkdir(dir.c_str(), 0700);
    const char* ext = kFormat == FileFormat::kNifti  ? "upload.nii"
                      : kFormat == FileFormat::kNrrd ? "upload.nrrd"
                                                     : "upload.mha";
    return dir + "/" + ext;
  }();
  return path;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // Gzip NIfTI goes to a .nii.gz name, as the server names it (ITK's reader decides by it).
  static const std::string gz_path = InputPath() + ".gz";
  const bool gzip =
      kFormat == FileFormat::kNifti && size >= 2 && data[0] == 0x1f && data[1] == 0x8b;
  const std::string& path = gzip ? gz_path : InputPath();
  FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) std::abort();
  if (size > 0 && std::fwrite(data, 1, size, f) != size) std::abort();
  std::fclose(f);
  ddm::volume::FormatLimits limits;  // Small, so that one input cannot take the fuzzer's memory.
  limits.max_dim = 256;
  limits.max_voxels = int64_t{1} << 20;
  auto v = ddm::server::DecodeUpload(path, kFormat, limits);
  if (v.ok()) {
    // What DecodeUpload promises about a volume it returns.
    const auto& s = v->frame.size;
    if (s[0] <= 0 || s[1] <= 0 || s[2] <= 0 || s[0] > limits.max_dim || s[1] > limits.max_dim ||
        s[2] > limits.max_dim || static_cast<int64_t>(v->voxels.size()) > limits.max_voxels) {
      std::abort();
    }
    for (float x : v->voxels) {
      if (!std::isfinite(x)) std::abort();
    }
  }
  return 0;
}
