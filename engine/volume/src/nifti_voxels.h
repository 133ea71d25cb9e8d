// The voxels of a single-file NIfTI image (.nii, .nii.gz) without ITK: the file read at once,
// inflated in one pass (libdeflate, several times zlib's speed), converted to float exactly as
// ITK's NiftiImageIO and ImageFileReader convert them. ITK still reads the header (the frame).
#ifndef DDM_VOLUME_SRC_NIFTI_VOXELS_H_
#define DDM_VOLUME_SRC_NIFTI_VOXELS_H_

#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace ddm::volume::internal {

// The voxels of `path`, whose header CheckImageFile() accepted (a single-file NIfTI-1 or -2 of a
// scalar type, dims beyond the third 1), x fastest, as float: the stored values cast to float,
// or, when scl_slope is not 0 and (slope, inter) is not (1, 0), value · slope + inter in double
// (integer types through float first), as ITK's reader computes them. `check_finite`: a NaN or
// infinite result is InvalidArgument naming the voxel. Errors: InvalidArgument for truncated or
// corrupt data (a gzip member whose CRC or size does not match), NotFound. nullopt: not for this
// reader, ITK's is to read the file (a .hdr/.img pair, more inflated bytes than the header's
// voxels and 64 KiB of padding).
absl::StatusOr<std::optional<std::vector<float>>> ReadNiftiVoxels(const std::string& path,
                                                                  bool check_finite);

}  // namespace ddm::volume::internal

#endif  // DDM_VOLUME_SRC_NIFTI_VOXELS_H_
