// Incremental SHA-256 (OpenSSL) for upload and result payloads.
#ifndef DDM_SERVER_CORE_SHA256_H_
#define DDM_SERVER_CORE_SHA256_H_

#include <memory>
#include <string>

#include "absl/strings/string_view.h"

namespace ddm::server {

class Sha256 {
 public:
  Sha256();
  ~Sha256();
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;
  void Update(absl::string_view data);
  // The 32-byte digest; the object is finished afterwards.
  std::string Finish();
  // One-shot digest.
  static std::string Of(absl::string_view data);

 private:
  struct Ctx;
  std::unique_ptr<Ctx> ctx_;
};

// Lower-case hex of a binary string.
std::string ToHex(absl::string_view bytes);

}  // namespace ddm::server

#endif  // DDM_SERVER_CORE_SHA256_H_
