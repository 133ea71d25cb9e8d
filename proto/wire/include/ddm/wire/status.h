// The one mapping between absl::Status (engine, session manager, client library) and
// grpc::Status (the wire), both ways: same code (the numbering is shared), same message.
#ifndef DDM_WIRE_STATUS_H_
#define DDM_WIRE_STATUS_H_

#include <grpcpp/support/status.h>

#include "absl/status/status.h"

namespace ddm::wire {

grpc::Status ToGrpcStatus(const absl::Status& status);
absl::Status FromGrpcStatus(const grpc::Status& status);

}  // namespace ddm::wire

#endif  // DDM_WIRE_STATUS_H_
