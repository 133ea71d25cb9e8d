// Image filters the velocity models need, computed with ITK in physical units.
#ifndef DDM_VOLUME_FILTERS_H_
#define DDM_VOLUME_FILTERS_H_

#include <functional>

#include "absl/status/statusor.h"
#include "ddm/volume/image.h"

namespace ddm::volume {

// Both filters poll `stop` (optional) at ITK's progress reports and end with CancelledError
// once it returns true.

// |∇(G_σ ∗ I)|: ITK's recursive Gaussian derivative filters, σ in mm (> 0), on the same grid.
absl::StatusOr<Volume> GradientMagnitude(const Volume& image, double sigma_mm,
                                         const std::function<bool()>& stop = {});

// G_σ ∗ I, σ in mm (> 0), on the same grid: a separable convolution with the sampled Gaussian
// out to ±4σ along each axis, the border voxels repeated beyond the image (up to σ = 8 voxels;
// wider: ITK's recursive Gaussian, whose cost does not grow with σ). A segmentation's setup on
// a 256³ volume: 1.23 s with ITK's filter on one thread, 0.32 s with this one.
absl::StatusOr<Volume> GaussianSmooth(const Volume& image, double sigma_mm,
                                      const std::function<bool()>& stop = {});

}  // namespace ddm::volume

#endif  // DDM_VOLUME_FILTERS_H_
