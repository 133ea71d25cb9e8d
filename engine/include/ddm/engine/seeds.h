// Initial shapes of a deformable model: sphere seeds and label images.
// Both are plain values; the engine samples their boundaries and labels the cells.
#ifndef DDM_ENGINE_SEEDS_H_
#define DDM_ENGINE_SEEDS_H_

#include <array>
#include <cstdint>
#include <vector>

#include "ddm/engine/geometry.h"

namespace ddm::engine {

// A ball of material `label` (> 0). Where seeds overlap, the first listed seed wins.
struct SphereSeed {
  Vec3 center;          // Centre, mm.
  double radius = 1.0;  // Radius, mm; must be > 0.
  int32_t label = 1;    // Material; 1..N (0 is the background).
};

// A label image on a regular grid with a physical frame (the ITK convention):
// physical(i, j, k) = origin + direction * diag(spacing) * (i, j, k).
struct LabelGrid {
  std::array<int, 3> size = {0, 0, 0};          // Voxels along i, j, k.
  Vec3 origin;                                  // Centre of voxel (0,0,0), mm.
  Vec3 spacing = {1.0, 1.0, 1.0};               // Voxel size along i, j, k, mm; > 0.
  std::array<double, 9> direction = {1, 0, 0,   // Row-major 3x3 direction cosines
                                     0, 1, 0,   // (columns are the i, j, k axes);
                                     0, 0, 1};  // must be orthonormal.
  std::vector<int32_t> labels;                  // size[0]*size[1]*size[2], i fastest; >= 0.

  int32_t At(int i, int j, int k) const {
    return labels[(static_cast<size_t>(k) * size[1] + j) * size[0] + i];
  }
  // Physical position of continuous index (i, j, k).
  Vec3 IndexToPhysical(double i, double j, double k) const;
  // Continuous index of a physical position.
  Vec3 PhysicalToIndex(const Vec3& p) const;
  // Label of the voxel nearest to `p`; 0 outside the grid.
  int32_t LabelAtPhysical(const Vec3& p) const;
  // Axis-aligned bounding box of the voxel centres, mm.
  Box3 PhysicalBounds() const;
};

}  // namespace ddm::engine

#endif  // DDM_ENGINE_SEEDS_H_
