// The file ddm-decode writes and the server reads back: a decoded volume (its frame and float32
// voxels) in a fixed little-endian layout, checked on reading (the decoder is not trusted more
// than it has to be).
#ifndef DDM_SERVER_DECODE_DECODED_VOLUME_H_
#define DDM_SERVER_DECODE_DECODED_VOLUME_H_

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "ddm/volume/image.h"

namespace ddm::server {

absl::Status WriteDecodedVolume(const std::string& path, const volume::Volume& v);
// InvalidArgument when the file is not exactly one decoded volume of at most `max_voxels`.
absl::StatusOr<volume::Volume> ReadDecodedVolume(const std::string& path, int64_t max_voxels);

}  // namespace ddm::server

#endif  // DDM_SERVER_DECODE_DECODED_VOLUME_H_
