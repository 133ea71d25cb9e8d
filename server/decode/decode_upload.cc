// DecodeUpload: ddm's header check and ITK's read (one pass, in ReadVolume), then the checks of
// the result.
#include "decode_upload.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "ddm/volume/volume_io.h"

namespace ddm::server {

absl::StatusOr<volume::Volume> DecodeUpload(const std::string& path, volume::FileFormat format,
                                            const volume::FormatLimits& limits) {
  volume::FormatLimits checked = limits;
  checked.allow_external_data = false;
  auto image = volume::ReadVolume(path, format, checked);
  if (!image.ok()) return image.status();
  if (image->voxels.empty() || image->voxels.size() != image->frame.num_voxels()) {
    return absl::InvalidArgumentError("the decoded volume has no voxels");
  }
  if (auto s = image->frame.Validate("the decoded volume"); !s.ok()) return s;
  for (size_t i = 0; i < image->voxels.size(); ++i) {
    if (!std::isfinite(image->voxels[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat("voxel ", i, " is not finite (NaN or infinite)"));
    }
  }
  return image;
}

}  // namespace ddm::server
