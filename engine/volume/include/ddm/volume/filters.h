// Image filters the velocity models need, computed with ITK in physical units.
#ifndef DDM_VOLUME_FILTERS_H_
#define DDM_VOLUME_FILTERS_H_

#include "absl/status/statusor.h"
#include "ddm/volume/image.h"

namespace ddm::volume {

// |∇(G_σ ∗ I)|: ITK's recursive Gaussian derivative filters, σ in mm (> 0), on the same grid.
absl::StatusOr<Volume> GradientMagnitude(const Volume& image, double sigma_mm);

// G_σ ∗ I: ITK's recursive Gaussian smoothing, σ in mm (> 0), on the same grid.
absl::StatusOr<Volume> GaussianSmooth(const Volume& image, double sigma_mm);

}  // namespace ddm::volume

#endif  // DDM_VOLUME_FILTERS_H_
