// Incremental SHA-256 (OpenSSL): the wire contract's checksum of upload and result payloads,
// shared by the server and the client.
#ifndef DDM_WIRE_SHA256_H_
#define DDM_WIRE_SHA256_H_

#include <memory>
#include <string>

#include "absl/strings/string_view.h"

namespace ddm::wire {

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

}  // namespace ddm::wire

#endif  // DDM_WIRE_SHA256_H_
