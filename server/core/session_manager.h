// SessionManager: the replica's volumes and sessions (plain C++, no gRPC). A bounded pool of
// workers runs the evolutions (sessions beyond the workers wait their turn and share them in time
// slices); every session checkpoints under <data_dir>/sessions and is resumed after a restart.
#ifndef DDM_SERVER_CORE_SESSION_MANAGER_H_
#define DDM_SERVER_CORE_SESSION_MANAGER_H_

#include <atomic>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "ddm/engine/interrupt.h"
#include "ddm/storage/v1/storage.pb.h"
#include "ddm/volume/image.h"
#include "server_limits.h"
#include "session.h"
#include "session_spec.h"
#include "volume_store.h"

namespace ddm::server {

struct ManagerOptions {
  // Directory of volumes, sessions and checkpoints; created if missing.
  std::string data_dir;
  // This replica's id: the prefix of every volume and session id it creates.
  std::string replica_id = "r0";
  // Worker threads running evolutions (one session per worker at a time). A session running
  // alone also uses the idle workers' share: its iterations run on workers / sessions threads.
  int workers = 2;
  ServerLimits limits;
  // How uploaded files are decoded (ddm-decode, its limits).
  DecoderOptions decoder;
  // Iterations between checkpoints of a running session (also at its end and on shutdown).
  int checkpoint_every = 10;
  // A worker moves on to a waiting session after this much wall time on one, s.
  double slice_seconds = 1.0;
  // Sessions that are not running and were not used for this long are deleted, s.
  double idle_ttl_seconds = 7 * 24 * 3600;
  // Iterations whose model states a session keeps in memory for EditSession's rewind (0: none).
  int rewind_depth = 32;
  // Memory one session's rewind states may take, MiB (its latest state is always kept).
  double rewind_mib = 128;
};

// A session's result: its latest (final, after it ended) snapshot and label image.
struct SessionResult {
  std::shared_ptr<const SnapshotEntry> snapshot;
  volume::LabelImage labels;  // On the volume's grid (empty when not asked for).
};

class SessionManager {
 public:
  // Opens the data directory, recovers stored volumes and sessions (queued and running ones are
  // queued again from their last checkpoint) and starts the workers.
  static absl::StatusOr<std::unique_ptr<SessionManager>> Open(const ManagerOptions& options);
  ~SessionManager();

  VolumeStore& volumes() { return volumes_; }
  // Sessions whose last checkpoint failed (the server's health is NOT_SERVING while any is).
  int FailingCheckpoints();
  const ManagerOptions& options() const { return options_; }

  // Builds the session's model at iteration 0 (slow: call it off RPC threads). NOT_FOUND for an
  // unknown volume; RESOURCE_EXHAUSTED at max_sessions; InvalidArgument from the engine. The
  // build stops early, with CANCELLED, once `abandoned` (optional: the caller went away) returns
  // true, and with UNAVAILABLE when the manager shuts down.
  absl::StatusOr<ddm::v1::Session> Create(const std::string& owner, SessionSpec spec,
                                          const std::function<bool()>& abandoned = {});
  // NOT_FOUND when unknown or owned by another token.
  absl::StatusOr<std::shared_ptr<Session>> Find(const std::string& owner, const std::string& id);
  // Queues a CREATED session for evolution; other states are left as they are.
  absl::StatusOr<ddm::v1::Session> Start(const std::string& owner, const std::string& id);
  absl::StatusOr<ddm::v1::Session> Cancel(const std::string& owner, const std::string& id);
  absl::Status Delete(const std::string& owner, const std::string& id);
  std::vector<ddm::v1::Session> List(const std::string& owner);
  // The latest snapshot and (if `labels`) the label image rasterised on the volume's grid.
  absl::StatusOr<SessionResult> Result(const std::string& owner, const std::string& id,
                                       bool labels);
  // EditSession (see the proto): the edits applied between two iterations, all or none, as one
  // revision; durable (checkpointed) and visible (published) before it returns.
  // `abandoned` (optional): the caller went away; checked once the session's lock is held,
  // before anything changes (CANCELLED).
  absl::StatusOr<ddm::v1::EditSessionResponse> Edit(const std::string& owner,
                                                    const ddm::v1::EditSessionRequest& request,
                                                    const std::function<bool()>& abandoned = {});
  // FAILED_PRECONDITION while a session uses the volume.
  absl::Status DeleteVolume(const std::string& owner, const std::string& id);

  // Deletes sessions idle for longer than the TTL (the janitor calls it periodically).
  int EvictIdle();
  // Writes again the failed checkpoints of sessions that no worker runs (the janitor calls it).
  void RetryCheckpoints();
  // Stops the workers after their current iteration, checkpoints every session (running ones
  // resume on the next start) and closes the snapshot buffers. Idempotent.
  void Shutdown();
  // Sessions waiting for or running on a worker.
  int active_sessions();
  // Model builds that stopped before their end (the caller went away, or shutdown).
  int64_t builds_stopped() const { return builds_stopped_.load(); }

 private:
  explicit SessionManager(const ManagerOptions& options);
  absl::Status Recover();
  absl::StatusOr<std::shared_ptr<Session>> Build(const std::string& id, const std::string& owner,
                                                 SessionSpec spec, int64_t created_unix_ms,
                                                 const engine::ShouldStop& stop);
  // A stored session rebuilt from its checkpoint.
  absl::StatusOr<std::shared_ptr<Session>> Restore(const ddm::storage::v1::StoredSession& stored,
                                                   const SessionSpec& spec,
                                                   const ddm::storage::v1::Checkpoint& cp);
  // The options a session's model is rebuilt with from a state (Segmentation::FromState): the
  // spec's, with its examples volume, example balls, seeds as examples and channels, as Build
  // gave them to the model.
  absl::StatusOr<engine::SegmentationOptions> FullOptions(const std::string& owner,
                                                          const SessionSpec& spec,
                                                          const volume::Volume& image);
  // Pauses `s` (state PAUSED, published and checkpointed): out of the queue, and its worker, if
  // it has one, lets it go before its next iteration.
  void Park(Session& s) ABSL_EXCLUSIVE_LOCKS_REQUIRED(s.control_mu_);
  // Queues a paused, finished or cancelled `s` again (on its worker still: goes on there).
  void Revive(const std::shared_ptr<Session>& s) ABSL_EXCLUSIVE_LOCKS_REQUIRED(s->control_mu_);
  // Gives `s` its engine and publishes the first snapshot (final when `ended`).
  void Adopt(Session& s, std::unique_ptr<engine::Segmentation> seg, bool ended);
  // Writes the session's checkpoint; with `ending`, it records that end state instead of the
  // current one.
  absl::Status Checkpoint(Session& s, const EndState* ending = nullptr);
  // Puts `s` in the queue (its control_mu_ held: it is then scheduled).
  void Enqueue(std::shared_ptr<Session> s) ABSL_EXCLUSIVE_LOCKS_REQUIRED(s->control_mu_);
  // Ends a session in `ending`: the final checkpoint, then the final snapshot, then the state.
  void End(Session& s, const EndState& ending);
  void WorkerLoop();
  void JanitorLoop();
  // Runs `s` until it ends, is cancelled, the manager stops, or its slice ends with others
  // waiting (then it is queued again).
  void RunSlice(const std::shared_ptr<Session>& s);
  std::string SessionDir(const std::string& id) const;

  const ManagerOptions options_;
  VolumeStore volumes_;

  absl::Mutex mu_;
  std::map<std::string, std::shared_ptr<Session>> sessions_ ABSL_GUARDED_BY(mu_);
  std::deque<std::shared_ptr<Session>> queue_ ABSL_GUARDED_BY(mu_);
  int running_ ABSL_GUARDED_BY(mu_) = 0;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  bool shut_down_ ABSL_GUARDED_BY(mu_) = false;
  std::vector<std::thread> workers_;
  std::thread janitor_;
  std::atomic<bool> stop_builds_{false};  // Set first by Shutdown(): model builds end early.
  std::atomic<int64_t> builds_stopped_{0};
};

}  // namespace ddm::server

#endif  // DDM_SERVER_CORE_SESSION_MANAGER_H_
