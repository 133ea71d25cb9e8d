// SessionSpec: a validated CreateSession request in engine terms — what a session is built from
// at iteration 0, with the request itself kept for persistence and display.
#ifndef DDM_SERVER_CORE_SESSION_SPEC_H_
#define DDM_SERVER_CORE_SESSION_SPEC_H_

#include <string>
#include <vector>

#include "ddm/engine/seeds.h"
#include "ddm/engine/segmentation.h"
#include "ddm/v1/segmentation.pb.h"

namespace ddm::server {

struct SessionSpec {
  std::string volume_id;                          // The intensity volume.
  std::string labels_volume_id;                   // Initial label image (empty: seeds only).
  std::string examples_volume_id;                 // Training examples (empty: none).
  std::vector<std::string> channel_volume_ids;    // Further channels on volume_id's grid.
  std::vector<engine::SphereSeed> seeds;          // Label 0: background seeds (not painted).
  std::vector<engine::SphereSeed> example_balls;  // Balls of examples of any label (not painted).
  engine::SegmentationOptions options;            // Server limits applied to the caps.
  std::string name;
  ddm::v1::CreateSessionRequest request;  // The request as given (persisted).
};

}  // namespace ddm::server

#endif  // DDM_SERVER_CORE_SESSION_SPEC_H_
