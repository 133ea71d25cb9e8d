// EditSession's checks and request changes (plain protobuf, no gRPC): an edit's ball checked
// against the volume, and a SetParameters overlaid on a session's parameters.
#ifndef DDM_SERVER_CORE_EDITS_H_
#define DDM_SERVER_CORE_EDITS_H_

#include <string>

#include "absl/status/status.h"
#include "ddm/engine/geometry.h"
#include "ddm/engine/seeds.h"
#include "ddm/v1/segmentation.pb.h"

namespace ddm::server {

// Edits in one EditSession call at most.
inline constexpr int kMaxEditsPerCall = 256;
// Iterations of one step edit at most.
inline constexpr int kMaxStepIterations = 10000;

// The ball of an add_seed, add_example or erase edit at `field` ("edits[3].add_seed"): centre set,
// finite and inside `bounds`, radius finite and > 0, label in [min_label, kMaxLabel].
// INVALID_ARGUMENT names the field.
absl::Status CheckBall(const std::string& field, const ddm::v1::Vec3* center, double radius,
                       int64_t label, int64_t min_label, const engine::Box3& bounds);

// Overlays `set` on `params` as EditSession says: `set.clear` paths reset first, then every field
// set in `set.parameters` replaces the session's (a non-empty repeated field the whole list;
// message fields field by field). The fields that fix the model's sampling cannot change.
// INVALID_ARGUMENT names `field` + the bad path; `params` is unchanged then.
absl::Status OverlayParameters(const std::string& field, const ddm::v1::SetParameters& set,
                               ddm::v1::SegmentationParameters* params);

}  // namespace ddm::server

#endif  // DDM_SERVER_CORE_EDITS_H_
