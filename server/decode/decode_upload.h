// What ddm-decode does with one uploaded file, as a function: the header check, ITK's read, and
// the checks of what ITK returned (a frame that validates, finite voxels). The binary and the
// upload fuzzers call the same code.
#ifndef DDM_SERVER_DECODE_DECODE_UPLOAD_H_
#define DDM_SERVER_DECODE_DECODE_UPLOAD_H_

#include <string>

#include "absl/status/statusor.h"
#include "ddm/volume/format_check.h"
#include "ddm/volume/image.h"

namespace ddm::server {

// Decodes the file at `path` as `format` within `limits` (external data files are refused
// whatever `limits` says). InvalidArgument names what is wrong; ResourceExhausted: over limits.
absl::StatusOr<volume::Volume> DecodeUpload(const std::string& path, volume::FileFormat format,
                                            const volume::FormatLimits& limits);

}  // namespace ddm::server

#endif  // DDM_SERVER_DECODE_DECODE_UPLOAD_H_
