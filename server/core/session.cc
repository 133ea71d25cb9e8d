// Session: state, info and snapshot publication.
#include "session.h"

#include "proto_convert.h"

namespace ddm::server {

Session::Session(std::string id, std::string owner, SessionSpec spec, int64_t created_unix_ms,
                 std::string replica_id, std::shared_ptr<const volume::Volume> volume)
    : id_(std::move(id)),
      owner_(std::move(owner)),
      spec_(std::move(spec)),
      created_unix_ms_(created_unix_ms),
      replica_id_(std::move(replica_id)),
      volume_(std::move(volume)),
      last_used_(absl::Now()) {}

ddm::v1::SessionState Session::state() const {
  absl::MutexLock lock(&mu_);
  return state_;
}

bool Session::ended() const {
  const auto s = state();
  return s == ddm::v1::SESSION_STATE_FINISHED || s == ddm::v1::SESSION_STATE_CANCELLED ||
         s == ddm::v1::SESSION_STATE_FAILED;
}

void Session::Touch() {
  absl::MutexLock lock(&mu_);
  last_used_ = absl::Now();
}

absl::Time Session::last_used() const {
  absl::MutexLock lock(&mu_);
  return last_used_;
}

void Session::SetState(ddm::v1::SessionState state, std::string error) {
  absl::MutexLock lock(&mu_);
  state_ = state;
  error_ = std::move(error);
}

ddm::v1::Session Session::Info() const {
  ddm::v1::Session out;
  out.set_session_id(id_);
  out.set_name(spec_.name);
  out.set_volume_id(spec_.volume_id);
  out.set_created_unix_ms(created_unix_ms_);
  *out.mutable_request() = spec_.request;
  out.set_replica_id(replica_id_);
  std::shared_ptr<const SnapshotEntry> latest;
  {
    // The state and the latest snapshot together: EndWith changes both under mu_.
    absl::MutexLock lock(&mu_);
    out.set_state(state_);
    out.set_error(error_);
    out.set_checkpoint_iteration(checkpoint_iteration_);
    out.set_checkpoint_failures(checkpoint_failures_);
    out.set_checkpoint_error(checkpoint_error_);
    latest = buffer_.Latest();
  }
  if (latest) {
    out.set_stop_reason(latest->stop_reason);
    out.set_iteration(latest->iteration());
    if (latest->snapshot) {
      out.set_num_vertices(latest->snapshot->num_vertices);
      for (const auto& l : latest->snapshot->labels) {
        LabelStatsToProto(l, latest->snapshot->has_topology, out.add_labels());
      }
    }
    out.set_elapsed_seconds(latest->elapsed_seconds);
    out.set_level(latest->level);
    out.set_level_edge_length(latest->level_edge_length);
  }
  return out;
}

void Session::PublishLocked(bool final) { buffer_.Publish(MakeEntryLocked(final, nullptr)); }

std::shared_ptr<SnapshotEntry> Session::MakeEntryLocked(bool final, const EndState* ending,
                                                        bool topology) {
  auto e = std::make_shared<SnapshotEntry>();
  // The topology (a pass over the labelled cells, ~10 % of an iteration) only when it is the
  // last snapshot or a stream asked for it; GetResult completes a snapshot that lacks it.
  engine::SnapshotParts parts;
  parts.topology = topology || final || buffer_.WantsTopology();
  e->snapshot =
      std::make_shared<const engine::Snapshot>(segmentation_->model().TakeSnapshot(parts));
  if (ending != nullptr) {
    e->state = ending->state;
    e->error = ending->error;
  } else {
    absl::MutexLock lock(&mu_);
    e->state = state_;
    e->error = error_;
  }
  e->stop_reason = StopReasonToProto(segmentation_->stop_reason());
  e->final = final;
  e->level = segmentation_->level();
  e->level_edge_length = segmentation_->level_edge_length();
  e->elapsed_seconds = segmentation_->elapsed_seconds();
  e->levels = static_cast<int>(segmentation_->levels().size());
  e->convergence = segmentation_->convergence();
  return e;
}

void Session::EndWith(std::shared_ptr<SnapshotEntry> final_entry, const EndState& ending) {
  {
    absl::MutexLock lock(&mu_);
    state_ = ending.state;
    error_ = ending.error;
    if (final_entry) buffer_.Replace(std::move(final_entry));
  }
  buffer_.Wake();
}

}  // namespace ddm::server
