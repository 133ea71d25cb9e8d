// The server's resource limits (all flags of ddm-server). Requests beyond them are refused with
// RESOURCE_EXHAUSTED; per-session caps bound a runaway model.
#ifndef DDM_SERVER_CORE_SERVER_LIMITS_H_
#define DDM_SERVER_CORE_SERVER_LIMITS_H_

#include <cstddef>
#include <cstdint>

namespace ddm::server {

// Sizes of one request's parts (not flags: no honest request comes near them).
inline constexpr size_t kMaxNameBytes = 256;       // Session and volume names.
inline constexpr int kMaxSeeds = 4096;             // Seeds of one session.
inline constexpr int kMaxListedParameters = 256;   // Sizing regions, intensity models, balloons.
inline constexpr int kMaxCoarseLevels = 16;        // Coarse-to-fine levels before the final one.
inline constexpr int kMaxLabelDescriptions = 256;  // Named labels of one session.

struct ServerLimits {
  // Largest upload payload, bytes.
  int64_t max_volume_bytes = int64_t{2} << 30;
  // Largest volume size along one axis, voxels.
  int max_volume_dim = 2048;
  // Largest number of voxels of one volume.
  int64_t max_volume_voxels = int64_t{512} * 512 * 512;
  // All stored volumes together (their payloads as uploaded), bytes.
  int64_t max_storage_bytes = int64_t{16} << 30;
  // Sessions held by the replica, in any state.
  int max_sessions = 64;
  // Per owner (token entry): sessions held, and stored plus uploading volume bytes, so that one
  // token cannot lock the others out.
  int max_sessions_per_owner = 16;
  int64_t max_storage_bytes_per_owner = int64_t{4} << 30;
  // Per-session caps: iterations, interface vertices, evolution wall time (s).
  int max_iterations = 20000;
  int64_t max_vertices = 2'000'000;
  double max_session_seconds = 4 * 3600;
};

}  // namespace ddm::server

#endif  // DDM_SERVER_CORE_SERVER_LIMITS_H_
