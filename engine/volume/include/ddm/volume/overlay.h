// Slice overlays for a quick look at a result, where people look: the volume resliced in patient
// orientation (axial, coronal, sagittal planes of LPS space, whatever the scan's direction
// matrix), in the radiological convention, square pixels at the physical aspect ratio, with the
// label boundaries in colour and the seeds drawn; single slices and montages, as PNG (ITK's
// PNG writer).
#ifndef DDM_VOLUME_OVERLAY_H_
#define DDM_VOLUME_OVERLAY_H_

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "ddm/volume/image.h"

namespace ddm::volume {

// Display colour of a label.
struct LabelColour {
  int32_t label = 1;
  std::array<uint8_t, 3> rgb = {255, 0, 0};
};

// The default colour of a label (a fixed palette, cycling).
std::array<uint8_t, 3> DefaultColour(int32_t label);

// The three patient planes. Radiological convention (as 3D Slicer, ITK-SNAP and most reading
// stations show them): axial — the patient's right on the image's left, anterior up; coronal —
// right on the left, superior up; sagittal — anterior on the left, superior up.
enum class PatientView { kAxial, kCoronal, kSagittal };
const char* PatientViewName(PatientView view);  // "axial", "coronal", "sagittal".
// The LPS axis normal to the view's plane (0: x, 1: y, 2: z).
int NormalAxis(PatientView view);

// A seed ball to draw (LPS mm): a yellow ring (255, 255, 0) where the slice cuts it.
struct SeedMark {
  Point3 center = {0, 0, 0};
  double radius = 1;
  int32_t label = 1;
};

struct OverlayOptions {
  std::vector<LabelColour> colours;  // Per label; others get DefaultColour.
  std::vector<SeedMark> seeds;       // Drawn where the slice cuts them.
  // The slice's larger side is magnified (by a whole factor, nearest neighbour) to about this
  // many pixels; 0 or less: one pixel per sample.
  int target_pixels = 512;
};

// An RGB picture, rows top to bottom.
struct RgbImage {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;  // width × height × 3.
  std::array<uint8_t, 3> At(int x, int y) const {
    const size_t i = 3 * (static_cast<size_t>(y) * width + x);
    return {rgb[i], rgb[i + 1], rgb[i + 2]};
  }
};

// The geometry of a reslice: sample (column c, row r), from the top left, is at the LPS point
// origin + (c + 0.5) · spacing · col + (r + 0.5) · spacing · row (col and row are ± unit axes).
struct SliceGrid {
  int width = 0, height = 0;
  double spacing = 1;  // mm per sample: the volume's smallest spacing.
  Point3 origin = {0, 0, 0}, col = {1, 0, 0}, row = {0, 1, 0};
  Point3 Sample(double c, double r) const;
};

// The plane of `view` through `through` (LPS mm), covering the volume's box (its voxels' outer
// faces) as seen in that plane.
SliceGrid SliceGridOf(const ImageFrame& frame, PatientView view, const Point3& through);

// `image` resliced on SliceGridOf(...) (trilinear; black outside the volume), grey over the 1st
// to 99th percentile of the samples inside, with the boundaries of `labels` (same grid; nearest
// voxel) in colour and the seeds' rings, magnified per options. InvalidArgument when the grids
// differ.
absl::StatusOr<RgbImage> RenderOverlay(const Volume& image, const LabelImage& labels,
                                       PatientView view, const Point3& through,
                                       const OverlayOptions& options = {});

// The intensities a display maps to black and white: the 1st and 99th percentiles of (about
// 2^20 of) the voxels.
std::array<float, 2> DisplayWindow(const Volume& image);

// A grey reslice on SliceGridOf(...): one byte per sample (rows top to bottom), `window` mapped
// to 0..255, black outside the volume.
struct GreySlice {
  SliceGrid grid;
  std::vector<uint8_t> grey;  // grid.width × grid.height.
};
GreySlice RenderGreySlice(const Volume& image, PatientView view, const Point3& through,
                          const std::array<float, 2>& window);

// RenderOverlay() written as a PNG (temp name, then rename).
absl::Status WriteOverlayPng(const std::string& path, const Volume& image, const LabelImage& labels,
                             PatientView view, const Point3& through,
                             const OverlayOptions& options = {});

// A montage: one row per view (axial, coronal, sagittal), `per_view` slices each, evenly from
// `lo` to `hi` (LPS mm: the box to cover, e.g. the labels') along the view's normal, through
// `through` otherwise; each tile magnified to about `tile_pixels`, 4 black pixels between.
absl::Status WriteMontagePng(const std::string& path, const Volume& image, const LabelImage& labels,
                             const Point3& through, const Point3& lo, const Point3& hi,
                             int per_view, int tile_pixels, const OverlayOptions& options = {});

// Writes `picture` as a PNG at `path`.
absl::Status WritePng(const std::string& path, const RgbImage& picture);

}  // namespace ddm::volume

#endif  // DDM_VOLUME_OVERLAY_H_
