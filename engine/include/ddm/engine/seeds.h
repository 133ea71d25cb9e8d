// Initial shapes of a deformable model: sphere seeds (label images are volume::LabelImage).
// The engine samples their boundaries and labels the cells.
#ifndef DDM_ENGINE_SEEDS_H_
#define DDM_ENGINE_SEEDS_H_

#include <cstdint>

#include "ddm/engine/geometry.h"

namespace ddm::engine {

// A ball of material `label` (> 0). Where seeds overlap, the first listed seed wins.
struct SphereSeed {
  Vec3 center;          // Centre, mm.
  double radius = 1.0;  // Radius, mm; must be > 0.
  int32_t label = 1;    // Material; 1..N (0 is the background).
};

}  // namespace ddm::engine

#endif  // DDM_ENGINE_SEEDS_H_
