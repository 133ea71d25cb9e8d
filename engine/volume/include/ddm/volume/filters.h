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

// G_σ ∗ I: ITK's recursive Gaussian smoothing, σ in mm (> 0), on the same grid.
absl::StatusOr<Volume> GaussianSmooth(const Volume& image, double sigma_mm,
                                      const std::function<bool()>& stop = {});

}  // namespace ddm::volume

#endif  // DDM_VOLUME_FILTERS_H_
