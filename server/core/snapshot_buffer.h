// SnapshotBuffer: a session's latest snapshot and its subscribers. The evolution publishes every
// iteration and never waits: a subscriber that is busy simply finds a newer snapshot when it asks
// for the next one (at most one pending snapshot per session, never a queue).
#ifndef DDM_SERVER_CORE_SNAPSHOT_BUFFER_H_
#define DDM_SERVER_CORE_SNAPSHOT_BUFFER_H_

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <set>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "ddm/engine/segmentation.h"
#include "ddm/engine/snapshot.h"
#include "ddm/v1/segmentation.pb.h"

namespace ddm::server {

// A published snapshot with the session's fields at that moment.
struct SnapshotEntry {
  std::shared_ptr<const engine::Snapshot> snapshot;
  ddm::v1::SessionState state = ddm::v1::SESSION_STATE_CREATED;
  ddm::v1::StopReason stop_reason = ddm::v1::STOP_REASON_RUNNING;
  std::string error;                                      // When FAILED.
  bool final = false;                                     // The session has ended; nothing follows.
  int level = 0;                                          // Coarse-to-fine level...
  double level_edge_length = 0.0;                         // ... and its edge length, mm.
  double elapsed_seconds = 0.0;                           // Evolution wall time so far, s.
  int levels = 1;                                         // Coarse-to-fine levels in all.
  engine::Segmentation::ConvergenceProgress convergence;  // Of the current level.
  int64_t revision = 0;                                   // The session's edits it reflects.
  int64_t iteration() const { return snapshot ? snapshot->iteration : 0; }
};

class SnapshotBuffer {
 public:
  // Called after every Publish (with the new latest snapshot) and on Close (closed = true), on
  // the publishing thread and outside the buffer's lock; must be quick. A waker may still run
  // once after Unsubscribe returns (it was already on its way): guard what it captures.
  using Waker =
      std::function<void(const std::shared_ptr<const SnapshotEntry>& latest, bool closed)>;

  // Replaces the latest snapshot and wakes the subscribers.
  void Publish(std::shared_ptr<const SnapshotEntry> entry);
  // Publish in two steps, for a caller that makes the new snapshot visible together with a state
  // change of its own (under its own lock): Replace() swaps it in, Wake() then wakes the
  // subscribers (outside that lock: wakers may do real work).
  void Replace(std::shared_ptr<const SnapshotEntry> entry);
  void Wake();
  std::shared_ptr<const SnapshotEntry> Latest() const;
  // Ends every subscription: the server is shutting down (closed() is then true).
  void Close();
  bool closed() const;

  // Returns a handle for Unsubscribe. The waker is called once at once with the current state.
  // `topology`: the subscriber wants the labels' topology measured in the next snapshots.
  uint64_t Subscribe(Waker waker, bool topology = false);
  void Unsubscribe(uint64_t handle);
  int num_subscribers() const;
  // Whether a subscriber wants the topology (the publisher measures it only then).
  bool WantsTopology() const;

  // Blocks until there is a snapshot with iteration >= `from` (or a final one, or the buffer is
  // closed, or the timeout passes); returns it, or null on close/timeout. For plain C++ users.
  std::shared_ptr<const SnapshotEntry> WaitFor(int64_t from, absl::Duration timeout) const;

 private:
  mutable absl::Mutex mu_;
  std::shared_ptr<const SnapshotEntry> latest_ ABSL_GUARDED_BY(mu_);
  std::map<uint64_t, Waker> wakers_ ABSL_GUARDED_BY(mu_);
  std::set<uint64_t> topology_handles_ ABSL_GUARDED_BY(mu_);  // Subscribers wanting topology.
  uint64_t next_handle_ ABSL_GUARDED_BY(mu_) = 1;
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
};

}  // namespace ddm::server

#endif  // DDM_SERVER_CORE_SNAPSHOT_BUFFER_H_
