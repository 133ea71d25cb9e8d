// Fuzzes request validation: any bytes as a CreateSessionRequest (as gRPC would parse them),
// then SpecFromRequest under the default server limits. A request it accepts must respect the
// limits it promises (seed count, labels, names; a material to grow), whatever the bytes.
#include <cstdint>
#include <cstdlib>

#include "ddm/engine/seeds.h"
#include "ddm/v1/segmentation.pb.h"
#include "proto_convert.h"
#include "server_limits.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  ddm::v1::CreateSessionRequest request;
  if (!request.ParseFromArray(data, static_cast<int>(size))) return 0;
  const ddm::server::ServerLimits limits;
  auto spec = ddm::server::SpecFromRequest(request, limits);
  if (spec.ok()) {
    if (spec->seeds.size() > static_cast<size_t>(ddm::server::kMaxSeeds) ||
        spec->name.size() > ddm::server::kMaxNameBytes) {
      std::abort();
    }
    bool material = !spec->labels_volume_id.empty();
    for (const auto& s : spec->seeds) {
      // Label 0: a background example.
      if (s.label < 0 || s.label > ddm::engine::kMaxLabel) std::abort();
      material |= s.label > 0;
    }
    if (!material) std::abort();
  }
  return 0;
}
