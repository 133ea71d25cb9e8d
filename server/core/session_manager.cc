// SessionManager: creation, the worker pool, checkpoints and recovery.
#include "session_manager.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <optional>

#include "absl/strings/str_cat.h"
#include "ddm/engine/seed_growth.h"
#include "ddm/engine/status_macros.h"
#include "ddm/storage/v1/storage.pb.h"
#include "echo.h"
#include "edits.h"
#include "files.h"
#include "proto_convert.h"

namespace ddm::server {
namespace fs = std::filesystem;

namespace {

int64_t NowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

bool IsActive(ddm::v1::SessionState s) {
  return s == ddm::v1::SESSION_STATE_QUEUED || s == ddm::v1::SESSION_STATE_RUNNING;
}

// An uploaded volume as an initial label image: every voxel a non-negative integer.
absl::StatusOr<volume::LabelImage> ToLabels(const volume::Volume& v) {
  volume::LabelImage out;
  out.frame = v.frame;
  out.voxels.resize(v.voxels.size());
  for (size_t i = 0; i < v.voxels.size(); ++i) {
    const float x = v.voxels[i];
    if (!(x >= 0) || x != std::floor(x) || x > static_cast<float>(engine::kMaxLabel)) {
      return absl::InvalidArgumentError(absl::StrCat("initial_labels_volume_id: voxel ", i, " is ",
                                                     x, ", not an integer label in 0..",
                                                     engine::kMaxLabel));
    }
    out.voxels[i] = static_cast<int32_t>(x);
  }
  return out;
}

// An uploaded volume as examples: integer labels, negative ones (unknown) as -1.
absl::StatusOr<std::shared_ptr<const volume::LabelImage>> ToExamples(const volume::Volume& v) {
  auto out = std::make_shared<volume::LabelImage>();
  out->frame = v.frame;
  out->voxels.resize(v.voxels.size());
  for (size_t i = 0; i < v.voxels.size(); ++i) {
    const float x = v.voxels[i];
    if (!std::isfinite(x) || x != std::floor(x) || x > static_cast<float>(engine::kMaxLabel)) {
      return absl::InvalidArgumentError(
          absl::StrCat("examples_volume_id: voxel ", i, " is ", x,
                       ", not an integer label <= ", engine::kMaxLabel, " (negative: unknown)"));
    }
    out->voxels[i] = x < 0 ? -1 : static_cast<int32_t>(x);
  }
  return out;
}

// Loads the session's examples volume into the options its model is built with (the session
// does not keep it: the model samples it once).
absl::Status LoadExamples(VolumeStore& volumes, const std::string& owner, const SessionSpec& spec,
                          engine::SegmentationOptions* options) {
  if (spec.examples_volume_id.empty()) return absl::OkStatus();
  auto ev = volumes.Load(owner, spec.examples_volume_id);
  if (!ev.ok()) {
    return absl::Status(ev.status().code(),
                        absl::StrCat("examples_volume_id: ", ev.status().message()));
  }
  auto examples = ToExamples(**ev);
  if (!examples.ok()) return examples.status();
  options->examples.image = *std::move(examples);
  return absl::OkStatus();
}

// Loads the session's further channels into the options its model is built with, each checked
// to lie on the intensity volume's grid (INVALID_ARGUMENT naming channel_volume_ids[i]).
absl::Status LoadChannels(VolumeStore& volumes, const std::string& owner, const SessionSpec& spec,
                          const volume::Volume& image, engine::SegmentationOptions* options) {
  options->forces.channels.clear();
  for (size_t i = 0; i < spec.channel_volume_ids.size(); ++i) {
    const std::string field = absl::StrCat("channel_volume_ids[", i, "]");
    auto cv = volumes.Load(owner, spec.channel_volume_ids[i]);
    if (!cv.ok()) {
      return absl::Status(cv.status().code(), absl::StrCat(field, ": ", cv.status().message()));
    }
    DDM_RETURN_IF_ERROR(
        (*cv)->frame.MatchesGrid(image.frame, absl::StrCat(field, " is not on volume_id's grid")));
    options->forces.channels.push_back(*std::move(cv));
  }
  return absl::OkStatus();
}

// The seeds as examples: label 0 as balls (they train the background; they are not painted), the
// materials as seeds (a region too small for the estimation grid learns from its seeds).
void AddSeedExamples(const std::vector<engine::SphereSeed>& seeds,
                     engine::SegmentationOptions* options) {
  for (const engine::SphereSeed& s : seeds) {
    (s.label == 0 ? options->examples.balls : options->examples.seeds).push_back(s);
  }
}

}  // namespace

SessionManager::SessionManager(const ManagerOptions& options)
    : options_(options),
      volumes_(options.data_dir, options.replica_id, options.limits, options.decoder) {}

absl::StatusOr<std::unique_ptr<SessionManager>> SessionManager::Open(
    const ManagerOptions& options) {
  if (options.data_dir.empty()) return absl::InvalidArgumentError("data_dir is required");
  if (options.workers < 1) return absl::InvalidArgumentError("workers must be >= 1");
  if (options.checkpoint_every < 1) {
    return absl::InvalidArgumentError("checkpoint_every must be >= 1");
  }
  if (options.replica_id.empty() ||
      options.replica_id.find_first_not_of("abcdefghijklmnopqrstuvwxyz0123456789") !=
          std::string::npos) {
    return absl::InvalidArgumentError("replica_id must be lower-case letters and digits");
  }
  if (auto s = MakeDirs(options.data_dir + "/sessions"); !s.ok()) return s;
  std::unique_ptr<SessionManager> m(new SessionManager(options));
  if (auto s = m->volumes_.Open(); !s.ok()) return s;
  if (auto s = m->Recover(); !s.ok()) return s;
  for (int i = 0; i < options.workers; ++i)
    m->workers_.emplace_back([p = m.get()] { p->WorkerLoop(); });
  m->janitor_ = std::thread([p = m.get()] { p->JanitorLoop(); });
  return m;
}

SessionManager::~SessionManager() { Shutdown(); }

std::string SessionManager::SessionDir(const std::string& id) const {
  return absl::StrCat(options_.data_dir, "/sessions/", id);
}

absl::StatusOr<std::shared_ptr<Session>> SessionManager::Build(const std::string& id,
                                                               const std::string& owner,
                                                               SessionSpec spec,
                                                               int64_t created_unix_ms,
                                                               const engine::ShouldStop& stop) {
  // Pinned first: from here on the volumes cannot be deleted under the session.
  std::vector<std::shared_ptr<const VolumePin>> pins;
  std::vector<std::pair<std::string, std::string>> used = {
      {"volume_id", spec.volume_id},
      {"initial_labels_volume_id", spec.labels_volume_id},
      {"examples_volume_id", spec.examples_volume_id}};
  for (size_t i = 0; i < spec.channel_volume_ids.size(); ++i) {
    used.push_back({absl::StrCat("channel_volume_ids[", i, "]"), spec.channel_volume_ids[i]});
  }
  for (const auto& [field, vid] : used) {
    if (vid.empty()) continue;
    auto pin = volumes_.Pin(owner, vid);
    if (!pin.ok()) {
      return absl::Status(pin.status().code(), absl::StrCat(field, ": ", pin.status().message()));
    }
    pins.push_back(*std::move(pin));
  }
  auto image = volumes_.Load(owner, spec.volume_id);
  if (!image.ok()) {
    return absl::Status(image.status().code(),
                        absl::StrCat("volume_id: ", image.status().message()));
  }
  engine::SegmentationOptions options = spec.options;
  DDM_RETURN_IF_ERROR(LoadExamples(volumes_, owner, spec, &options));
  DDM_RETURN_IF_ERROR(LoadChannels(volumes_, owner, spec, **image, &options));
  // First: FromSeeds adds the label-0 seeds after them, and FullOptions keeps that order.
  options.examples.balls = spec.example_balls;
  std::unique_ptr<engine::Segmentation> seg;
  if (!spec.labels_volume_id.empty()) {
    auto lv = volumes_.Load(owner, spec.labels_volume_id);
    if (!lv.ok()) {
      return absl::Status(lv.status().code(),
                          absl::StrCat("initial_labels_volume_id: ", lv.status().message()));
    }
    auto labels = ToLabels(**lv);
    if (!labels.ok()) return labels.status();
    const engine::Box3 bounds = engine::BoundsOf((*image)->frame);
    for (size_t i = 0; i < spec.seeds.size(); ++i) {
      if (!bounds.Contains(spec.seeds[i].center)) {
        return absl::InvalidArgumentError(
            absl::StrCat("seeds[", i, "].center is outside the volume"));
      }
    }
    engine::PaintSeeds(spec.seeds, &*labels);
    AddSeedExamples(spec.seeds, &options);
    auto s = engine::Segmentation::FromLabels(**image, *labels, options, stop);
    if (!s.ok()) return s.status();
    seg = *std::move(s);
  } else {
    auto s = engine::Segmentation::FromSeeds(**image, spec.seeds, options, stop);
    if (!s.ok()) return s.status();
    seg = *std::move(s);
  }
  auto session = std::make_shared<Session>(id, owner, std::move(spec), created_unix_ms,
                                           options_.replica_id, *image);
  session->pins_ = std::move(pins);
  Adopt(*session, std::move(seg), false);
  return session;
}

absl::StatusOr<std::shared_ptr<Session>> SessionManager::Restore(
    const ddm::storage::v1::StoredSession& stored, const SessionSpec& given,
    const ddm::storage::v1::Checkpoint& cp) {
  const SessionSpec& spec = given;
  DDM_ASSIGN_OR_RETURN(std::shared_ptr<const VolumePin> pin,
                       volumes_.Pin(stored.owner(), spec.volume_id));
  DDM_ASSIGN_OR_RETURN(std::shared_ptr<const volume::Volume> image,
                       volumes_.Load(stored.owner(), spec.volume_id));
  // As Build and FromSeeds gave them to the model they resume.
  DDM_ASSIGN_OR_RETURN(engine::SegmentationOptions options,
                       FullOptions(stored.owner(), spec, *image));
  DDM_ASSIGN_OR_RETURN(engine::SegmentationState state,
                       SegmentationStateFromProto(cp.segmentation()));
  DDM_ASSIGN_OR_RETURN(std::unique_ptr<engine::Segmentation> seg,
                       engine::Segmentation::FromState(*image, options, state));
  auto s = std::make_shared<Session>(stored.session_id(), stored.owner(), spec,
                                     stored.created_unix_ms(), options_.replica_id, image);
  s->pins_.push_back(std::move(pin));
  std::vector<std::string> extras = {spec.labels_volume_id, spec.examples_volume_id};
  extras.insert(extras.end(), spec.channel_volume_ids.begin(), spec.channel_volume_ids.end());
  for (const std::string& extra : extras) {
    if (extra.empty()) continue;
    if (auto lp = volumes_.Pin(stored.owner(), extra); lp.ok()) s->pins_.push_back(*std::move(lp));
  }
  // Queued and running sessions are queued again; the others keep their state.
  const bool active = IsActive(cp.state());
  s->SetState(active ? ddm::v1::SESSION_STATE_QUEUED : cp.state(), cp.error());
  {
    absl::MutexLock lock(&s->mu_);
    s->checkpoint_iteration_ = state.model.iteration;
    s->revision_ = cp.revision();
    s->steps_left_ = cp.steps_left();
    s->request_ = spec.request;
  }
  if (cp.state() == ddm::v1::SESSION_STATE_PAUSED) {
    absl::MutexLock control(&s->control_mu_);
    s->pause_requested_ = true;
  }
  const bool ended = cp.state() == ddm::v1::SESSION_STATE_FINISHED ||
                     cp.state() == ddm::v1::SESSION_STATE_CANCELLED ||
                     cp.state() == ddm::v1::SESSION_STATE_FAILED;
  Adopt(*s, std::move(seg), ended);
  return s;
}

void SessionManager::Adopt(Session& s, std::unique_ptr<engine::Segmentation> seg, bool ended) {
  absl::MutexLock lock(&s.engine_mu_);
  s.segmentation_ = std::move(seg);
  s.PublishLocked(ended);
  s.RememberLocked(options_.rewind_depth, static_cast<size_t>(options_.rewind_mib * (1 << 20)));
}

absl::StatusOr<engine::SegmentationOptions> SessionManager::FullOptions(
    const std::string& owner, const SessionSpec& spec, const volume::Volume& image) {
  engine::SegmentationOptions options = spec.options;
  DDM_RETURN_IF_ERROR(LoadExamples(volumes_, owner, spec, &options));
  options.examples.balls = spec.example_balls;
  AddSeedExamples(spec.seeds, &options);
  DDM_RETURN_IF_ERROR(LoadChannels(volumes_, owner, spec, image, &options));
  return options;
}

absl::StatusOr<ddm::v1::Session> SessionManager::Create(const std::string& owner, SessionSpec spec,
                                                        const std::function<bool()>& abandoned) {
  auto full = [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) -> absl::Status {
    if (shut_down_ || stopping_) return absl::UnavailableError("the server is shutting down");
    if (static_cast<int>(sessions_.size()) >= options_.limits.max_sessions) {
      return absl::ResourceExhaustedError(
          absl::StrCat("the server holds its maximum of ", options_.limits.max_sessions,
                       " sessions (max_sessions); delete finished sessions first"));
    }
    int mine = 0;
    for (const auto& [sid, s] : sessions_) mine += s->owner() == owner;
    if (mine >= options_.limits.max_sessions_per_owner) {
      return absl::ResourceExhaustedError(
          absl::StrCat("this token holds its maximum of ", options_.limits.max_sessions_per_owner,
                       " sessions (max_sessions_per_owner); delete finished sessions first"));
    }
    return absl::OkStatus();
  };
  {
    absl::MutexLock lock(&mu_);
    if (auto s = full(); !s.ok()) return s;
  }
  const std::string id = absl::StrCat(options_.replica_id, "-s-", RandomHex(8));
  ddm::storage::v1::StoredSession stored;
  stored.set_session_id(id);
  stored.set_owner(owner);
  *stored.mutable_request() = spec.request;
  stored.set_created_unix_ms(NowMs());
  // The build polls this (an atomic load, and the call's cancellation flag) while it works, on
  // this thread only (ITK raises its progress events on the thread that called Update), so
  // `by_caller` needs no lock.
  bool by_caller = false;
  const engine::ShouldStop stop = [this, &abandoned, &by_caller] {
    if (stop_builds_.load(std::memory_order_relaxed)) return true;
    by_caller = abandoned && abandoned();
    return by_caller;
  };
  auto session = Build(id, owner, std::move(spec), stored.created_unix_ms(), stop);
  if (!session.ok()) {
    if (session.status().code() != absl::StatusCode::kCancelled) return session.status();
    ++builds_stopped_;
    if (!by_caller) return absl::UnavailableError("the server is shutting down");
    return absl::CancelledError(
        "the call ended (cancelled or past its deadline) before the model was built");
  }
  // A caller that went away during the build would never learn the session's id: not kept.
  if (abandoned && abandoned()) {
    ++builds_stopped_;
    return absl::CancelledError(
        "the call ended (cancelled or past its deadline) as the model was built");
  }
  absl::MutexLock lock(&mu_);
  if (auto s = full(); !s.ok()) return s;
  if (auto s = MakeDirs(SessionDir(id)); !s.ok()) return s;
  if (auto s = AtomicWriteFile(SessionDir(id) + "/session.pb", stored.SerializeAsString());
      !s.ok()) {
    RemoveAll(SessionDir(id)).IgnoreError();
    return s;
  }
  sessions_[id] = *session;
  return (*session)->Info();
}

absl::StatusOr<std::shared_ptr<Session>> SessionManager::Find(const std::string& owner,
                                                              const std::string& id) {
  if (id.empty()) return absl::InvalidArgumentError("session_id is required");
  absl::MutexLock lock(&mu_);
  auto it = sessions_.find(id);
  if (it == sessions_.end() || it->second->owner() != owner) {
    return absl::NotFoundError(absl::StrCat("session ", Echo(id), " not found"));
  }
  it->second->Touch();
  return it->second;
}

absl::Status SessionManager::Checkpoint(Session& s, const EndState* ending) {
  ddm::storage::v1::Checkpoint cp;
  int64_t iteration = 0;
  {
    absl::MutexLock lock(&s.engine_mu_);
    if (s.segmentation_ == nullptr) return absl::OkStatus();
    SegmentationStateToProto(s.segmentation_->ExportState(), cp.mutable_segmentation());
    iteration = s.segmentation_->model().iteration();
  }
  if (ending != nullptr) {
    cp.set_state(ending->state);
    cp.set_error(ending->error);
  } else {
    absl::MutexLock lock(&s.mu_);
    cp.set_state(s.state_);
    cp.set_error(s.error_);
  }
  {
    absl::MutexLock lock(&s.mu_);
    cp.set_revision(s.revision_);
    cp.set_steps_left(s.steps_left_);
    if (s.revision_ > 0) *cp.mutable_request() = s.request_;
  }
  if (s.deleted_) return absl::OkStatus();
  const absl::Status st =
      AtomicWriteFile(SessionDir(s.id()) + "/checkpoint.pb", cp.SerializeAsString());
  if (!st.ok() && s.deleted_) return absl::OkStatus();  // Deleted meanwhile: nothing to keep.
  absl::MutexLock lock(&s.mu_);
  if (st.ok()) {
    if (!s.checkpoint_error_.empty()) {
      std::fprintf(stderr, "ddm-server: session %s: checkpoints work again (iteration %lld)\n",
                   s.id().c_str(), static_cast<long long>(iteration));
    }
    s.checkpoint_iteration_ = iteration;
    s.checkpoint_error_.clear();
  } else {
    {
      ++s.checkpoint_failures_;
      s.checkpoint_error_ = std::string(st.message());
      // Said on stderr at once, then at most every 10 s per session while it goes on.
      if (absl::Now() - s.checkpoint_logged_ > absl::Seconds(10)) {
        s.checkpoint_logged_ = absl::Now();
        std::fprintf(
            stderr,
            "ddm-server: session %s: checkpoint at iteration %lld failed (%lld so far): %s\n",
            s.id().c_str(), static_cast<long long>(iteration),
            static_cast<long long>(s.checkpoint_failures_), s.checkpoint_error_.c_str());
      }
    }
  }
  return st;
}

void SessionManager::Enqueue(std::shared_ptr<Session> s) {
  s->scheduled_ = true;
  absl::MutexLock lock(&mu_);
  queue_.push_back(std::move(s));
}

absl::StatusOr<ddm::v1::Session> SessionManager::Start(const std::string& owner,
                                                       const std::string& id) {
  auto s = Find(owner, id);
  if (!s.ok()) return s.status();
  // Evolve on a session that runs: nothing to start, and no wait for its iteration (this runs
  // on a gRPC thread).
  if ((*s)->state() != ddm::v1::SESSION_STATE_CREATED) return (*s)->Info();
  Session::ControlLock control(s->get());
  bool created;
  {
    absl::MutexLock lock(&(*s)->mu_);
    created = (*s)->state_ == ddm::v1::SESSION_STATE_CREATED;
    if (created) (*s)->state_ = ddm::v1::SESSION_STATE_QUEUED;
  }
  if (!created) return (*s)->Info();
  // Checkpointed as queued: a restart resumes it even before its first iteration.
  if (auto st = Checkpoint(**s); !st.ok()) return st;
  {
    absl::MutexLock lock(&mu_);
    if (stopping_) return absl::UnavailableError("the server is shutting down");
  }
  Enqueue(*s);
  return (*s)->Info();
}

absl::StatusOr<ddm::v1::Session> SessionManager::Cancel(const std::string& owner,
                                                        const std::string& id) {
  auto s = Find(owner, id);
  if (!s.ok()) return s.status();
  if ((*s)->ended()) return (*s)->Info();
  {
    Session::ControlLock control(s->get());
    if ((*s)->ended()) return (*s)->Info();
    (*s)->cancel_ = true;
    {
      absl::MutexLock lock(&mu_);
      for (auto it = queue_.begin(); it != queue_.end(); ++it) {
        if (it->get() == s->get()) {
          queue_.erase(it);
          (*s)->scheduled_ = false;
          break;
        }
      }
    }
    if (!(*s)->scheduled_) {
      // Not on a worker (created, queued or paused): end it here.
      End(**s, {ddm::v1::SESSION_STATE_CANCELLED, ""});
      return (*s)->Info();
    }
  }
  // On a worker: it stops after the current iteration.
  {
    absl::MutexLock lock(&(*s)->mu_);
    // Ended (a pause on the way does not count: the worker ends a cancelled session first).
    auto done = [&]() ABSL_SHARED_LOCKS_REQUIRED((*s)->mu_) {
      return (*s)->state_ == ddm::v1::SESSION_STATE_FINISHED ||
             (*s)->state_ == ddm::v1::SESSION_STATE_CANCELLED ||
             (*s)->state_ == ddm::v1::SESSION_STATE_FAILED;
    };
    (*s)->mu_.AwaitWithTimeout(absl::Condition(&done), absl::Seconds(60));
  }
  (*s)->buffer().WaitFor(std::numeric_limits<int64_t>::max(), absl::Seconds(10));  // Final one.
  return (*s)->Info();
}

absl::Status SessionManager::Delete(const std::string& owner, const std::string& id) {
  std::shared_ptr<Session> s;
  {
    if (id.empty()) return absl::InvalidArgumentError("session_id is required");
    absl::MutexLock lock(&mu_);
    auto it = sessions_.find(id);
    if (it == sessions_.end() || it->second->owner() != owner) {
      return absl::NotFoundError(absl::StrCat("session ", Echo(id), " not found"));
    }
    s = it->second;
    sessions_.erase(it);
    for (auto q = queue_.begin(); q != queue_.end(); ++q) {
      if (q->get() == s.get()) {
        queue_.erase(q);
        break;
      }
    }
  }
  s->deleted_ = true;
  s->cancel_ = true;
  s->buffer().Close();
  // Rename first: a worker's late checkpoint write then fails instead of recreating files.
  const std::string doomed = absl::StrCat(options_.data_dir, "/tmp/deleted-", id);
  if (auto st = AtomicRename(SessionDir(id), doomed); !st.ok()) return st;
  return RemoveAll(doomed);
}

std::vector<ddm::v1::Session> SessionManager::List(const std::string& owner) {
  std::vector<std::shared_ptr<Session>> mine;
  {
    absl::MutexLock lock(&mu_);
    for (const auto& [id, s] : sessions_) {
      if (s->owner() == owner) mine.push_back(s);
    }
  }
  std::vector<ddm::v1::Session> out;
  for (const auto& s : mine) out.push_back(s->Info());
  std::stable_sort(out.begin(), out.end(), [](const auto& a, const auto& b) {
    return a.created_unix_ms() < b.created_unix_ms();
  });
  return out;
}

absl::StatusOr<SessionResult> SessionManager::Result(const std::string& owner,
                                                     const std::string& id, bool labels) {
  auto s = Find(owner, id);
  if (!s.ok()) return s.status();
  SessionResult r;
  absl::MutexLock lock(&(*s)->engine_mu_);
  if ((*s)->segmentation_ == nullptr) {
    return absl::FailedPreconditionError(
        absl::StrCat("session ", id, " has no model: ", (*s)->Info().error()));
  }
  r.snapshot = (*s)->buffer().Latest();
  if (r.snapshot && r.snapshot->snapshot && !r.snapshot->snapshot->has_topology) {
    // The same iteration (engine_mu_ is held), measured in full.
    r.snapshot = (*s)->MakeEntryLocked(/*final=*/false, nullptr, /*topology=*/true);
  }
  if (labels) r.labels = (*s)->segmentation_->Labels();
  return r;
}

absl::Status SessionManager::DeleteVolume(const std::string& owner, const std::string& id) {
  if (id.empty()) return absl::InvalidArgumentError("volume_id is required");
  {
    absl::MutexLock lock(&mu_);
    for (const auto& [sid, s] : sessions_) {
      const SessionSpec& sp = s->spec();
      if (s->owner() == owner &&
          (sp.volume_id == id || sp.labels_volume_id == id || sp.examples_volume_id == id ||
           std::find(sp.channel_volume_ids.begin(), sp.channel_volume_ids.end(), id) !=
               sp.channel_volume_ids.end())) {
        return absl::FailedPreconditionError(
            absl::StrCat("volume ", Echo(id), " is used by session ", sid, "; delete it first"));
      }
    }
  }
  return volumes_.Delete(owner, id);
}

int SessionManager::FailingCheckpoints() {
  absl::MutexLock lock(&mu_);
  int n = 0;
  for (const auto& [id, s] : sessions_) {
    absl::MutexLock session(&s->mu_);
    n += !s->checkpoint_error_.empty();
  }
  return n;
}

int SessionManager::active_sessions() {
  absl::MutexLock lock(&mu_);
  return static_cast<int>(queue_.size()) + running_;
}

void SessionManager::WorkerLoop() {
  while (true) {
    std::shared_ptr<Session> s;
    {
      absl::MutexLock lock(&mu_);
      auto ready = [this]()
                       ABSL_SHARED_LOCKS_REQUIRED(mu_) { return stopping_ || !queue_.empty(); };
      mu_.Await(absl::Condition(&ready));
      if (stopping_) return;
      s = std::move(queue_.front());
      queue_.pop_front();
      ++running_;
    }
    RunSlice(s);
    absl::MutexLock lock(&mu_);
    --running_;
  }
}

void SessionManager::RunSlice(const std::shared_ptr<Session>& s) {
  const absl::Time start = absl::Now();
  const size_t ring_bytes = static_cast<size_t>(options_.rewind_mib * (1 << 20));
  bool first = true;
  while (true) {
    // One iteration and what follows it, under the session's control lock: EditSession's edits
    // apply between two of these (waiting edits and cancels go first).
    absl::MutexLock control(&s->control_mu_, absl::Condition(&Session::NoControllerWaits, s.get()));
    auto leave = [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(s->control_mu_) { s->scheduled_ = false; };
    if (s->deleted_) return leave();
    {
      absl::MutexLock lock(&s->engine_mu_);
      if (s->segmentation_ == nullptr) return leave();
    }
    if (s->cancel_) {  // Before a pause: a cancel is never lost behind one.
      End(*s, {ddm::v1::SESSION_STATE_CANCELLED, ""});
      return leave();
    }
    if (s->pause_requested_) return leave();  // Parked by EditSession (state PAUSED already).
    if (first) {
      s->SetState(ddm::v1::SESSION_STATE_RUNNING);
      first = false;
    }
    bool stopping, others_wait;
    int threads;
    {
      absl::MutexLock lock(&mu_);
      stopping = stopping_;
      others_wait = !queue_.empty();
      // The workers' threads shared by the sessions that want them: a session alone uses all.
      const int sessions = running_ + static_cast<int>(queue_.size());
      threads = std::max(1, options_.workers / std::max(1, sessions));
    }
    if (stopping) {
      Checkpoint(*s).IgnoreError();  // Still RUNNING on disk: resumed after the restart.
      return leave();
    }
    if (s->cancel_) {
      End(*s, {ddm::v1::SESSION_STATE_CANCELLED, ""});
      return leave();
    }
    if (others_wait && absl::Now() - start > absl::Seconds(options_.slice_seconds)) {
      s->SetState(ddm::v1::SESSION_STATE_QUEUED);
      Checkpoint(*s).IgnoreError();
      Enqueue(s);  // Still scheduled.
      return;
    }
    std::optional<EndState> ending;
    int64_t iteration = 0;
    {
      absl::MutexLock lock(&s->engine_mu_);
      s->segmentation_->SetThreads(threads);
      absl::StatusOr<engine::StopReason> r = s->segmentation_->Step();
      if (!r.ok()) {
        ending = EndState{ddm::v1::SESSION_STATE_FAILED, std::string(r.status().ToString())};
      } else if (*r != engine::StopReason::kRunning) {
        ending = EndState{ddm::v1::SESSION_STATE_FINISHED, ""};
      } else {
        s->PublishLocked(false);
      }
      // The state after this iteration, for a rewind to it (also the last one: a finished
      // session that is edited may be rewound).
      if (r.ok()) s->RememberLocked(options_.rewind_depth, ring_bytes);
      iteration = s->segmentation_->model().iteration();
    }
    if (ending) {
      {
        absl::MutexLock lock(&s->mu_);
        s->steps_left_ = 0;
      }
      End(*s, *ending);
      return leave();
    }
    bool park = false, retry;
    {
      absl::MutexLock lock(&s->mu_);
      if (s->steps_left_ > 0 && --s->steps_left_ == 0) park = true;  // The step edit is done.
      retry = !s->checkpoint_error_.empty();  // A failed checkpoint is retried every iteration.
    }
    if (park) {
      Park(*s);  // Checkpointed there.
      return leave();
    }
    if (retry || iteration % options_.checkpoint_every == 0) Checkpoint(*s).IgnoreError();
  }
}

void SessionManager::Park(Session& s) {
  s.pause_requested_ = true;
  {
    absl::MutexLock lock(&mu_);
    for (auto it = queue_.begin(); it != queue_.end(); ++it) {
      if (it->get() == &s) {
        queue_.erase(it);
        s.scheduled_ = false;
        break;
      }
    }
  }
  {
    absl::MutexLock lock(&s.mu_);
    s.state_ = ddm::v1::SESSION_STATE_PAUSED;
    s.steps_left_ = 0;
  }
  Checkpoint(s).IgnoreError();
  absl::MutexLock lock(&s.engine_mu_);
  if (s.segmentation_) s.PublishLocked(false);
}

void SessionManager::Revive(const std::shared_ptr<Session>& s) {
  s->pause_requested_ = false;
  s->cancel_ = false;
  {
    absl::MutexLock lock(&s->engine_mu_);
    if (s->segmentation_ && s->segmentation_->stop_reason() != engine::StopReason::kRunning) {
      s->segmentation_->Resume();
    }
  }
  // On its worker still (paused just now): it goes on there.
  s->SetState(s->scheduled_ ? ddm::v1::SESSION_STATE_RUNNING : ddm::v1::SESSION_STATE_QUEUED);
  if (!s->scheduled_) Enqueue(s);
}

absl::StatusOr<ddm::v1::EditSessionResponse> SessionManager::Edit(
    const std::string& owner, const ddm::v1::EditSessionRequest& request,
    const std::function<bool()>& abandoned) {
  using ddm::v1::Edit;
  if (request.edits_size() == 0) return absl::InvalidArgumentError("edits: no edit given");
  if (request.edits_size() > kMaxEditsPerCall) {
    return absl::InvalidArgumentError(
        absl::StrCat("edits: ", request.edits_size(), " edits, at most ", kMaxEditsPerCall));
  }
  DDM_ASSIGN_OR_RETURN(std::shared_ptr<Session> s, Find(owner, request.session_id()));
  Session::ControlLock control(s.get());
  if (abandoned && abandoned()) {
    return absl::CancelledError("the call ended (cancelled or past its deadline): nothing applied");
  }
  if (s->deleted_) {
    return absl::NotFoundError(absl::StrCat("session ", Echo(request.session_id()), " not found"));
  }
  const ddm::v1::SessionState state = s->state();
  if (state == ddm::v1::SESSION_STATE_FAILED) {
    return absl::FailedPreconditionError(
        absl::StrCat("session ", s->id(), " has failed; it cannot be edited: ", s->Info().error()));
  }
  {
    absl::MutexLock lock(&mu_);
    if (stopping_) return absl::UnavailableError("the server is shutting down");
  }
  if (request.has_expected_revision() && request.expected_revision() != s->revision()) {
    return absl::AbortedError(absl::StrCat("expected_revision is ", request.expected_revision(),
                                           " but the session is at revision ", s->revision()));
  }
  absl::ReleasableMutexLock engine(&s->engine_mu_);
  if (s->segmentation_ == nullptr) {
    return absl::FailedPreconditionError(absl::StrCat("session ", s->id(), " has no model"));
  }
  // 1. Every edit checked, and the request as the edits make it, before anything changes.
  const engine::Box3 bounds = engine::BoundsOf(s->volume_->frame);
  ddm::v1::CreateSessionRequest changed = s->request();
  bool respec = false;      // The request changed: the options too.
  bool model_edit = false;  // Anything that changes the model or its evolution.
  for (int i = 0; i < request.edits_size(); ++i) {
    const Edit& e = request.edits(i);
    const std::string at = absl::StrCat("edits[", i, "]");
    switch (e.edit_case()) {
      case Edit::kAddSeed: {
        const auto& b = e.add_seed();
        DDM_RETURN_IF_ERROR(CheckBall(at + ".add_seed", b.has_center() ? &b.center() : nullptr,
                                      b.radius(), b.label(), 1, bounds));
        *changed.add_seeds() = b;
        respec = model_edit = true;
        break;
      }
      case Edit::kErase: {
        const auto& b = e.erase();
        DDM_RETURN_IF_ERROR(CheckBall(at + ".erase", b.has_center() ? &b.center() : nullptr,
                                      b.radius(), b.has_to_label() ? b.to_label() : 0, 0, bounds));
        model_edit = true;
        break;
      }
      case Edit::kAddExample: {
        const auto& b = e.add_example();
        DDM_RETURN_IF_ERROR(CheckBall(at + ".add_example", b.has_center() ? &b.center() : nullptr,
                                      b.radius(), b.label(), 0, bounds));
        *changed.add_example_balls() = b;
        respec = model_edit = true;
        break;
      }
      case Edit::kSetParameters:
        DDM_RETURN_IF_ERROR(OverlayParameters(at + ".set_parameters", e.set_parameters(),
                                              changed.mutable_parameters()));
        respec = model_edit = true;
        break;
      case Edit::kPause:
      case Edit::kResume:
        break;
      case Edit::kStep:
        if (e.step().iterations() < 1 || e.step().iterations() > kMaxStepIterations) {
          return absl::InvalidArgumentError(absl::StrCat(at, ".step.iterations must be in 1..",
                                                         kMaxStepIterations, " (got ",
                                                         e.step().iterations(), ")"));
        }
        break;
      case Edit::kRewind:
        if (s->ring_.empty()) {
          return absl::InvalidArgumentError(absl::StrCat(
              at, ".rewind.iteration: this server keeps no states for rewinds (--rewind_depth 0)"));
        }
        if (s->RewindEntryLocked(e.rewind().iteration()) == nullptr) {
          return absl::InvalidArgumentError(
              absl::StrCat(at, ".rewind.iteration ", e.rewind().iteration(),
                           " is not kept: the session can rewind to iterations ",
                           s->ring_.front().iteration, "..", s->ring_.back().iteration));
        }
        model_edit = true;
        break;
      case Edit::EDIT_NOT_SET:
        return absl::InvalidArgumentError(absl::StrCat(at, ": no edit set"));
    }
    if (respec) {
      auto checked = SpecFromRequest(changed, options_.limits);
      if (!checked.ok()) {
        return absl::Status(checked.status().code(),
                            absl::StrCat(at, ": ", checked.status().message()));
      }
    }
  }
  DDM_ASSIGN_OR_RETURN(SessionSpec spec, SpecFromRequest(changed, options_.limits));
  // The options a rebuilt model needs (rewinds and new parameters).
  std::optional<engine::SegmentationOptions> options;
  auto full_options = [&]() -> absl::Status {
    if (!options) {
      auto o = FullOptions(owner, spec, *s->volume_);
      if (!o.ok()) return o.status();
      options = *std::move(o);
    }
    return absl::OkStatus();
  };
  // 2. Applied in order; on a failure the model goes back to where it was. One change alone
  // leaves the model as it was when it fails (a paint's strong guarantee; a rebuild replaces the
  // model only once it succeeded); with several, the state before them and the options it needs
  // are taken first, so that going back cannot fail halfway.
  bool params_or_examples = false;
  int changes = 0;
  for (const Edit& e : request.edits()) {
    params_or_examples |= e.has_set_parameters() || e.has_add_example();
    // A seed counts twice: it may also make the model rebuilt (a smaller smoothing).
    changes += e.has_add_seed() ? 2 : (e.has_erase() || e.has_rewind()) ? 1 : 0;
  }
  changes += params_or_examples ? 1 : 0;
  std::unique_ptr<engine::Segmentation>& seg = s->segmentation_;
  std::optional<engine::SegmentationState> before;
  std::optional<engine::SegmentationOptions> before_options;
  if (changes >= 2) {
    DDM_ASSIGN_OR_RETURN(SessionSpec old_spec, SpecFromRequest(s->request(), options_.limits));
    DDM_ASSIGN_OR_RETURN(before_options, FullOptions(owner, old_spec, *s->volume_));
    before = seg->ExportState();
  }
  bool pause = false, resume = false, rebuilt_last = false, region_sigma_changed = false;
  int64_t steps = 0;
  absl::Status failed;
  for (int i = 0; i < request.edits_size() && failed.ok(); ++i) {
    const Edit& e = request.edits(i);
    const std::string at = absl::StrCat("edits[", i, "]");
    auto ball = [](const ddm::v1::Vec3& c, double r, int32_t label) {
      return engine::SphereSeed{{c.x(), c.y(), c.z()}, r, label};
    };
    switch (e.edit_case()) {
      case Edit::kAddSeed: {
        const double sigma = seg->options().forces.region_sigma;
        failed =
            seg->Paint(ball(e.add_seed().center(), e.add_seed().radius(), e.add_seed().label()));
        // A smaller seed caps the region term's smoothing (as at creation and on a restart).
        region_sigma_changed |=
            spec.options.region_sigma_per_seed_radius * e.add_seed().radius() < sigma;
        rebuilt_last = false;
        break;
      }
      case Edit::kErase: {
        const auto& b = e.erase();
        const engine::Vec3 c{b.center().x(), b.center().y(), b.center().z()};
        const int32_t to = b.has_to_label() ? b.to_label() : seg->LabelAround(c, 1.1 * b.radius());
        // Not a seed: its ball trains nothing (as after a restart, which knows no erasers).
        failed = seg->Paint(ball(b.center(), b.radius(), to), /*as_seed=*/false);
        rebuilt_last = false;
        break;
      }
      case Edit::kRewind: {
        failed = full_options();
        if (!failed.ok()) break;
        engine::SegmentationState state = s->RewindEntryLocked(e.rewind().iteration())->state;
        // Iterations, model time and ids go on (snapshots' iterations only increase).
        const engine::ModelState now = seg->model().ExportState();
        state.model.iteration = now.iteration;
        state.model.time = now.time;
        state.model.next_id = std::max(state.model.next_id, now.next_id);
        state.seconds = seg->elapsed_seconds();  // Wall time spent evolving counts on too.
        auto r = engine::Segmentation::FromState(*s->volume_, *options, state);
        if (!r.ok()) {
          failed = r.status();
          break;
        }
        seg = *std::move(r);
        rebuilt_last = true;
        break;
      }
      case Edit::kPause:
        pause = true;
        resume = false;
        steps = 0;
        break;
      case Edit::kResume:
        pause = false;
        resume = true;
        steps = 0;
        break;
      case Edit::kStep:
        pause = false;
        resume = true;
        steps = e.step().iterations();
        break;
      case Edit::kAddExample:
      case Edit::kSetParameters:
      case Edit::EDIT_NOT_SET:
        break;  // In the options rebuilt below.
    }
    if (!failed.ok()) {
      failed = absl::Status(failed.code(), absl::StrCat(at, ": ", failed.message()));
    }
  }
  // New parameters or examples (or a seed that changes the smoothing): the model rebuilt from
  // its state with the options a restart would give it.
  if (failed.ok() && (params_or_examples || region_sigma_changed) && !rebuilt_last) {
    failed = full_options();
    if (failed.ok()) {
      auto r = engine::Segmentation::FromState(*s->volume_, *options, seg->ExportState());
      if (r.ok()) {
        seg = *std::move(r);
        if (params_or_examples) seg->Resume();
      } else {
        failed = r.status();
      }
    }
  }
  if (!failed.ok()) {
    // Back to the state before the call, with the options it had.
    if (before) {
      auto r = engine::Segmentation::FromState(*s->volume_, *before_options, *before);
      if (!r.ok()) {
        // The state exported a moment ago does not rebuild: the model is not what it was.
        std::fprintf(stderr,
                     "ddm-server: session %s: an edit failed and the model could not be "
                     "restored: %s\n",
                     s->id().c_str(), r.status().ToString().c_str());
        return absl::InternalError(absl::StrCat(failed.message(),
                                                "; and the model could not be "
                                                "restored: ",
                                                r.status().message()));
      }
      seg = *std::move(r);
    }
    return failed;
  }
  engine.Release();
  // 3. The schedule, the revision, the checkpoint and the snapshot.
  {
    absl::MutexLock lock(&s->mu_);
    ++s->revision_;
    s->request_ = std::move(changed);
    if (resume) s->steps_left_ = steps;
  }
  const bool ended =
      state == ddm::v1::SESSION_STATE_FINISHED || state == ddm::v1::SESSION_STATE_CANCELLED;
  const bool paused = state == ddm::v1::SESSION_STATE_PAUSED;
  if (pause && !(ended && !model_edit)) {
    Park(*s);  // Not `parked` below: decided the same way.
  } else if (resume && state == ddm::v1::SESSION_STATE_CREATED) {
    s->SetState(ddm::v1::SESSION_STATE_QUEUED);
    Enqueue(s);
  } else if ((resume && (paused || ended)) || (model_edit && ended)) {
    Revive(s);
  }
  const bool parked = pause && !(ended && !model_edit);
  // A failed checkpoint shows in the answer (session.checkpoint_error); the janitor retries it.
  if (!parked) Checkpoint(*s).IgnoreError();  // Park checkpoints its own.
  {
    absl::MutexLock lock(&s->engine_mu_);
    s->RememberLocked(options_.rewind_depth, static_cast<size_t>(options_.rewind_mib * (1 << 20)));
    if (s->ended()) {
      // Still ended (a pause alone): its snapshot stays a final one, the new revision on it.
      const ddm::v1::Session info = s->Info();
      const EndState end{info.state(), info.error()};
      s->buffer_.Publish(s->MakeEntryLocked(/*final=*/true, &end));
    } else {
      s->PublishLocked(false);
    }
  }
  ddm::v1::EditSessionResponse response;
  response.set_revision(s->revision());
  *response.mutable_session() = s->Info();
  return response;
}

void SessionManager::End(Session& s, const EndState& ending) {
  // Durable first: a client that sees the final snapshot can count on the result surviving.
  Checkpoint(s, &ending).IgnoreError();
  // Then the final snapshot and the state together: a client that sees either (a stream's final
  // snapshot, GetSession, ListSessions) finds the other.
  std::shared_ptr<SnapshotEntry> final_entry;
  {
    absl::MutexLock lock(&s.engine_mu_);
    if (s.segmentation_) final_entry = s.MakeEntryLocked(true, &ending);
  }
  s.EndWith(std::move(final_entry), ending);
}

void SessionManager::JanitorLoop() {
  const absl::Duration period =
      absl::Seconds(std::clamp(options_.idle_ttl_seconds / 4, 0.05, 30.0));
  while (true) {
    {
      absl::MutexLock lock(&mu_);
      auto stop = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) { return stopping_; };
      if (mu_.AwaitWithTimeout(absl::Condition(&stop), period)) return;
    }
    EvictIdle();
    RetryCheckpoints();
  }
}

void SessionManager::RetryCheckpoints() {
  // Sessions no worker runs (paused, finished, edited) whose last checkpoint failed: a worker
  // retries its own every iteration.
  std::vector<std::shared_ptr<Session>> failing;
  {
    absl::MutexLock lock(&mu_);
    for (const auto& [id, s] : sessions_) {
      absl::MutexLock session(&s->mu_);
      if (!s->checkpoint_error_.empty()) failing.push_back(s);
    }
  }
  for (const auto& s : failing) {
    Session::ControlLock control(s.get());
    if (!s->scheduled_ && !s->deleted_) Checkpoint(*s).IgnoreError();
  }
}

int SessionManager::EvictIdle() {
  std::vector<std::shared_ptr<Session>> idle;
  const absl::Time cutoff = absl::Now() - absl::Seconds(options_.idle_ttl_seconds);
  {
    absl::MutexLock lock(&mu_);
    for (const auto& [id, s] : sessions_) {
      if (!IsActive(s->state()) && s->buffer().num_subscribers() == 0 && s->last_used() < cutoff) {
        idle.push_back(s);
      }
    }
  }
  int n = 0;
  for (const auto& s : idle) n += Delete(s->owner(), s->id()).ok();
  return n;
}

void SessionManager::Shutdown() {
  stop_builds_ = true;
  {
    absl::MutexLock lock(&mu_);
    if (shut_down_) return;
    shut_down_ = true;
    stopping_ = true;
  }
  for (std::thread& t : workers_) t.join();
  if (janitor_.joinable()) janitor_.join();
  std::vector<std::shared_ptr<Session>> all;
  {
    absl::MutexLock lock(&mu_);
    for (const auto& [id, s] : sessions_) all.push_back(s);
  }
  for (const auto& s : all) {
    if (IsActive(s->state())) Checkpoint(*s).IgnoreError();
    s->buffer().Close();
  }
}

absl::Status SessionManager::Recover() {
  for (const auto& entry : fs::directory_iterator(options_.data_dir + "/sessions")) {
    if (!entry.is_directory()) continue;
    const std::string dir = entry.path().string();
    auto bytes = ReadFile(dir + "/session.pb");
    ddm::storage::v1::StoredSession stored;
    if (!bytes.ok() || !stored.ParseFromString(*bytes) ||
        stored.session_id() != entry.path().filename().string()) {
      RemoveAll(dir).IgnoreError();  // An interrupted creation.
      continue;
    }
    const std::string& id = stored.session_id();
    ddm::storage::v1::Checkpoint cp;
    bool have_cp = false;
    if (auto c = ReadFile(dir + "/checkpoint.pb"); c.ok()) have_cp = cp.ParseFromString(*c);
    // After edits the checkpoint has the request as they made it.
    auto spec = SpecFromRequest(have_cp && cp.has_request() ? cp.request() : stored.request(),
                                options_.limits);
    absl::StatusOr<std::shared_ptr<Session>> session =
        !spec.ok() ? absl::StatusOr<std::shared_ptr<Session>>(spec.status())
        : have_cp  ? Restore(stored, *spec, cp)
                   : Build(id, stored.owner(), *spec, stored.created_unix_ms(), {});
    if (!session.ok()) {
      // Listed as FAILED (its files are kept for inspection until it is deleted).
      SessionSpec failed;
      if (spec.ok()) failed = *spec;
      failed.request = stored.request();
      auto s = std::make_shared<Session>(id, stored.owner(), failed, stored.created_unix_ms(),
                                         options_.replica_id, nullptr);
      s->SetState(ddm::v1::SESSION_STATE_FAILED,
                  absl::StrCat("recovery after restart failed: ", session.status().ToString()));
      // Watchers get a final (model-less) snapshot instead of waiting for one forever.
      auto final = std::make_shared<SnapshotEntry>();
      final->state = ddm::v1::SESSION_STATE_FAILED;
      final->error = s->Info().error();
      final->final = true;
      s->buffer().Publish(std::move(final));
      session = s;
    }
    const bool queued = (*session)->state() == ddm::v1::SESSION_STATE_QUEUED;
    if (queued) {
      absl::MutexLock control(&(*session)->control_mu_);
      (*session)->scheduled_ = true;
    }
    absl::MutexLock lock(&mu_);
    sessions_[id] = *session;
    if (queued) queue_.push_back(*session);
  }
  return absl::OkStatus();
}

}  // namespace ddm::server
