// Tokens file parsing and bearer-token lookup.
#include "auth.h"

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"

namespace ddm::server {

absl::StatusOr<TokenTable> TokenTable::Load(const std::string& path) {
  std::ifstream in(path);
  if (!in) {
    return absl::InvalidArgumentError(
        absl::StrCat("--tokens_file ", path, ": cannot open (", std::strerror(errno), ")"));
  }
  TokenTable t;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    std::istringstream words(line);
    std::string token, name;
    words >> token >> name;
    if (token.empty() || token[0] == '#') continue;
    if (token.size() < 16) {
      return absl::InvalidArgumentError(absl::StrCat("--tokens_file ", path, ":", number,
                                                     ": tokens must have at least 16 characters"));
    }
    if (name.empty()) name = absl::StrCat("token", number);
    if (!t.tokens_.emplace(token, name).second) {
      return absl::InvalidArgumentError(
          absl::StrCat("--tokens_file ", path, ":", number, ": duplicate token"));
    }
  }
  if (t.tokens_.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("--tokens_file ", path, ": no tokens"));
  }
  return t;
}

absl::StatusOr<std::string> TokenTable::Authenticate(
    const grpc::CallbackServerContext& context) const {
  if (!enabled()) return std::string();
  const auto& md = context.client_metadata();
  auto it = md.find("authorization");
  if (it == md.end()) {
    return absl::UnauthenticatedError("missing `authorization: Bearer <token>` metadata");
  }
  absl::string_view value(it->second.data(), it->second.size());
  if (!absl::ConsumePrefix(&value, "Bearer ")) {
    return absl::UnauthenticatedError("the authorization metadata must be `Bearer <token>`");
  }
  auto t = tokens_.find(std::string(value));
  if (t == tokens_.end()) return absl::UnauthenticatedError("unknown token");
  return t->second;
}

}  // namespace ddm::server
