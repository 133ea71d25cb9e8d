// Label names and colours from the files the tools people use write: ITK-SNAP's label
// description file, 3D Slicer's colour table, and the segments of a Slicer segmentation
// (.seg.nrrd, its SegmentN_* header fields). Errors name the file and line or field.
#ifndef DDM_CLIENT_CLI_LABEL_FILES_H_
#define DDM_CLIENT_CLI_LABEL_FILES_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "seeds.h"

namespace ddm::client {

// An ITK-SNAP label description file (`IDX R G B A VIS MSH "LABEL"` lines, # comments; label 0
// "Clear Label" skipped) or a Slicer colour table (.ctbl / .txt: `value name R G B A`),
// told apart by their lines.
absl::StatusOr<std::vector<LabelInfo>> ReadLabelDescriptions(const std::string& path);

// Whether `path` names a Slicer segmentation (.seg.nrrd).
bool IsSlicerSegmentation(const std::string& path);

// One segment of a Slicer segmentation.
struct SlicerSegment {
  LabelInfo info;  // Name, its label value in the file, its colour.
  int layer = 0;   // Slicer stores overlapping segments in separate layers (a 4D file).
};

// The segments a .seg.nrrd header lists (SegmentN_Name, _LabelValue, _Color, _Layer).
// InvalidArgument when a segment lacks its name or value, or the file holds several layers
// (overlapping segments: export them as one labelmap in Slicer first).
absl::StatusOr<std::vector<SlicerSegment>> ReadSlicerSegments(const std::string& path);

}  // namespace ddm::client

#endif  // DDM_CLIENT_CLI_LABEL_FILES_H_
