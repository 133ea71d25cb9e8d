// Slice overlays for a quick look at a result: a slice of the volume in grey with the label
// boundaries drawn in colour, written as PNG (through ITK's PNG writer).
#ifndef DDM_VOLUME_OVERLAY_H_
#define DDM_VOLUME_OVERLAY_H_

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "ddm/volume/image.h"

namespace ddm::volume {

// Display colour of a label.
struct LabelColour {
  int32_t label = 1;
  std::array<uint8_t, 3> rgb = {255, 0, 0};
};

// The default colour of a label (a fixed palette, cycling).
std::array<uint8_t, 3> DefaultColour(int32_t label);

// Writes the middle slice across index axis `axis` (2: axial, the i-j plane at k = size/2;
// 1: coronal, i-k; 0: sagittal, j-k) of `image` in grey (window: 1st to 99th percentile of the
// slice), with the voxels on a label boundary of `labels` (same grid) in their label's colour
// (`colours`, else DefaultColour). Pixels are square: the slice is resampled (nearest) to its
// smaller spacing, magnified to about 512 pixels across; the higher index of the vertical axis is
// at the top. InvalidArgument when the grids differ.
absl::Status WriteOverlayPng(const std::string& path, const Volume& image, const LabelImage& labels,
                             int axis, const std::vector<LabelColour>& colours = {});

}  // namespace ddm::volume

#endif  // DDM_VOLUME_OVERLAY_H_
