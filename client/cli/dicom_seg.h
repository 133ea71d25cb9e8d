// DICOM SEG output: a label image on the grid of the DICOM series it was segmented from, as a
// binary DICOM Segmentation object (DCMTK's dcmseg) that references the series' images, with one
// segment per label, its name and colour: what PACS viewers, OHIF and 3D Slicer load beside it.
#ifndef DDM_CLIENT_CLI_DICOM_SEG_H_
#define DDM_CLIENT_CLI_DICOM_SEG_H_

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "ddm/volume/image.h"

namespace ddm::client {

// One image of the source series, as a SEG frame references it.
struct DicomSourceImage {
  std::string file;
  std::string sop_class_uid, sop_instance_uid;
  // The frames' Image Position (Patient): the image's as it wrote it when that is a valid DS
  // (viewers match frames to images by it), else the grid's slice position.
  std::array<std::string, 3> position;
};

// The source series of a DICOM SEG, matched slice by slice to the grid it was read into.
struct DicomSource {
  std::string dir;
  volume::ImageFrame grid;  // What the slices were matched to.
  std::string patient_id, study_instance_uid, series_instance_uid;
  std::vector<DicomSourceImage> slices;   // slices[k]: the image at the grid's slice k.
  std::string character_set;              // The first image's Specific Character Set.
  bool lossy = false;                     // An image was lossy compressed ("01"),
  std::string lossy_ratio, lossy_method;  // with these ratio and method (when given).
};

// Reads the headers of the DICOM files in `dir` (pixel data is not loaded) and matches each of
// `grid`'s slices to the one image of the series there: the same rows and columns, orientation
// within 1e-3 and position within 0.05 voxel. InvalidArgument naming `dir` or the file when a
// slice has no image, two images claim one slice, an image of the series fits no slice, or a
// UID is not one. Files that are not DICOM images (a README, a DICOMDIR, a report) are skipped.
// Run before anything is uploaded, so a series that cannot take a SEG is refused first.
absl::StatusOr<DicomSource> ReadDicomSource(const std::string& dir, const volume::ImageFrame& grid);

struct DicomSegment {
  int32_t label = 1;  // The voxels of this label form the segment.
  // Segment Label: the first 64 characters, a backslash as '/', control characters as spaces;
  // outside ASCII only when the series is ASCII or UTF-8 (the SEG is then UTF-8), else '?'.
  std::string name;
  std::array<uint8_t, 3> rgb = {255, 0, 0};  // Recommended display colour (sRGB).
};

struct DicomSegOptions {
  std::string series_description = "ddm segmentation";  // Series Description of the SEG.
  std::string algorithm = "ddm";      // Segment Algorithm Name (the segments are AUTOMATIC).
  std::string software_version = "";  // Software Versions of the equipment.
};

// What WriteDicomSeg wrote: its segments (labels with at least one voxel, in `segments` order)
// and frames (one per segment and slice where it has voxels; empty frames are left out).
struct DicomSegInfo {
  int segments = 0;
  int frames = 0;
};

// Writes `labels` (on the grid `source` was matched to) to `path` as a binary DICOM SEG in the
// study, patient and frame of reference of the source series. Labels not in `segments` are left
// out; InvalidArgument when no segment has a voxel, Internal when DCMTK refuses (its message).
absl::StatusOr<DicomSegInfo> WriteDicomSeg(const DicomSource& source,
                                           const volume::LabelImage& labels,
                                           const std::vector<DicomSegment>& segments,
                                           const std::string& path,
                                           const DicomSegOptions& options = {});

}  // namespace ddm::client

#endif  // DDM_CLIENT_CLI_DICOM_SEG_H_
