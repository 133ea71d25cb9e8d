// The one mapping from absl::Status (engine, session manager) to grpc::Status.
#ifndef DDM_SERVER_RPC_STATUS_MAP_H_
#define DDM_SERVER_RPC_STATUS_MAP_H_

#include <grpcpp/support/status.h>

#include "absl/status/status.h"

namespace ddm::server {

// Same code (the numeric values agree), same message.
grpc::Status ToGrpcStatus(const absl::Status& status);

}  // namespace ddm::server

#endif  // DDM_SERVER_RPC_STATUS_MAP_H_
