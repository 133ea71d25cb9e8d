// Segmentation metrics: Dice overlap per label between label images, and the symmetric Hausdorff
// distance between an interface mesh and a reference label boundary.
#ifndef DDM_ENGINE_METRICS_H_
#define DDM_ENGINE_METRICS_H_

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "ddm/engine/interface_mesh.h"
#include "ddm/volume/image.h"

namespace ddm::engine {

struct LabelDice {
  int32_t label = 0;
  double dice = 0.0;             // 2|A∩B| / (|A| + |B|), in [0, 1].
  int64_t voxels_result = 0;     // |A|.
  int64_t voxels_reference = 0;  // |B|.
};

// Dice of every label > 0 present in either image. The two must share their grid.
absl::StatusOr<std::vector<LabelDice>> DiceScores(const volume::LabelImage& result,
                                                  const volume::LabelImage& reference);

// Symmetric Hausdorff distance (mm) between the boundary surface of `label` in `mesh` (the
// triangles with that label on one side) and the boundary of `label` in `reference` (sampled at
// the midpoints between 6-adjacent voxel centres of which one has the label). NotFound when
// either boundary is empty.
absl::StatusOr<double> HausdorffDistance(const InterfaceMesh& mesh, int32_t label,
                                         const volume::LabelImage& reference);

}  // namespace ddm::engine

#endif  // DDM_ENGINE_METRICS_H_
