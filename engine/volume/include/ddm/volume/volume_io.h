// Reading and writing images through ITK: NIfTI (.nii, .nii.gz), NRRD (.nrrd, .nhdr),
// MetaImage (.mha, .mhd) and DICOM series (a directory), with their full physical frame.
#ifndef DDM_VOLUME_VOLUME_IO_H_
#define DDM_VOLUME_VOLUME_IO_H_

#include <string>

#include "absl/status/statusor.h"
#include "ddm/volume/format_check.h"
#include "ddm/volume/image.h"

namespace ddm::volume {

// Registers ITK's NIfTI, NRRD, MetaImage and GDCM IO factories (once per process). Every function
// below does it; call it before using ITK's own readers or writers directly.
void RegisterItkImageIo();

// Reads a 3D scalar image of any pixel type as float. `path` is a file or a directory holding
// one DICOM series. Errors name the file and the reason: NotFound (no such file),
// InvalidArgument (unreadable or unsupported format, vector pixels, not 3-D).
absl::StatusOr<Volume> ReadVolume(const std::string& path);
// The same for a file that must be of `format`, its header checked against `limits` (over them:
// ResourceExhausted) — an upload, with no data file allowed.
absl::StatusOr<Volume> ReadVolume(const std::string& path, FileFormat format,
                                  const FormatLimits& limits);

// As ReadVolume(path), but a NIfTI file's voxel bytes are left to ITK, not checked (missing
// bytes read as zeros, NaN voxels pass; the header is checked): one inflate, not two, for a
// caller that has the same file checked elsewhere (a client whose server decodes its upload).
absl::StatusOr<Volume> ReadVolumeUnchecked(const std::string& path);

// The frame of the image ReadVolume(path) would return, from its header only (our header check
// and ITK's image information; the voxels are neither read nor checked), for a caller that
// needs the grid before the voxels (a client placing seeds while it uploads). NRRD and
// MetaImage files are checked with their data, as by ReadVolume. A directory (a DICOM series):
// Unimplemented (read the volume instead).
absl::StatusOr<ImageFrame> ReadImageFrame(const std::string& path);

// Reads a 3D scalar image as integer labels (values must be integers >= 0).
absl::StatusOr<LabelImage> ReadLabelImage(const std::string& path);

// Writes in the format given by the file name's extension (.nii, .nii.gz, .nrrd, .mha, ...).
absl::Status WriteVolume(const std::string& path, const Volume& volume);
absl::Status WriteLabelImage(const std::string& path, const LabelImage& labels);

}  // namespace ddm::volume

#endif  // DDM_VOLUME_VOLUME_IO_H_
