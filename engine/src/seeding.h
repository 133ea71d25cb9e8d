// Initial point samples: the surfaces of sphere seeds and the label boundaries of a label image,
// at the target edge length, never exactly co-spherical (a deterministic jitter).
#ifndef DDM_ENGINE_SRC_SEEDING_H_
#define DDM_ENGINE_SRC_SEEDING_H_

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "ddm/engine/geometry.h"
#include "ddm/engine/interrupt.h"
#include "ddm/engine/seeds.h"
#include "ddm/engine/sizing_field.h"

namespace ddm::engine::internal {

// A deterministic hash of an integer to [0, 1).
double HashUnit(uint64_t key);

// The label of the first seed containing p (strictly inside), or 0.
int32_t SeedLabelAt(const std::vector<SphereSeed>& seeds, const Vec3& p);

// Samples of every seed's sphere at spacing h (a Fibonacci lattice with a radial jitter of
// `jitter`*h), without those that are not on the boundary of the seeds' union (inside an
// earlier seed, or inside a later seed of the same label). Samples outside `domain` are
// projected onto its boundary; samples closer than h/2 to an earlier one are dropped.
// Cancelled once `stop` returns true (polled every few thousand samples).
absl::StatusOr<std::vector<Vec3>> SampleSpheres(const std::vector<SphereSeed>& seeds,
                                                const SizingField& sizing, const Box3& domain,
                                                double jitter, const ShouldStop& stop = {});

// Samples of the boundaries between labels of `image`: points on the segments joining centres
// of 6-adjacent voxels of different labels (jittered along the segment), thinned so that no two
// kept samples are closer than 0.6 h. Cancelled once `stop` returns true (polled per slice).
absl::StatusOr<std::vector<Vec3>> SampleLabelBoundaries(const volume::LabelImage& image,
                                                        const SizingField& sizing,
                                                        const Box3& domain,
                                                        const ShouldStop& stop = {});

}  // namespace ddm::engine::internal

#endif  // DDM_ENGINE_SRC_SEEDING_H_
