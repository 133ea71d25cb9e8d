// Session: one segmentation on the server — its spec, its engine (one per session, run by one
// worker at a time), its state and its snapshot buffer. The SessionManager drives it.
#ifndef DDM_SERVER_CORE_SESSION_H_
#define DDM_SERVER_CORE_SESSION_H_

#include <atomic>
#include <cstdint>
#include <deque>
#include <memory>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "ddm/engine/segmentation.h"
#include "ddm/v1/segmentation.pb.h"
#include "ddm/volume/image.h"
#include "session_spec.h"
#include "snapshot_buffer.h"
#include "volume_store.h"

namespace ddm::server {

// A state of the session's model after one of its iterations, kept for EditSession's rewind.
struct RewindEntry {
  int64_t iteration = 0;            // The iteration it is the state after.
  engine::SegmentationState state;  // Exact (FromState rebuilds it).
  size_t bytes = 0;                 // About what it takes in memory.
};

// The state a session ends in, before it is made visible.
struct EndState {
  ddm::v1::SessionState state;  // FINISHED, CANCELLED or FAILED.
  std::string error;            // Why it failed; empty otherwise.
};

class Session {
 public:
  Session(std::string id, std::string owner, SessionSpec spec, int64_t created_unix_ms,
          std::string replica_id, std::shared_ptr<const volume::Volume> volume);

  const std::string& id() const { return id_; }
  const std::string& owner() const { return owner_; }
  const std::string& replica_id() const { return replica_id_; }
  const SessionSpec& spec() const { return spec_; }
  SnapshotBuffer& buffer() { return buffer_; }

  // The session as GetSession shows it.
  ddm::v1::Session Info() const;
  ddm::v1::SessionState state() const;
  bool ended() const;
  // EditSession's revision: edits applied so far.
  int64_t revision() const;
  // The request as the edits made it (the creation request before any).
  ddm::v1::CreateSessionRequest request() const;
  // Deleted (by DeleteSession or idle eviction): its buffer is closed for good.
  bool deleted() const { return deleted_; }
  // Marks the session as used now (idle eviction counts from the last use).
  void Touch();
  absl::Time last_used() const;

 private:
  friend class SessionManager;

  // Publishes the engine's current snapshot with the session's fields (engine_mu_ held).
  void PublishLocked(bool final) ABSL_EXCLUSIVE_LOCKS_REQUIRED(engine_mu_);
  // The engine's current snapshot with the session's fields, or with `ending`'s state. The
  // labels' topology is measured when `topology`, `final` or a subscriber wants it.
  std::shared_ptr<SnapshotEntry> MakeEntryLocked(bool final, const EndState* ending,
                                                 bool topology = false)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(engine_mu_);
  // Sets the end state and makes `final_entry` (if any) the latest snapshot in one step: whoever
  // sees one sees the other (GetSession, ListSessions, a stream's final snapshot).
  void EndWith(std::shared_ptr<SnapshotEntry> final_entry, const EndState& ending);
  void SetState(ddm::v1::SessionState state, std::string error = "");

  // Keeps the model's state after the current iteration in the rewind ring (engine_mu_ held):
  // at most `depth` entries and about `max_bytes`, the oldest dropped first (the newest is
  // always kept).
  void RememberLocked(int depth, size_t max_bytes) ABSL_EXCLUSIVE_LOCKS_REQUIRED(engine_mu_);
  // The ring's entry for `iteration`, or null.
  const RewindEntry* RewindEntryLocked(int64_t iteration) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(engine_mu_);

  const std::string id_, owner_;
  const SessionSpec spec_;  // As created (the volumes it uses never change).
  const int64_t created_unix_ms_;
  const std::string replica_id_;
  const std::shared_ptr<const volume::Volume> volume_;  // The segmentation refers to it.
  // The stored volumes it was made from, pinned against deletion for the session's lifetime.
  std::vector<std::shared_ptr<const VolumePin>> pins_;
  SnapshotBuffer buffer_;
  std::atomic<bool> cancel_{false};
  std::atomic<bool> deleted_{false};

  // Held by the worker for each of its iterations (with what follows it: the snapshot, the
  // checkpoint, the end) and by EditSession for all of a call's edits, so that edits apply
  // between two iterations. Taken before engine_mu_, mu_ and the manager's lock.
  absl::Mutex control_mu_ ABSL_ACQUIRED_BEFORE(engine_mu_);
  // Callers waiting for control_mu_ other than the worker, which lets them in first (it takes
  // the lock again right after each iteration: absl::Mutex is not fair, and an edit waited
  // minutes behind a running session).
  std::atomic<int> controllers_waiting_{0};
  // control_mu_ for a scope, taken ahead of the worker.
  class ABSL_SCOPED_LOCKABLE ControlLock {
   public:
    explicit ControlLock(Session* s) ABSL_EXCLUSIVE_LOCK_FUNCTION(s->control_mu_) : s_(s) {
      ++s->controllers_waiting_;
      s->control_mu_.Lock();
      --s->controllers_waiting_;
    }
    ~ControlLock() ABSL_UNLOCK_FUNCTION() { s_->control_mu_.Unlock(); }

   private:
    Session* const s_;
  };
  // The worker's condition for taking control_mu_.
  static bool NoControllerWaits(Session* s) { return s->controllers_waiting_.load() == 0; }
  // In the manager's queue or on a worker (a session is never in both, nor on two workers).
  bool scheduled_ ABSL_GUARDED_BY(control_mu_) = false;
  // EditSession paused it: its worker lets it go at its next iteration.
  bool pause_requested_ ABSL_GUARDED_BY(control_mu_) = false;

  mutable absl::Mutex mu_;
  ddm::v1::SessionState state_ ABSL_GUARDED_BY(mu_) = ddm::v1::SESSION_STATE_CREATED;
  int64_t revision_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t steps_left_ ABSL_GUARDED_BY(mu_) = 0;                 // Of an EditSession step (0: none).
  ddm::v1::CreateSessionRequest request_ ABSL_GUARDED_BY(mu_);  // As the edits made it.
  std::string error_ ABSL_GUARDED_BY(mu_);
  int64_t checkpoint_iteration_ ABSL_GUARDED_BY(mu_) = -1;
  int64_t checkpoint_failures_ ABSL_GUARDED_BY(mu_) = 0;
  std::string checkpoint_error_ ABSL_GUARDED_BY(mu_);  // Empty once a checkpoint succeeds.
  absl::Time checkpoint_logged_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
  absl::Time last_used_ ABSL_GUARDED_BY(mu_);

  // Held by the worker during an iteration, and by readers of the model (results).
  mutable absl::Mutex engine_mu_ ABSL_ACQUIRED_AFTER(mu_);
  std::unique_ptr<engine::Segmentation> segmentation_ ABSL_GUARDED_BY(engine_mu_);
  // The rewind ring: the model's states after its last iterations, oldest first.
  std::deque<RewindEntry> ring_ ABSL_GUARDED_BY(engine_mu_);
  size_t ring_bytes_ ABSL_GUARDED_BY(engine_mu_) = 0;
  std::atomic<int64_t> rewind_from_{-1};  // ring_.front().iteration (-1: empty), for Info().
};

}  // namespace ddm::server

#endif  // DDM_SERVER_CORE_SESSION_H_
