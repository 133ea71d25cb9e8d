// Tokens file parsing and bearer-token lookup.
#include "auth.h"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "absl/strings/ascii.h"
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
  std::map<std::string, int> owner_lines;  // Owner id → its line, for duplicates.
  std::string line;
  int number = 0;
  auto bad = [&](absl::string_view why) {
    return absl::InvalidArgumentError(absl::StrCat("--tokens_file ", path, ":", number, ": ", why));
  };
  while (std::getline(in, line)) {
    ++number;
    std::istringstream words(line);
    std::string token, owner;
    words >> token >> owner;
    if (token.empty() || token[0] == '#') continue;
    if (token.size() < 16) return bad("tokens must have at least 16 characters");
    if (owner.empty()) {
      return bad("no owner id: write '<token> <owner-id> [display name]'");
    }
    if (owner.size() > 64 || !std::all_of(owner.begin(), owner.end(), [](char c) {
          return absl::ascii_isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' ||
                 c == '-';
        })) {
      return bad("owner ids are 1 to 64 characters of A-Z a-z 0-9 . _ -");
    }
    if (const auto [it, added] = owner_lines.emplace(owner, number); !added) {
      return bad(absl::StrCat("owner id '", owner, "' is already on line ", it->second,
                              " (one line per owner id)"));
    }
    if (!t.tokens_.emplace(token, owner).second) return bad("duplicate token");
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
