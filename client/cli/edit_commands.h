// `ddm edit`, `ddm pause|resume|step|rewind`: EditSession requests from the command line — seeds
// and erasers in --seed_space coordinates, parameters by name (--set region_weight=2).
#ifndef DDM_CLIENT_CLI_EDIT_COMMANDS_H_
#define DDM_CLIENT_CLI_EDIT_COMMANDS_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "ddm/v1/segmentation.pb.h"
#include "ddm/volume/image.h"

namespace ddm::client {

// The edits --add_seed, --erase, --add_example, --set and --clear ask for, in that order (seed
// balls in `space` — lps, ras or voxel — on `frame`, the session's volume). InvalidArgument names
// the flag and its text; an empty list when none was given.
absl::StatusOr<std::vector<ddm::v1::Edit>> EditsFromFlags(const volume::ImageFrame& frame,
                                                          const std::string& space);

// "name=value" into `params`: `name` is a field of SegmentationParameters, of its `forces` or of
// its `convergence` (the first that has it; or a dotted path, "forces.region_weight"), `value` a
// number, true/false, an intensity model kind (auto, gaussian, mixture, parzen), or for balloon
// "LABEL:SPEED[,LABEL:SPEED...]". InvalidArgument names the text, with the nearest names.
absl::Status ApplySet(const std::string& text, ddm::v1::SegmentationParameters* params);

// The control edits: "pause", "resume", "step" (args: [N], default 1) and "rewind" (args:
// ITERATION). InvalidArgument for a bad word.
absl::StatusOr<ddm::v1::Edit> ControlEdit(const std::string& verb,
                                          const std::vector<std::string>& args);

}  // namespace ddm::client

#endif  // DDM_CLIENT_CLI_EDIT_COMMANDS_H_
