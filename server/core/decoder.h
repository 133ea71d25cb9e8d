// Decoding an uploaded image file in a process of its own (ddm-decode), under limits on memory,
// CPU time, open files and output size: whatever the bytes do to the header checks or to ITK
// (abort, segfault, exhaust memory, spin), the answer is an error for that upload, never the
// server's death.
#ifndef DDM_SERVER_CORE_DECODER_H_
#define DDM_SERVER_CORE_DECODER_H_

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "ddm/volume/format_check.h"
#include "ddm/volume/image.h"

namespace ddm::server {

struct DecoderOptions {
  // The decoder executable; empty: `ddm-decode` beside the running executable.
  std::string binary;
  // Address-space limit of the decoder process (RLIMIT_AS; its RSS limit in sanitizer builds), MiB.
  int64_t memory_mib = 4096;
  // CPU time limit of the decoder process (RLIMIT_CPU), s.
  int cpu_seconds = 120;
  // Open file descriptors of the decoder process (RLIMIT_NOFILE).
  int max_open_files = 32;
  // Wall time after which the decoder is killed, s.
  double wall_seconds = 300;
};

// The limits a decoder run was given, for its error messages and the documentation.
std::string DescribeLimits(const DecoderOptions& options);

// Decodes `input` (a file of `format`, named with its extension) with the decoder under its
// limits; `scratch` is a path for the decoded voxels (removed before returning). Errors:
// InvalidArgument naming `chunk` for bad input and for every failure of the decoder (a crash,
// a limit), ResourceExhausted for dims over `max_dim`/`max_voxels`, Internal when the decoder
// cannot be started.
absl::StatusOr<volume::Volume> DecodeIsolated(const DecoderOptions& options,
                                              volume::FileFormat format, const std::string& input,
                                              const std::string& scratch, int64_t max_dim,
                                              int64_t max_voxels);

}  // namespace ddm::server

#endif  // DDM_SERVER_CORE_DECODER_H_
