// Fuzzes checkpoint loading, the path a restarting server takes for every session it finds on
// disk: bytes as a storage Checkpoint, SegmentationStateFromProto, Segmentation::FromState onto
// the fixture image, then two iterations. A corrupt or hostile checkpoint must be an error (the
// server marks that session FAILED), never a crash, a hang or an unbounded allocation.
#include <cstdint>
#include <cstdlib>

#include "ddm/storage/v1/storage.pb.h"
#include "fuzz_fixture.h"
#include "proto_convert.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  ddm::storage::v1::Checkpoint cp;
  if (!cp.ParseFromArray(data, static_cast<int>(size))) return 0;
  auto state = ddm::server::SegmentationStateFromProto(cp.segmentation());
  if (!state.ok()) return 0;
  static const ddm::engine::SegmentationOptions options = ddm::fuzz::FixtureOptions();
  auto seg = ddm::engine::Segmentation::FromState(ddm::fuzz::FixtureImage(), options, *state);
  if (!seg.ok()) return 0;
  for (int i = 0; i < 2; ++i) {
    auto r = (*seg)->Step();
    if (!r.ok() || *r != ddm::engine::StopReason::kRunning) break;
  }
  return 0;
}
