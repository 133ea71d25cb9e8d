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
      request_(spec_.request),
      last_used_(absl::Now()) {}

int64_t Session::revision() const {
  absl::MutexLock lock(&mu_);
  return revision_;
}

ddm::v1::CreateSessionRequest Session::request() const {
  absl::MutexLock lock(&mu_);
  return request_;
}

namespace {

// About the bytes a segmentation state takes in memory.
size_t StateBytes(const engine::SegmentationState& s) {
  auto model = [](const engine::ModelState& m) {
    return m.ids.size() * (sizeof(uint64_t) + sizeof(engine::Vec3)) +
           m.attributes.size() * sizeof(float) +
           m.cells.size() * (sizeof(std::array<uint32_t, 4>) + sizeof(int32_t));
  };
  size_t n = sizeof(s) + model(s.model);
  for (const auto& w : s.window) n += w.moved.size() * sizeof(w.moved[0]);
  if (s.level_start) n += model(s.level_start->model);
  return n;
}

}  // namespace

void Session::RememberLocked(int depth, size_t max_bytes) {
  if (segmentation_ == nullptr || depth <= 0) return;
  const int64_t iteration = segmentation_->model().iteration();
  RewindEntry e{iteration, segmentation_->ExportState(), 0};
  e.bytes = StateBytes(e.state);
  // An edit at an iteration replaces that iteration's state: a rewind to it finds the edits.
  if (!ring_.empty() && ring_.back().iteration == iteration) {
    ring_bytes_ -= ring_.back().bytes;
    ring_.pop_back();
  }
  ring_bytes_ += e.bytes;
  ring_.push_back(std::move(e));
  while (ring_.size() > 1 && (static_cast<int>(ring_.size()) > depth || ring_bytes_ > max_bytes)) {
    ring_bytes_ -= ring_.front().bytes;
    ring_.pop_front();
  }
  rewind_from_ = ring_.front().iteration;
}

const RewindEntry* Session::RewindEntryLocked(int64_t iteration) const {
  for (const RewindEntry& e : ring_) {
    if (e.iteration == iteration) return &e;
  }
  return nullptr;
}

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
  out.set_replica_id(replica_id_);
  out.set_rewind_from_iteration(rewind_from_.load());
  std::shared_ptr<const SnapshotEntry> latest;
  {
    // The state and the latest snapshot together: EndWith changes both under mu_.
    absl::MutexLock lock(&mu_);
    out.set_state(state_);
    out.set_error(error_);
    out.set_checkpoint_iteration(checkpoint_iteration_);
    out.set_checkpoint_failures(checkpoint_failures_);
    out.set_checkpoint_error(checkpoint_error_);
    out.set_revision(revision_);
    out.set_steps_left(steps_left_);
    *out.mutable_request() = request_;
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
  {
    absl::MutexLock lock(&mu_);
    e->state = ending != nullptr ? ending->state : state_;
    e->error = ending != nullptr ? ending->error : error_;
    e->revision = revision_;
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
