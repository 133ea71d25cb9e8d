// Initial shapes of a deformable model: sphere seeds (label images are volume::LabelImage).
// The engine samples their boundaries and labels the cells.
#ifndef DDM_ENGINE_SEEDS_H_
#define DDM_ENGINE_SEEDS_H_

#include <cstdint>

#include "ddm/engine/geometry.h"

namespace ddm::engine {

// The largest material label (the range of ITK-SNAP's and DICOM SEG's label numbers). Seeds,
// label images and intensity models above it are refused.
inline constexpr int32_t kMaxLabel = 65535;

// A ball of material `label` (> 0). Where seeds overlap, the first listed seed wins.
struct SphereSeed {
  Vec3 center;          // Centre, mm.
  double radius = 1.0;  // Radius, mm; must be > 0.
  int32_t label = 1;    // Material; 1..kMaxLabel (0 is the background).
};

}  // namespace ddm::engine

#endif  // DDM_ENGINE_SEEDS_H_
