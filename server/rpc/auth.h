// Bearer-token authentication: a tokens file maps tokens to owner names; every call's
// `authorization: Bearer <token>` metadata names its owner. Without a tokens file every caller
// is the anonymous owner "".
#ifndef DDM_SERVER_RPC_AUTH_H_
#define DDM_SERVER_RPC_AUTH_H_

#include <grpcpp/server_context.h>

#include <map>
#include <string>

#include "absl/status/statusor.h"

namespace ddm::server {

class TokenTable {
 public:
  // No tokens: authentication is off.
  TokenTable() = default;
  // One token per line, "<token> <name>" (the name defaults to the token's line number);
  // blank lines and lines starting with '#' are ignored. InvalidArgument names the file and line.
  static absl::StatusOr<TokenTable> Load(const std::string& path);

  bool enabled() const { return !tokens_.empty(); }
  // The caller's owner name; UNAUTHENTICATED when tokens are on and the metadata is missing,
  // malformed or unknown.
  absl::StatusOr<std::string> Authenticate(const grpc::CallbackServerContext& context) const;

 private:
  std::map<std::string, std::string> tokens_;  // Token → owner name.
};

}  // namespace ddm::server

#endif  // DDM_SERVER_RPC_AUTH_H_
