// Checks an image file's header before any reader (ITK) sees it: single-file NIfTI-1/-2
// (.nii, .nii.gz), NRRD (.nrrd) and MetaImage (.mha). A file that passes names no other file,
// has positive dims within the limits, finite non-degenerate geometry, and holds (after
// decompression, which is bounded by the size the header implies) every byte of its voxels.
#ifndef DDM_VOLUME_FORMAT_CHECK_H_
#define DDM_VOLUME_FORMAT_CHECK_H_

#include <array>
#include <cstdint>
#include <string>

#include "absl/status/statusor.h"

namespace ddm::volume {

enum class FileFormat { kNifti, kNrrd, kMetaImage };

// Returns "NIfTI", "NRRD" or "MetaImage".
const char* FileFormatName(FileFormat format);

struct FormatLimits {
  // Largest size along any axis, voxels (over it: ResourceExhausted).
  int64_t max_dim = 4096;
  // Largest number of voxels (over it: ResourceExhausted).
  int64_t max_voxels = int64_t{1} << 31;
  // Whether a header may name a separate data file (.nhdr/.mhd read by the client from its
  // user's own files). Never for uploads: a server must read nothing but the uploaded bytes.
  bool allow_external_data = false;
  // Whether a NIfTI file's voxel bytes are read (every byte present, none NaN or infinite).
  // false: its header, extensions and (uncompressed) size only, for a caller that scans the
  // data beside ITK's read of it. NRRD and MetaImage data are always read in full first: ITK's
  // readers can loop for ever on a bad compressed stream.
  bool check_data = true;
};

// What a checked header says about its image.
struct FormatInfo {
  FileFormat format = FileFormat::kNifti;
  std::array<int64_t, 3> size = {0, 0, 0};  // Voxels along i, j, k.
  int bytes_per_voxel = 0;                  // Of the stored pixel type.
  bool compressed = false;                  // gzip / zlib data.
  bool external_data = false;               // The voxels are in another file (allowed only by
                                            // FormatLimits::allow_external_data; not checked).
  int64_t data_bytes = 0;                   // size[0]·size[1]·size[2]·bytes_per_voxel.
};

// Checks the file at `path`, which must be of `format`. Errors: InvalidArgument naming the
// format and the header field ("NIfTI header: srow_x[0] is not finite", "NRRD header: 'data file'
// names another file", "MetaImage: 1200 of 4096 data bytes (truncated)"), ResourceExhausted for
// sizes over `limits`, NotFound when the file does not exist.
absl::StatusOr<FormatInfo> CheckImageFile(const std::string& path, FileFormat format,
                                          const FormatLimits& limits = {});

// The format of a single-file image from its first bytes (gzip is taken for NIfTI), or
// InvalidArgument.
absl::StatusOr<FileFormat> SniffImageFile(const std::string& path);

}  // namespace ddm::volume

#endif  // DDM_VOLUME_FORMAT_CHECK_H_
