// Bearer-token authentication: a tokens file maps tokens to stable owner ids; every call's
// `authorization: Bearer <token>` metadata names its owner, who sees only what that owner id
// created. Without a tokens file every caller is the anonymous owner "".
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
  // One entry per line, "<token> <owner-id> [display name]": the token (>= 16 characters), the
  // owner id that owns everything the token creates ([A-Za-z0-9._-], 1 to 64 characters, unique
  // in the file: revoking a line never hands its data to anyone, and a new token for the same
  // id gets it back) and an optional name. Blank lines and lines starting with '#' are ignored.
  // InvalidArgument names the file and the line.
  static absl::StatusOr<TokenTable> Load(const std::string& path);

  bool enabled() const { return !tokens_.empty(); }
  int size() const { return static_cast<int>(tokens_.size()); }
  // Whether some entry has this owner id.
  bool HasOwner(const std::string& owner) const {
    for (const auto& [token, id] : tokens_) {
      if (id == owner) return true;
    }
    return false;
  }
  // The caller's owner id; UNAUTHENTICATED when tokens are on and the metadata is missing,
  // malformed or unknown.
  absl::StatusOr<std::string> Authenticate(const grpc::CallbackServerContext& context) const;

 private:
  std::map<std::string, std::string> tokens_;  // Token → owner id.
};

}  // namespace ddm::server

#endif  // DDM_SERVER_RPC_AUTH_H_
