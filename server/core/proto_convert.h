// The one place that converts between the wire/storage protos and engine types: session
// requests (validated, naming the bad field; server limits applied), snapshots (optionally
// decimated), label images and checkpoints of the segmentation state.
#ifndef DDM_SERVER_CORE_PROTO_CONVERT_H_
#define DDM_SERVER_CORE_PROTO_CONVERT_H_

#include "absl/status/statusor.h"
#include "ddm/engine/model_state.h"
#include "ddm/engine/segmentation.h"
#include "ddm/engine/snapshot.h"
#include "ddm/storage/v1/storage.pb.h"
#include "ddm/v1/segmentation.pb.h"
#include "server_limits.h"
#include "session_spec.h"
#include "snapshot_buffer.h"

namespace ddm::server {

// Validates a CreateSession request (InvalidArgument naming the field, e.g.
// "parameters.convergence.window must be >= 1"; RESOURCE_EXHAUSTED when a cap exceeds a server
// limit) and converts it. Engine-level checks (seeds inside the volume...) come later.
absl::StatusOr<SessionSpec> SpecFromRequest(const ddm::v1::CreateSessionRequest& request,
                                            const ServerLimits& limits);

ddm::v1::StopReason StopReasonToProto(engine::StopReason r);
engine::StopReason StopReasonFromProto(ddm::v1::StopReason r);
// `topology`: whether the components, χ and non-manifold counts were measured (else absent).
void LabelStatsToProto(const engine::LabelStats& s, bool topology, ddm::v1::LabelStats* out);
engine::LabelStats LabelStatsFromProto(const ddm::v1::LabelStats& s);

// The engine snapshot's mesh and measurements into `out` (session fields are the caller's).
// stats_only leaves the mesh out; decimation_cell > 0 decimates it.
void SnapshotToProto(const engine::Snapshot& s, const ddm::v1::SnapshotOptions& options,
                     ddm::v1::Snapshot* out);

// A published entry as a stream message: the snapshot plus the session's fields; `skipped` is
// the number of iterations this stream did not receive since its previous message.
void SnapshotEntryToProto(const SnapshotEntry& e, const std::string& session_id,
                          const std::string& replica_id, const ddm::v1::SnapshotOptions& options,
                          int64_t skipped, ddm::v1::Snapshot* out);

void SegmentationStateToProto(const engine::SegmentationState& s,
                              ddm::storage::v1::SegmentationState* out);
absl::StatusOr<engine::SegmentationState> SegmentationStateFromProto(
    const ddm::storage::v1::SegmentationState& s);

}  // namespace ddm::server

#endif  // DDM_SERVER_CORE_PROTO_CONVERT_H_
