// Images on a regular grid with their physical frame (the ITK convention), as plain values:
// scalar volumes (float) and label images (int32). No ITK and no CGAL here.
#ifndef DDM_VOLUME_IMAGE_H_
#define DDM_VOLUME_IMAGE_H_

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"

namespace ddm::volume {

using Point3 = std::array<double, 3>;

// physical(i, j, k) = origin + direction · diag(spacing) · (i, j, k), in mm (LPS for medical
// images read by ITK). Index (0, 0, 0) is the centre of the first voxel.
struct ImageFrame {
  std::array<int, 3> size = {0, 0, 0};          // Voxels along i, j, k.
  Point3 origin = {0, 0, 0};                    // Centre of voxel (0, 0, 0), mm.
  Point3 spacing = {1, 1, 1};                   // Voxel size along i, j, k, mm.
  std::array<double, 9> direction = {1, 0, 0,   // Row-major 3×3 direction cosines; the
                                     0, 1, 0,   // columns are the i, j, k axes. Orthonormal
                                     0, 0, 1};  // (files: to single precision).

  size_t num_voxels() const { return static_cast<size_t>(size[0]) * size[1] * size[2]; }
  size_t Offset(int i, int j, int k) const {
    return (static_cast<size_t>(k) * size[1] + j) * size[0] + i;
  }
  Point3 IndexToPhysical(double i, double j, double k) const;
  // Continuous index of a physical point.
  Point3 PhysicalToIndex(const Point3& p) const;
  // Axis-aligned bounding box {lo, hi} of the voxel centres, mm.
  std::array<Point3, 2> PhysicalBounds() const;
  // Whether two frames describe the same grid (sizes equal, the rest within 1e-6 mm).
  bool SameGrid(const ImageFrame& other) const;
  // OK when this frame is `reference`'s grid: sizes equal, spacings and origins within 1e-4 of
  // the smallest spacing, direction cosines within 1e-4 (files of one co-registered series
  // written by different tools round their headers differently, e.g. NIfTI's float32
  // offsets). Else InvalidArgument "`what`: ..." naming what differs, with both values.
  absl::Status MatchesGrid(const ImageFrame& reference, const std::string& what) const;
  // OK, or InvalidArgument naming the field (`what`.size, .spacing, .origin, .direction).
  absl::Status Validate(const char* what) const;
};

template <typename T>
struct Image {
  ImageFrame frame;
  std::vector<T> voxels;  // frame.num_voxels() values, i fastest.

  T At(int i, int j, int k) const { return voxels[frame.Offset(i, j, k)]; }
  T& At(int i, int j, int k) { return voxels[frame.Offset(i, j, k)]; }
};

using Volume = Image<float>;        // Intensities.
using LabelImage = Image<int32_t>;  // Materials; 0 is background.

// Trilinear interpolation at a physical point; `outside` beyond the voxel centres' box.
float SampleTrilinear(const Volume& volume, const Point3& p, float outside = 0.0f);

// Label of the voxel nearest to a physical point; 0 outside the grid.
int32_t NearestLabel(const LabelImage& labels, const Point3& p);

}  // namespace ddm::volume

#endif  // DDM_VOLUME_IMAGE_H_
