// ddm-decode: decodes one uploaded image file, in a process of its own, for ddm-server (which
// starts it under limits on memory, CPU time, open files and output size; see
// server/core/decoder.h). It confines itself to its two files (Landlock, sandbox.h), checks the
// header with ddm's own parsers, reads the file with ITK, checks the voxels, and writes the
// decoded volume.
//
//   ddm-decode nifti|nrrd|metaimage INPUT OUTPUT MAX_DIM MAX_VOXELS
//
// Exit status: 0 written; 2 the input is invalid; 3 over MAX_DIM / MAX_VOXELS; 4 out of memory;
// 1 usage or an internal error. The reason is the first line on stderr.
#include <fcntl.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <new>
#include <string>

#include "absl/strings/numbers.h"
#include "absl/strings/str_replace.h"
#include "decode_upload.h"
#include "decoded_volume.h"
#include "sandbox.h"

namespace {

// The reason, without the server's file names (the input's temp path says nothing to a client).
std::string input_path;
int Fail(int code, const absl::Status& s) {
  std::string message(s.message());
  if (!input_path.empty()) message = absl::StrReplaceAll(message, {{input_path, "the upload"}});
  // ITK names its objects by address ("NiftiImageIO(0x5646d1a92710)"): not for clients.
  for (size_t at = message.find("(0x"); at != std::string::npos; at = message.find("(0x", at)) {
    const size_t end = message.find(')', at);
    if (end == std::string::npos) break;
    message.erase(at, end + 1 - at);
  }
  std::fprintf(stderr, "%s\n", message.c_str());
  return code;
}

int Run(int argc, char** argv) {
  using ddm::volume::FileFormat;
  int64_t max_dim = 0, max_voxels = 0;
  if (argc != 6 || !absl::SimpleAtoi(argv[4], &max_dim) ||
      !absl::SimpleAtoi(argv[5], &max_voxels)) {
    std::fprintf(stderr,
                 "usage: ddm-decode nifti|nrrd|metaimage INPUT OUTPUT MAX_DIM MAX_VOXELS\n");
    return 1;
  }
  const std::string kind = argv[1];
  FileFormat format;
  if (kind == "nifti") {
    format = FileFormat::kNifti;
  } else if (kind == "nrrd") {
    format = FileFormat::kNrrd;
  } else if (kind == "metaimage") {
    format = FileFormat::kMetaImage;
  } else {
    std::fprintf(stderr, "unknown format %s\n", argv[1]);
    return 1;
  }
  input_path = argv[2];
  // From here on, the input and the output are the only files this process can open.
  const int out = ::open(argv[3], O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (out < 0) return Fail(1, absl::InternalError("cannot create the output file"));
  ::close(out);
  if (auto s = ddm::server::RestrictToFiles(argv[2], argv[3]); !s.ok() && !absl::IsUnavailable(s)) {
    return Fail(1, s);
  }
  ddm::volume::FormatLimits limits;
  limits.max_dim = max_dim;
  limits.max_voxels = max_voxels;
  auto image = ddm::server::DecodeUpload(argv[2], format, limits);
  if (!image.ok()) return Fail(absl::IsResourceExhausted(image.status()) ? 3 : 2, image.status());
  if (auto s = ddm::server::WriteDecodedVolume(argv[3], *image); !s.ok()) return Fail(1, s);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return Run(argc, argv);
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "out of memory\n");
    return 4;
  }
}
