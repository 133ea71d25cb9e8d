// Grids on the wire (ddm.v1.Grid) ↔ image frames (volume::ImageFrame): the one conversion the
// server and the client share. Validation names the field.
#ifndef DDM_WIRE_GRID_H_
#define DDM_WIRE_GRID_H_

#include <string>

#include "absl/status/statusor.h"
#include "ddm/v1/segmentation.pb.h"
#include "ddm/volume/image.h"

namespace ddm::wire {

// InvalidArgument naming `field` (e.g. "header.grid.size[1] must be >= 1"). Empty spacing,
// origin and direction take 1 mm, 0 and the identity.
absl::StatusOr<volume::ImageFrame> FrameFromGrid(const ddm::v1::Grid& grid,
                                                 const std::string& field);
// Every field filled in.
ddm::v1::Grid GridFromFrame(const volume::ImageFrame& frame);

}  // namespace ddm::wire

#endif  // DDM_WIRE_GRID_H_
